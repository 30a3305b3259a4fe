/* The prism-stage controller: see device.h and risley_core/risley_core/hardware/device.py. */
#include "device.h"

#include <math.h>
#include <string.h>

static int positive_finite(double v) { return v > 0.0 && isfinite(v); }

device_options_t device_default_options(void)
{
    device_options_t opt = {0.2, 0.0, 0.0, 0.001};
    return opt;
}

int device_check(const device_hw_t *hw, const device_options_t *opt)
{
    if (hw->counts_per_turn < 1) return DEVICE_BAD_COUNTS_PER_TURN;
    if (opt && !positive_finite(opt->watchdog_timeout)) return DEVICE_BAD_WATCHDOG;
    if (!positive_finite(hw->max_velocity) || !positive_finite(hw->max_acceleration))
        return DEVICE_BAD_LIMITS;
    /* protocol.encode_identity: 1 to 32 printable ASCII characters */
    if (!hw->device_id) return DEVICE_BAD_DEVICE_ID;
    size_t n = 0;
    for (; hw->device_id[n]; n++) {
        unsigned char c = (unsigned char)hw->device_id[n];
        if (n >= PROTO_DEVICE_ID_SIZE || c < 0x20 || c > 0x7E) return DEVICE_BAD_DEVICE_ID;
    }
    if (n == 0) return DEVICE_BAD_DEVICE_ID;
    if (opt && !positive_finite(opt->max_substep)) return DEVICE_BAD_SUBSTEP;
    return DEVICE_OK;
}

int device_init_with(device_t *d, const device_hw_t *hw, const device_options_t *opt,
                     double now)
{
    device_options_t defaults = device_default_options();
    if (!opt) opt = &defaults;
    memset(d, 0, sizeof *d);
    int rc = device_check(hw, opt);
    if (rc != DEVICE_OK) return rc;
    d->hardware_limits.max_velocity = hw->max_velocity;
    d->hardware_limits.max_acceleration = hw->max_acceleration;
    d->limits = d->hardware_limits;
    d->counts_per_turn = hw->counts_per_turn;
    for (size_t k = 0; k < PROTO_DEVICE_ID_SIZE && hw->device_id[k]; k++) {
        d->device_id[k] = hw->device_id[k];  /* the rest stays NUL (memset above) */
    }
    d->watchdog_timeout = opt->watchdog_timeout;
    d->max_substep = opt->max_substep;
    axis_init(&d->axes[0], d->limits, opt->position1);
    axis_init(&d->axes[1], d->limits, opt->position2);
    for (int k = 0; k < 2; k++) {
        /* Reference(a.position, 0.0, now): the default extrapolation until a CONFIGURE */
        reference_t r = {d->axes[k].position, 0.0, now, MOTION_MAX_EXTRAPOLATION};
        d->references[k] = r;
    }
    d->enabled = 0;
    d->configured = 0;
    d->watchdog_tripped = 0;
    d->t0 = now;
    d->last_step = now;
    d->last_setpoint = now;
    proto_parser_init(&d->parser, PROTO_MAX_PAYLOAD);
    return DEVICE_OK;
}

void device_init(device_t *d, const device_hw_t *hw, double now)
{
    (void)device_init_with(d, hw, NULL, now);
}

/* -- dynamics -------------------------------------------------------------------------- */

int device_tracking(const device_t *d) { return d->enabled && !d->watchdog_tripped; }

int device_enabled(const device_t *d) { return d->enabled; }

/* Device._targets_at: the watchdog, then the references, or stop. */
static int targets_at(void *ctx, double t, double *target, double *feed_forward)
{
    device_t *d = ctx;
    if (device_tracking(d) && t > d->last_setpoint + d->watchdog_timeout) { /* as in device_step */
        d->watchdog_tripped = 1;
    }
    if (!device_tracking(d)) return 0;
    for (int k = 0; k < 2; k++) reference_at(&d->references[k], t, &target[k], &feed_forward[k]);
    return 1;
}

static void advance_to(device_t *d, double t)
{
    motion_advance(d->axes, 2, d->last_step, t - d->last_step, d->max_substep, targets_at, d);
    d->last_step = t;
}

/* Device.step: a step across the watchdog's deadline is split there, so the stages start to
 * stop at the deadline whatever the step times (the 1 kHz tick, a late one in QEMU). */
void device_step(device_t *d, double now)
{
    if (!(now - d->last_step > 0.0)) return;  /* also NaN */
    double deadline = d->last_setpoint + d->watchdog_timeout;
    if (device_tracking(d) && d->last_step < deadline && deadline < now) advance_to(d, deadline);
    advance_to(d, now);
}

