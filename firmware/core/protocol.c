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

/* The table of protocol._crc_table, computed at compile time's equivalent: a const array. */
#define C1(c) ((((c) & 0x8000u) ? (((c) << 1) ^ 0x1021u) : ((c) << 1)) & 0xFFFFu)
#define C8(c) C1(C1(C1(C1(C1(C1(C1(C1(c))))))))
#define T1(b) (uint16_t)C8((unsigned)(b) << 8)
#define T4(b) T1(b), T1((b) + 1), T1((b) + 2), T1((b) + 3)
#define T16(b) T4(b), T4((b) + 4), T4((b) + 8), T4((b) + 12)
#define T64(b) T16(b), T16((b) + 16), T16((b) + 32), T16((b) + 48)
static const uint16_t crc_table[256] = {T64(0), T64(64), T64(128), T64(192)};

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
