/*
 * The servo law of one rotation stage: the C twin of risley_core/risley_core/control/motion.py
 * (Axis.step, Axis.stop, Reference.at, advance, quantize).
 *
 * Every operation is written in the order Python evaluates it, so IEEE 754 binary64 gives the
 * same bits: compile without floating-point contraction (-ffp-contract=off) and without
 * excess precision (SSE2 on x86, soft double or a double FPU on ARM).
 */
#ifndef RISLEY_FW_MOTION_H
#define RISLEY_FW_MOTION_H

#include <stdint.h>

#define MOTION_PI 3.141592653589793  /* math.pi */
#define MOTION_TWO_PI (2.0 * MOTION_PI)
#define MOTION_MAX_EXTRAPOLATION 0.1  /* motion.MAX_EXTRAPOLATION [s] */
#define MOTION_DEFAULT_GAIN 40.0      /* Axis(gain=40.0) [1/s] */

typedef struct {
    double max_velocity;      /* [rad/s] */
    double max_acceleration;  /* [rad/s^2] */
} axis_limits_t;

typedef struct {
    axis_limits_t limits;
    double position;  /* [rad] */
    double velocity;  /* [rad/s] */
    double gain;      /* [1/s] */
} axis_t;

/* A setpoint with feed-forward, extrapolated along its velocity (motion.Reference). */
typedef struct {
    double angle;
    double velocity;
    double stamp;
    double max_extrapolation;
} reference_t;

void axis_init(axis_t *a, axis_limits_t limits, double position);
/* Axis.step: advance by dt [s] towards target [rad] moving at feed_forward [rad/s]. */
void axis_step(axis_t *a, double dt, double target, double feed_forward);
/* Axis.stop: decelerate towards standstill at the acceleration limit. */
void axis_stop(axis_t *a, double dt);
/* Reference.at: (angle, velocity) of the reference at time t. */
void reference_at(const reference_t *r, double t, double *angle, double *velocity);

/*
 * The targets of `advance` at time t: fill target[i] and feed_forward[i] for each axis and
 * return 1, or return 0: every axis decelerates to rest.
 */
typedef int (*motion_targets_fn)(void *ctx, double t, double *target, double *feed_forward);

/*
 * advance: integrate n_axes (at most 8) axes from t_start over dt [s] in equal substeps of at
 * most max_substep s.
 */
void motion_advance(axis_t *axes, int n_axes, double t_start, double dt, double max_substep,
                    motion_targets_fn targets, void *ctx);

/* quantize: the encoder reading of angle for counts_per_turn counts. */
double motion_quantize(double angle, uint32_t counts_per_turn);

#endif
