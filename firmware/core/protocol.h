/*
 * Serial protocol version 2 of the prism-stage controller (docs/protocol.md): frames,
 * CRC-16/CCITT-FALSE, payload encoders and the byte-stream parser.
 *
 * The C twin of risley_core/risley_core/hardware/protocol.py.  Platform independent: no
 * malloc, no stdio; all state lives in caller-provided structs.
 */
#ifndef RISLEY_FW_PROTOCOL_H
#define RISLEY_FW_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define PROTO_SYNC0 0xA5u
#define PROTO_SYNC1 0x5Au
#define PROTO_MAX_PAYLOAD 64u
#define PROTO_HEADER_SIZE 5u                       /* SYNC0 SYNC1 LEN TYPE SEQ */
#define PROTO_OVERHEAD (PROTO_HEADER_SIZE + 2u)    /* header + CRC */
#define PROTO_MAX_FRAME (PROTO_OVERHEAD + PROTO_MAX_PAYLOAD)
#define PROTO_VERSION 2u
#define PROTO_DEVICE_ID_SIZE 32u

/* Message types (TYPE byte). */
enum {
    PROTO_PING = 0x01,
    PROTO_ENABLE = 0x02,
    PROTO_DISABLE = 0x03,
    PROTO_CONFIGURE = 0x04,
    PROTO_SETPOINT = 0x05,
    PROTO_READ_STATUS = 0x06,
    PROTO_IDENTIFY = 0x07,
    PROTO_STATUS = 0x81,
    PROTO_IDENTITY = 0x82
};

#define PROTO_CONFIGURE_SIZE 24u
#define PROTO_SETPOINT_SIZE 32u
#define PROTO_STATUS_SIZE 48u
#define PROTO_IDENTITY_SIZE 56u
#define PROTO_STATUS_FRAME (PROTO_OVERHEAD + PROTO_STATUS_SIZE)     /* 55 bytes */
#define PROTO_IDENTITY_FRAME (PROTO_OVERHEAD + PROTO_IDENTITY_SIZE) /* 63 bytes */

/* Error flags (STATUS byte 0). */
enum {
    PROTO_ERR_BAD_CRC = 0x01,
    PROTO_ERR_UNKNOWN_TYPE = 0x02,
    PROTO_ERR_BAD_LENGTH = 0x04,
    PROTO_ERR_WATCHDOG = 0x08,
    PROTO_ERR_CLAMPED = 0x10,
    PROTO_ERR_NOT_ENABLED = 0x20,
    PROTO_ERR_BAD_VALUE = 0x40,
    PROTO_ERR_RESYNC = 0x80
};

/* State flags (STATUS byte 1). */
enum {
    PROTO_STATE_ENABLED = 0x01,
    PROTO_STATE_CONFIGURED = 0x02,
    PROTO_STATE_MOVING = 0x04,
    PROTO_STATE_TRACKING = 0x08
};

/* Is `type` a request the host may send (PING .. IDENTIFY)? */
int proto_is_request(uint8_t type);
/* Payload size of a request type; only meaningful when proto_is_request(type). */
size_t proto_payload_size(uint8_t type);

/* CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0); chainable. */
uint16_t proto_crc16(const uint8_t *data, size_t n, uint16_t crc);
#define PROTO_CRC_INIT 0xFFFFu

/*
 * Write the frame SYNC LEN TYPE SEQ PAYLOAD CRC into out (cap bytes); return its size, or 0
 * when n > PROTO_MAX_PAYLOAD or the frame does not fit.
 */
size_t proto_encode_frame(uint8_t type, uint8_t seq, const uint8_t *payload, size_t n,
                          uint8_t *out, size_t cap);

/* Little-endian IEEE 754 binary64 / integers. */
void proto_put_f64(uint8_t *p, double v);
double proto_get_f64(const uint8_t *p);
void proto_put_u16(uint8_t *p, uint16_t v);
void proto_put_u32(uint8_t *p, uint32_t v);
void proto_put_u64(uint8_t *p, uint64_t v);

typedef struct {
    uint8_t seq;
    uint8_t error;
    uint8_t state;
    uint8_t request;
    uint32_t counts_per_turn;
    double time;  /* [s]; sent as whole microseconds, rounded half to even, clamped to u64 */
    double position1, velocity1, position2, velocity2;
} proto_status_t;

/* Encode a STATUS frame (55 bytes); 0 when cap is too small. */
size_t proto_encode_status(const proto_status_t *s, uint8_t *out, size_t cap);

/*
 * Encode an IDENTITY frame (63 bytes); device_id is the 32-byte NUL-padded field.  0 when cap
 * is too small.
 */
size_t proto_encode_identity(uint8_t seq, uint16_t protocol_version, uint32_t counts_per_turn,
                             double max_velocity, double max_acceleration,
                             const char device_id[PROTO_DEVICE_ID_SIZE], uint8_t *out,
                             size_t cap);

/*
 * The byte-stream parser, the exact behaviour of protocol.StreamParser for the same chunks.
 *
 * A chunk is parsed as if appended to the bytes kept from the previous chunks (at most one
 * incomplete frame: fewer than PROTO_MAX_FRAME bytes); the chunk itself is read in place, not
 * copied, so chunks of any size are taken without a large buffer.
 */
typedef enum {
    PROTO_EVENT_FRAME = 0,       /* a frame with a valid CRC */
    PROTO_EVENT_BAD_CRC = 1,     /* BadFrame reason "crc" */
    PROTO_EVENT_BAD_LENGTH = 2,  /* BadFrame reason "length": LEN above max_payload */
    PROTO_EVENT_TRUNCATED = 3    /* BadFrame reason "truncated": a valid frame began inside */
} proto_event_kind_t;

typedef struct {
    proto_event_kind_t kind;
    uint8_t type;
    uint8_t seq;
    uint8_t len;                            /* payload length (FRAME only) */
    uint8_t payload[PROTO_MAX_PAYLOAD];     /* FRAME only */
} proto_event_t;

typedef struct {
    uint8_t buf[PROTO_MAX_FRAME];  /* bytes kept between chunks */
    size_t kept;
    uint8_t max_payload;
    uint32_t frames, bad_crc, bad_length;
    uint64_t discarded;             /* bytes skipped, in total */
    uint64_t discarded_unreported;  /* since the last proto_parser_take_discarded */
} proto_parser_t;

/* The callback gets every event in stream order; it may not feed the same parser. */
typedef void (*proto_event_fn)(void *ctx, const proto_event_t *event);

void proto_parser_init(proto_parser_t *p, uint8_t max_payload);
void proto_parser_reset(proto_parser_t *p);  /* forget kept bytes */
/* Take the next chunk of the stream; call on_event for each event it completes. */
void proto_parser_feed(proto_parser_t *p, const uint8_t *data, size_t n,
                       proto_event_fn on_event, void *ctx);
/* Bytes discarded since the previous call. */
uint64_t proto_parser_take_discarded(proto_parser_t *p);

#endif
