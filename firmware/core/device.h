/*
 * The prism-stage controller: the state machine of risley_core/risley_core/hardware/device.py
 * (the reference behaviour) behind protocol version 2 (docs/protocol.md).
 *
 * Platform independent (no malloc, no stdio): all state is in a device_t the caller allocates
 * (statically); the platform supplies the clock (`now`, seconds on any monotonic clock), the
 * received bytes, and sends the reply bytes.  Call device_receive for every chunk of bytes
 * from the line and device_step at the servo rate (or whenever the axis state is needed); the
 * servo is integrated in substeps of at most max_substep whatever the call rate.
 */
#ifndef RISLEY_FW_DEVICE_H
#define RISLEY_FW_DEVICE_H

#include <stddef.h>
#include <stdint.h>

#include "motion.h"
#include "protocol.h"

typedef struct {
    const char *device_id;   /* printable ASCII, 1 to 32 bytes; copied by device_init */
    double max_velocity;     /* hardware maximum [rad/s], > 0 and finite */
    double max_acceleration; /* hardware maximum [rad/s^2], > 0 and finite */
    uint32_t counts_per_turn; /* encoder resolution, >= 1 */
    /* hardware maxima and encoder resolution, as IDENTITY reports */
} device_hw_t;

/* The rest of device.Device's constructor; device_default_options gives its defaults. */
typedef struct {
    double watchdog_timeout;  /* power-up watchdog timeout [s] (0.2) */
    double position1;         /* starting angles [rad] (0.0) */
    double position2;
    double max_substep;       /* longest integration step [s] of the servo law (0.001) */
} device_options_t;

typedef struct device device_t;

struct device {
    /* constant after device_init */
    axis_limits_t hardware_limits;
    uint32_t counts_per_turn;
    char device_id[PROTO_DEVICE_ID_SIZE];  /* NUL-padded, as IDENTITY carries it */
    double max_substep;
    double t0;  /* power-up time [s] on the caller's clock */
    /* state */
    axis_limits_t limits;
    double watchdog_timeout;
    axis_t axes[2];
    reference_t references[2];
    int enabled;
    int configured;
    int watchdog_tripped;
    int measured;               /* device_measure was called: STATUS reports the encoders */
    double measured_position[2];
    double last_step;
    double last_setpoint;
    proto_parser_t parser;
    uint32_t requests;        /* frames answered */
    uint32_t replies_dropped; /* replies that did not fit the caller's buffer */
};

/* Worst-case reply bytes of one device_receive of n bytes (every event consumes at least one
 * byte, and no reply is longer than 55 bytes per byte consumed). */
#define DEVICE_REPLY_CAP(n) (((size_t)(n) + PROTO_MAX_FRAME) * PROTO_STATUS_FRAME)

/* 0 when hw (and opt, unless NULL) are what device.Device accepts; else a negative code. */
enum {
    DEVICE_OK = 0,
    DEVICE_BAD_COUNTS_PER_TURN = -1,
    DEVICE_BAD_WATCHDOG = -2,
    DEVICE_BAD_LIMITS = -3,
    DEVICE_BAD_DEVICE_ID = -4,
    DEVICE_BAD_SUBSTEP = -5
};
int device_check(const device_hw_t *hw, const device_options_t *opt);
device_options_t device_default_options(void);

/* Power up at `now`: disabled, watchdog 0.2 s, limits = hw maxima, both stages at 0 rad. */
void device_init(device_t *d, const device_hw_t *hw, double now);
/* The same with the other constructor arguments (opt NULL: the defaults); device_check code. */
int device_init_with(device_t *d, const device_hw_t *hw, const device_options_t *opt,
                     double now);

/*
 * Take bytes from the line (any chunking) at `now`; write the replies to the frames they
 * complete into out (cap bytes; a reply that does not fit is dropped and counted in
 * replies_dropped) and return the bytes written.  The same replies as device.Device.receive
 * for the same chunks.
 */
size_t device_receive(device_t *d, const uint8_t *data, size_t n, double now, uint8_t *out,
                      size_t cap);
/* Advance the stages to `now` (Device.step); nothing when now is not after the last step. */
void device_step(device_t *d, double now);
/* The true (unquantised) state of axis 0 or 1; STATUS reports the position quantised. */
void device_axis_state(const device_t *d, int axis, double *position, double *velocity);
int device_enabled(const device_t *d);
int device_tracking(const device_t *d);  /* enabled and the watchdog has not stopped it */
/*
 * The position [rad] axis 0 or 1's encoder reads now (a firmware with encoders calls it at
 * the servo rate).  From then on STATUS reports the encoder positions (quantised to
 * counts_per_turn) in place of the law's, so the host sees where the stages are, steps a drive
 * lost included; the law, its velocities and the step generator go on as before.  Without it
 * (no encoders; device.Device) STATUS reports the law's positions: the steps issued.
 */
void device_measure(device_t *d, int axis, double position);
/* The STATUS the device would send now (Device.status), with `error` flags of the request. */
void device_status(const device_t *d, uint8_t seq, uint8_t request, uint8_t error,
                   proto_status_t *out);

#endif
