/* Steering and wheel-speed helpers shared by the rear-driven bicycle, tricycle, Ackermann and Trajectory. */
#ifndef WMR_STEER_H
#define WMR_STEER_H

#include <math.h>

#include "wmr_fmu.h"

/* np.clip(alpha, -alpha_max, alpha_max) */
static double saturate(double alpha, double alpha_max) {
    return alpha < -alpha_max ? -alpha_max : alpha > alpha_max ? alpha_max : alpha;
}

/* wheels at -/+ half-track speed offset: ((v - half)/r, (v + half)/r), half = omega y [m/s] */
static inline void wheel_pair(double v, double half, double r, double *w_l, double *w_r) {
    *w_l = (v - half) / r;
    *w_r = (v + half) / r;
}

static inline double sign(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0; }

/* Ackermann.wheel_speeds for speed v and yaw rate w: rear (v -/+ w l/2)/r, front
 * sign(v) hypot(v -/+ w l/2, w d)/r; w[] = RL, RR, FL, FR [rad/s] */
static inline void ackermann_wheel_speeds(double v, double w, double d, double l, double r, double out[4]) {
    double half = w * l / 2.0, wd = w * d;
    wheel_pair(v, half, r, &out[0], &out[1]);
    out[2] = sign(v) * hypot(v - half, wd) / r;
    out[3] = sign(v) * hypot(v + half, wd) / r;
}

#endif