void device_axis_state(const device_t *d, int axis, double *position, double *velocity)
{
    const axis_t *a = &d->axes[axis ? 1 : 0];
    if (position) *position = a->position;
    if (velocity) *velocity = a->velocity;
}

void device_measure(device_t *d, int axis, double position)
{
    d->measured = 1;
    d->measured_position[axis ? 1 : 0] = position;
}

void device_status(const device_t *d, uint8_t seq, uint8_t request, uint8_t error,
                   proto_status_t *s)
{
    uint32_t cpt = d->counts_per_turn;
    const axis_t *a1 = &d->axes[0], *a2 = &d->axes[1];
    double s1 = fabs(a1->velocity), s2 = fabs(a2->velocity);
    double fastest = s2 > s1 ? s2 : s1;  /* max(abs(v1), abs(v2)) */
    int moving = fastest > 2.0 * MOTION_PI / (double)cpt;
    uint8_t state = 0;
    if (d->enabled) state |= PROTO_STATE_ENABLED;
    if (d->configured) state |= PROTO_STATE_CONFIGURED;
    if (moving) state |= PROTO_STATE_MOVING;
    if (device_tracking(d)) state |= PROTO_STATE_TRACKING;
    if (d->watchdog_tripped) error |= PROTO_ERR_WATCHDOG;
    s->seq = seq;
    s->error = error;
    s->state = state;
    s->request = request;
    s->counts_per_turn = cpt;
    s->time = d->last_step - d->t0;
    s->position1 = motion_quantize(d->measured ? d->measured_position[0] : a1->position, cpt);
    s->velocity1 = a1->velocity;
    s->position2 = motion_quantize(d->measured ? d->measured_position[1] : a2->position, cpt);
    s->velocity2 = a2->velocity;
}

/* -- requests -------------------------------------------------------------------------- */

static void hold(device_t *d, double now)
{
    for (int k = 0; k < 2; k++) {
        reference_t r = {d->axes[k].position, 0.0, now, d->watchdog_timeout};
        d->references[k] = r;
    }
}

static void enable(device_t *d, double now)
{
    /* hold the present position at power-up, and after a watchdog stop: its setpoint is stale */
    if (!d->enabled || d->watchdog_tripped) hold(d, now);
    d->enabled = 1;
    d->watchdog_tripped = 0;
    d->last_setpoint = now;
}

static uint8_t configure(device_t *d, const uint8_t *payload, double now)
{
    (void)now;
    double vcfg = proto_get_f64(payload), acfg = proto_get_f64(payload + 8);
    double wd = proto_get_f64(payload + 16);
    if (!(positive_finite(vcfg) && positive_finite(acfg) && positive_finite(wd))) {
        return PROTO_ERR_BAD_VALUE;
    }
    /* min(cfg, hw): the first unless the second is smaller */
    double vhw = d->hardware_limits.max_velocity, ahw = d->hardware_limits.max_acceleration;
    double vmax = vhw < vcfg ? vhw : vcfg;
    double amax = ahw < acfg ? ahw : acfg;
    int clamped = vmax < vcfg || amax < acfg;
    d->limits.max_velocity = vmax;
    d->limits.max_acceleration = amax;
    for (int k = 0; k < 2; k++) d->axes[k].limits = d->limits;
    d->watchdog_timeout = wd;
    for (int k = 0; k < 2; k++) d->references[k].max_extrapolation = wd;
    d->configured = 1;
    return clamped ? PROTO_ERR_CLAMPED : 0;
}

/* min(vmax, max(-vmax, v)) with Python's min/max choices (the sign of a zero kept) */
static double clamp_ff(double v, double vmax)
{
    double lo = v > -vmax ? v : -vmax;
    return lo < vmax ? lo : vmax;
}

static uint8_t setpoint(device_t *d, const uint8_t *payload, double now)
{
    double p1 = proto_get_f64(payload), w1 = proto_get_f64(payload + 8);
    double p2 = proto_get_f64(payload + 16), w2 = proto_get_f64(payload + 24);
    if (!(isfinite(p1) && isfinite(w1) && isfinite(p2) && isfinite(w2))) {
        return PROTO_ERR_BAD_VALUE;
    }
    if (!d->enabled) return PROTO_ERR_NOT_ENABLED;
    double vmax = d->limits.max_velocity;
    double v1 = clamp_ff(w1, vmax), v2 = clamp_ff(w2, vmax);
    reference_t r1 = {p1, v1, now, d->watchdog_timeout};
    reference_t r2 = {p2, v2, now, d->watchdog_timeout};
    d->references[0] = r1;
    d->references[1] = r2;
    d->last_setpoint = now;
    d->watchdog_tripped = 0;
    return (v1 != w1 || v2 != w2) ? PROTO_ERR_CLAMPED : 0;
}

