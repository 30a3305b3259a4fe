/* Serial protocol version 2: see protocol.h and docs/protocol.md. */
#include "protocol.h"

#include <math.h>
#include <string.h>

int proto_is_request(uint8_t type) { return type >= PROTO_PING && type <= PROTO_IDENTIFY; }

size_t proto_payload_size(uint8_t type)
{
    switch (type) {
    case PROTO_CONFIGURE: return PROTO_CONFIGURE_SIZE;
    case PROTO_SETPOINT: return PROTO_SETPOINT_SIZE;
    case PROTO_STATUS: return PROTO_STATUS_SIZE;
    case PROTO_IDENTITY: return PROTO_IDENTITY_SIZE;
    default: return 0;
    }
}

/* protocol._crc_table: entry b is the CRC register after shifting b << 8 through 0x1021 eight
 * times (checked by the CRC check value and every golden frame). */
static const uint16_t crc_table[256] = {
    0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50A5, 0x60C6, 0x70E7,
    0x8108, 0x9129, 0xA14A, 0xB16B, 0xC18C, 0xD1AD, 0xE1CE, 0xF1EF,
    0x1231, 0x0210, 0x3273, 0x2252, 0x52B5, 0x4294, 0x72F7, 0x62D6,
    0x9339, 0x8318, 0xB37B, 0xA35A, 0xD3BD, 0xC39C, 0xF3FF, 0xE3DE,
    0x2462, 0x3443, 0x0420, 0x1401, 0x64E6, 0x74C7, 0x44A4, 0x5485,
    0xA56A, 0xB54B, 0x8528, 0x9509, 0xE5EE, 0xF5CF, 0xC5AC, 0xD58D,
    0x3653, 0x2672, 0x1611, 0x0630, 0x76D7, 0x66F6, 0x5695, 0x46B4,
    0xB75B, 0xA77A, 0x9719, 0x8738, 0xF7DF, 0xE7FE, 0xD79D, 0xC7BC,
    0x48C4, 0x58E5, 0x6886, 0x78A7, 0x0840, 0x1861, 0x2802, 0x3823,
    0xC9CC, 0xD9ED, 0xE98E, 0xF9AF, 0x8948, 0x9969, 0xA90A, 0xB92B,
    0x5AF5, 0x4AD4, 0x7AB7, 0x6A96, 0x1A71, 0x0A50, 0x3A33, 0x2A12,
    0xDBFD, 0xCBDC, 0xFBBF, 0xEB9E, 0x9B79, 0x8B58, 0xBB3B, 0xAB1A,
    0x6CA6, 0x7C87, 0x4CE4, 0x5CC5, 0x2C22, 0x3C03, 0x0C60, 0x1C41,
    0xEDAE, 0xFD8F, 0xCDEC, 0xDDCD, 0xAD2A, 0xBD0B, 0x8D68, 0x9D49,
    0x7E97, 0x6EB6, 0x5ED5, 0x4EF4, 0x3E13, 0x2E32, 0x1E51, 0x0E70,
    0xFF9F, 0xEFBE, 0xDFDD, 0xCFFC, 0xBF1B, 0xAF3A, 0x9F59, 0x8F78,
    0x9188, 0x81A9, 0xB1CA, 0xA1EB, 0xD10C, 0xC12D, 0xF14E, 0xE16F,
    0x1080, 0x00A1, 0x30C2, 0x20E3, 0x5004, 0x4025, 0x7046, 0x6067,
    0x83B9, 0x9398, 0xA3FB, 0xB3DA, 0xC33D, 0xD31C, 0xE37F, 0xF35E,
    0x02B1, 0x1290, 0x22F3, 0x32D2, 0x4235, 0x5214, 0x6277, 0x7256,
    0xB5EA, 0xA5CB, 0x95A8, 0x8589, 0xF56E, 0xE54F, 0xD52C, 0xC50D,
    0x34E2, 0x24C3, 0x14A0, 0x0481, 0x7466, 0x6447, 0x5424, 0x4405,
    0xA7DB, 0xB7FA, 0x8799, 0x97B8, 0xE75F, 0xF77E, 0xC71D, 0xD73C,
    0x26D3, 0x36F2, 0x0691, 0x16B0, 0x6657, 0x7676, 0x4615, 0x5634,
    0xD94C, 0xC96D, 0xF90E, 0xE92F, 0x99C8, 0x89E9, 0xB98A, 0xA9AB,
    0x5844, 0x4865, 0x7806, 0x6827, 0x18C0, 0x08E1, 0x3882, 0x28A3,
    0xCB7D, 0xDB5C, 0xEB3F, 0xFB1E, 0x8BF9, 0x9BD8, 0xABBB, 0xBB9A,
    0x4A75, 0x5A54, 0x6A37, 0x7A16, 0x0AF1, 0x1AD0, 0x2AB3, 0x3A92,
    0xFD2E, 0xED0F, 0xDD6C, 0xCD4D, 0xBDAA, 0xAD8B, 0x9DE8, 0x8DC9,
    0x7C26, 0x6C07, 0x5C64, 0x4C45, 0x3CA2, 0x2C83, 0x1CE0, 0x0CC1,
    0xEF1F, 0xFF3E, 0xCF5D, 0xDF7C, 0xAF9B, 0xBFBA, 0x8FD9, 0x9FF8,
    0x6E17, 0x7E36, 0x4E55, 0x5E74, 0x2E93, 0x3EB2, 0x0ED1, 0x1EF0,
};

