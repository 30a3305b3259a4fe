/* The servo law: see motion.h and risley_core/risley_core/control/motion.py. */
#include "motion.h"

#include <math.h>

#define MOTION_MAX_AXES 8

/* motion._clamp: lo if x < lo else hi if x > hi else x */
static double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

void axis_init(axis_t *a, axis_limits_t limits, double position)
{
    a->limits = limits;
    a->position = position;
    a->velocity = 0.0;
    a->gain = MOTION_DEFAULT_GAIN;
}

void axis_step(axis_t *a, double dt, double target, double feed_forward)
{
    if (dt <= 0.0) return;
    double vmax = a->limits.max_velocity, amax = a->limits.max_acceleration;
    double error = target - a->position;
    double braking = sqrt(2.0 * amax * fabs(error));
    double linear = a->gain * fabs(error);
    /* min(braking, linear): Python's min keeps the first unless the second is smaller */
    double desired = copysign(linear < braking ? linear : braking, error);
    desired = clamp(desired + clamp(feed_forward, -vmax, vmax), -vmax, vmax);
    double dv = clamp(desired - a->velocity, -amax * dt, amax * dt);
    double new_velocity = a->velocity + dv;
    a->position += 0.5 * (a->velocity + new_velocity) * dt;
    a->velocity = new_velocity;
}

void axis_stop(axis_t *a, double dt)
{
    double amax = a->limits.max_acceleration;
    double dv = clamp(-a->velocity, -amax * dt, amax * dt);
    double new_velocity = a->velocity + dv;
    a->position += 0.5 * (a->velocity + new_velocity) * dt;
    a->velocity = new_velocity;
}

void reference_at(const reference_t *r, double t, double *angle, double *velocity)
{
    double dt = t - r->stamp;
    if (dt <= 0.0) {
        /* max(dt, -max_extrapolation): the first unless the second is larger */
        double m = -r->max_extrapolation > dt ? -r->max_extrapolation : dt;
        *angle = r->angle + r->velocity * m;
        *velocity = r->velocity;
    } else if (dt > r->max_extrapolation) {
        *angle = r->angle + r->velocity * r->max_extrapolation;
        *velocity = 0.0;
    } else {
        *angle = r->angle + r->velocity * dt;
        *velocity = r->velocity;
    }
}

void motion_advance(axis_t *axes, int n_axes, double t_start, double dt, double max_substep,
                    motion_targets_fn targets, void *ctx)
{
    if (dt <= 0.0) return;
    if (n_axes > MOTION_MAX_AXES) n_axes = MOTION_MAX_AXES;
    /* n = max(1, math.ceil(dt / max_substep)); h = dt / n */
    double q = ceil(dt / max_substep);
    uint64_t n = q >= 18446744073709551616.0 ? UINT64_MAX : q >= 1.0 ? (uint64_t)q : 1u;
    double h = dt / (double)n;
    double target[MOTION_MAX_AXES], feed_forward[MOTION_MAX_AXES];
    for (uint64_t i = 1; i <= n; i++) {
        if (!targets(ctx, t_start + h * (double)i, target, feed_forward)) {
            for (int k = 0; k < n_axes; k++) axis_stop(&axes[k], h);
        } else {
            for (int k = 0; k < n_axes; k++) axis_step(&axes[k], h, target[k], feed_forward[k]);
        }
    }
}

double motion_quantize(double angle, uint32_t counts_per_turn)
{
    double step = MOTION_TWO_PI / (double)counts_per_turn;
    return floor(angle / step + 0.5) * step;
}
