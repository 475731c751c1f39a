/* The steering-limit check shared by the rear-driven bicycle, tricycle, Ackermann and Trajectory;
 * their kinematics are in kinematics.h. */
#ifndef WMR_STEER_H
#define WMR_STEER_H

#include "kinematics.h"
#include "wmr_fmu.h"

#define WMR_HALF_PI 1.5707963267948966

/* alpha_max must lie in (0, pi/2) (bicycle.check_alpha_max) */
static WmrStatus check_alpha_max(Instance *inst, double alpha_max) {
    if (!(alpha_max > 0.0 && alpha_max < WMR_HALF_PI))
        return wmr_fail(inst, "alpha_max must be in (0.0, %.17g), got %.17g", WMR_HALF_PI, alpha_max);
    return WMR_OK;
}

#endif