static uint16_t crc_byte(uint16_t crc, uint8_t byte)
{
    return (uint16_t)(((crc << 8) & 0xFFFFu) ^ crc_table[((crc >> 8) ^ byte) & 0xFFu]);
}

uint16_t proto_crc16(const uint8_t *data, size_t n, uint16_t crc)
{
    for (size_t i = 0; i < n; i++) crc = crc_byte(crc, data[i]);
    return crc;
}

void proto_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

void proto_put_u32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}

void proto_put_u64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) p[i] = (uint8_t)(v >> (8 * i));
}

void proto_put_f64(uint8_t *p, double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    proto_put_u64(p, bits);
}

double proto_get_f64(const uint8_t *p)
{
    uint64_t bits = 0;
    for (int i = 7; i >= 0; i--) bits = (bits << 8) | p[i];
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

size_t proto_encode_frame(uint8_t type, uint8_t seq, const uint8_t *payload, size_t n,
                          uint8_t *out, size_t cap)
{
    if (n > PROTO_MAX_PAYLOAD || cap < PROTO_OVERHEAD + n) return 0;
    out[0] = PROTO_SYNC0;
    out[1] = PROTO_SYNC1;
    out[2] = (uint8_t)n;
    out[3] = type;
    out[4] = seq;
    if (n) memmove(out + PROTO_HEADER_SIZE, payload, n);
    proto_put_u16(out + PROTO_HEADER_SIZE + n,
                  proto_crc16(out + 2, PROTO_HEADER_SIZE - 2 + n, PROTO_CRC_INIT));
    return PROTO_OVERHEAD + n;
}

/* protocol.encode_status: max(0, min(2**64 - 1, int(round(time * 1e6)))), round half to even. */
static uint64_t time_us(double time)
{
    double us = nearbyint(time * 1e6);  /* default rounding mode: to nearest, ties to even */
    if (!(us > 0.0)) return 0;
    if (us >= 18446744073709551616.0) return UINT64_MAX;
    return (uint64_t)us;
}

size_t proto_encode_status(const proto_status_t *s, uint8_t *out, size_t cap)
{
    uint8_t payload[PROTO_STATUS_SIZE];
    payload[0] = s->error;
    payload[1] = s->state;
    payload[2] = s->request;
    payload[3] = 0;
    proto_put_u32(payload + 4, s->counts_per_turn);
    proto_put_u64(payload + 8, time_us(s->time));
    proto_put_f64(payload + 16, s->position1);
    proto_put_f64(payload + 24, s->velocity1);
    proto_put_f64(payload + 32, s->position2);
    proto_put_f64(payload + 40, s->velocity2);
    return proto_encode_frame(PROTO_STATUS, s->seq, payload, sizeof payload, out, cap);
}

size_t proto_encode_identity(uint8_t seq, uint16_t protocol_version, uint32_t counts_per_turn,
                             double max_velocity, double max_acceleration,
                             const char device_id[PROTO_DEVICE_ID_SIZE], uint8_t *out,
                             size_t cap)
{
    uint8_t payload[PROTO_IDENTITY_SIZE];
    proto_put_u16(payload, protocol_version);
    proto_put_u16(payload + 2, 0);
    proto_put_u32(payload + 4, counts_per_turn);
    proto_put_f64(payload + 8, max_velocity);
    proto_put_f64(payload + 16, max_acceleration);
    memcpy(payload + 24, device_id, PROTO_DEVICE_ID_SIZE);
    return proto_encode_frame(PROTO_IDENTITY, seq, payload, sizeof payload, out, cap);
}

/* -- stream parser ------------------------------------------------------------------------ */

void proto_parser_init(proto_parser_t *p, uint8_t max_payload)
{
    memset(p, 0, sizeof *p);
    p->max_payload = max_payload > PROTO_MAX_PAYLOAD ? PROTO_MAX_PAYLOAD : max_payload;
}

void proto_parser_reset(proto_parser_t *p) { p->kept = 0; }

uint64_t proto_parser_take_discarded(proto_parser_t *p)
{
    uint64_t n = p->discarded_unreported;
    p->discarded_unreported = 0;
    return n;
}

/*
 * StreamParser.feed's `buf` (kept bytes, then the chunk) without copying the chunk: byte k
 * is p->buf[k] below p->kept, else data[k - kept].
 */
typedef struct {
    const uint8_t *kept;
    size_t nkept;
    const uint8_t *data;
    size_t len;  /* nkept + chunk length */
} vbuf_t;

static uint8_t at(const vbuf_t *v, size_t k)
{
    return k < v->nkept ? v->kept[k] : v->data[k - v->nkept];
}

/* buf.find(SYNC, start); returns v->len when absent (Python's -1). */
static size_t find_sync(const vbuf_t *v, size_t start)
{
    for (size_t k = start; k + 1 < v->len; k++) {
        if (at(v, k) == PROTO_SYNC0 && at(v, k + 1) == PROTO_SYNC1) return k;
    }
    return v->len;
}

static uint16_t crc_range(const vbuf_t *v, size_t from, size_t to)
{
    uint16_t crc = PROTO_CRC_INIT;
    for (size_t k = from; k < to; k++) crc = crc_byte(crc, at(v, k));
    return crc;
}

/* StreamParser._complete_frame_after: the first complete valid frame at or after start. */
static int complete_frame_after(const proto_parser_t *p, const vbuf_t *v, size_t start,
                                size_t *found)
{
    size_t k = find_sync(v, start);
    while (k < v->len && v->len >= PROTO_OVERHEAD && k <= v->len - PROTO_OVERHEAD) {
        size_t n = at(v, k + 2);
        size_t end = k + PROTO_OVERHEAD + n;
        if (n <= p->max_payload && end <= v->len &&
            crc_range(v, k + 2, end - 2) ==
                (uint16_t)(at(v, end - 2) | ((unsigned)at(v, end - 1) << 8))) {
            *found = k;
            return 1;
        }
        k = find_sync(v, k + 1);
    }
    return 0;
}

static void discard(proto_parser_t *p, size_t n)
{
    p->discarded += n;
    p->discarded_unreported += n;
}

void proto_parser_feed(proto_parser_t *p, const uint8_t *data, size_t n,
                       proto_event_fn on_event, void *ctx)
{
    vbuf_t v = {p->buf, p->kept, data, p->kept + n};
    proto_event_t ev;
    size_t i = 0;
    for (;;) {
        size_t j = find_sync(&v, i);
        if (j >= v.len) {
            size_t keep = (v.len > i && at(&v, v.len - 1) == PROTO_SYNC0) ? 1 : 0;
            discard(p, v.len - i - keep);
            i = v.len - keep;
            break;
        }
        discard(p, j - i);
        i = j;
        if (v.len - i < PROTO_HEADER_SIZE) break;
        size_t len = at(&v, i + 2);
        ev.type = at(&v, i + 3);
        ev.seq = at(&v, i + 4);
        ev.len = 0;
        if (len > p->max_payload) {
            p->bad_length++;
            ev.kind = PROTO_EVENT_BAD_LENGTH;
            on_event(ctx, &ev);
            discard(p, 1);
            i += 1;
            continue;
        }
        size_t end = i + PROTO_OVERHEAD + len;
        if (v.len < end) {
            size_t k;
            if (!complete_frame_after(p, &v, i + 1, &k)) break;  /* wait for the rest */
            p->bad_length++;  /* cut short: a whole frame already follows */
            ev.kind = PROTO_EVENT_TRUNCATED;
            on_event(ctx, &ev);
            discard(p, k - i);
            i = k;
            continue;
        }
        uint16_t received = (uint16_t)(at(&v, end - 2) | ((unsigned)at(&v, end - 1) << 8));
        if (crc_range(&v, i + 2, end - 2) != received) {
            p->bad_crc++;
            ev.kind = PROTO_EVENT_BAD_CRC;
            on_event(ctx, &ev);
            discard(p, 1);
            i += 1;
            continue;
        }
        p->frames++;
        ev.kind = PROTO_EVENT_FRAME;
        ev.len = (uint8_t)len;
        for (size_t k = 0; k < len; k++) ev.payload[k] = at(&v, i + PROTO_HEADER_SIZE + k);
        on_event(ctx, &ev);
        i = end;
    }
    /* del buf[:i]: keep the rest (fewer than PROTO_MAX_FRAME bytes); a forward copy is safe
     * because every byte is read at or after the position it is written to. */
    size_t rest = v.len - i;
    for (size_t k = 0; k < rest; k++) p->buf[k] = at(&v, i + k);
    p->kept = rest;
}