/* -- the reply path -------------------------------------------------------------------- */

typedef struct {
    device_t *d;
    double now;
    uint8_t *out;
    size_t cap;
    size_t written;
    size_t events;       /* events of this chunk */
    size_t first;        /* offset of the first event's reply in out, if written */
    int first_written;
} rx_t;

static void emit_status(rx_t *rx, uint8_t seq, uint8_t request, uint8_t error)
{
    proto_status_t s;
    rx->d->requests++;
    device_status(rx->d, seq, request, error, &s);
    size_t n = proto_encode_status(&s, rx->out + rx->written, rx->cap - rx->written);
    if (!n) rx->d->replies_dropped++;
    if (n && rx->events == 1) {
        rx->first = rx->written;
        rx->first_written = 1;
    }
    rx->written += n;
}

static void emit_identity(rx_t *rx, uint8_t seq)
{
    device_t *d = rx->d;
    d->requests++;
    size_t n = proto_encode_identity(seq, PROTO_VERSION, d->counts_per_turn,
                                     d->hardware_limits.max_velocity,
                                     d->hardware_limits.max_acceleration, d->device_id,
                                     rx->out + rx->written, rx->cap - rx->written);
    if (!n) d->replies_dropped++;
    rx->written += n;  /* an IDENTITY carries no error byte: never patched */
}

/* Device._answer */
static void answer(void *ctx, const proto_event_t *ev)
{
    rx_t *rx = ctx;
    device_t *d = rx->d;
    double now = rx->now;
    rx->events++;
    device_step(d, now);
    uint8_t error = 0;
    /*
     * Device.receive parses the whole chunk before it answers, so the first answer of a chunk
     * takes every byte the chunk discarded, after it too (device_receive patches that reply at
     * the end), and the later answers of the chunk none.
     */
    if (rx->events == 1 && proto_parser_take_discarded(&d->parser)) error |= PROTO_ERR_RESYNC;
    switch (ev->kind) {
    case PROTO_EVENT_BAD_CRC:
        emit_status(rx, ev->seq, 0, error | PROTO_ERR_BAD_CRC);
        return;
    case PROTO_EVENT_BAD_LENGTH:
    case PROTO_EVENT_TRUNCATED:
        emit_status(rx, ev->seq, 0, error | PROTO_ERR_BAD_LENGTH);
        return;
    case PROTO_EVENT_FRAME:
        break;
    }
    if (!proto_is_request(ev->type)) {
        emit_status(rx, ev->seq, ev->type, error | PROTO_ERR_UNKNOWN_TYPE);
        return;
    }
    if (ev->len != proto_payload_size(ev->type)) {
        emit_status(rx, ev->seq, ev->type, error | PROTO_ERR_BAD_LENGTH);
        return;
    }
    switch (ev->type) {
    case PROTO_IDENTIFY:
        emit_identity(rx, ev->seq);
        return;
    case PROTO_ENABLE:
        enable(d, now);
        break;
    case PROTO_DISABLE:
        d->enabled = 0;
        d->watchdog_tripped = 0;
        break;
    case PROTO_CONFIGURE:
        error |= configure(d, ev->payload, now);
        break;
    case PROTO_SETPOINT:
        error |= setpoint(d, ev->payload, now);
        break;
    default:  /* PING, READ_STATUS */
        break;
    }
    emit_status(rx, ev->seq, ev->type, error);
}

size_t device_receive(device_t *d, const uint8_t *data, size_t n, double now, uint8_t *out,
                      size_t cap)
{
    rx_t rx = {d, now, out, cap, 0, 0, 0, 0};
    proto_parser_feed(&d->parser, data, n, answer, &rx);
    if (rx.events && proto_parser_take_discarded(&d->parser) && rx.first_written) {
        uint8_t *frame = out + rx.first;  /* a STATUS: set RESYNC, then its CRC again */
        frame[PROTO_HEADER_SIZE] |= PROTO_ERR_RESYNC;
        proto_put_u16(frame + PROTO_HEADER_SIZE + PROTO_STATUS_SIZE,
                      proto_crc16(frame + 2, PROTO_HEADER_SIZE - 2 + PROTO_STATUS_SIZE,
                                  PROTO_CRC_INIT));
    }
    return rx.written;
}
