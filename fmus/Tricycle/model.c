/* Tricycle (MODELS.md §6): the bicycle of its drive (front: v_s at the steered
 * wheel; rear: v_s at the rear-axle midpoint, alpha saturated) plus the rear
 * wheel speeds (v ∓ omega l/2)/r. drive: 1 = front, 2 = rear. */
#include "steer.h"
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    if (I(drive) == 1) {
        *v = V(v_s) * cos(V(alpha));
        *omega = V(v_s) * sin(V(alpha)) / V(d);
    } else {
        *v = V(v_s);
        *omega = V(v_s) * tan(saturate(V(alpha), V(alpha_max))) / V(d);
    }
}

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    forward(inst, v_x, omega);
    *v_y = 0.0;
}

static void extra_outputs(Instance *inst) {
    forward(inst, &V(v), &V(omega));
    wheel_pair(V(v), V(omega) * V(l) / 2.0, V(r), &V(omega_RL), &V(omega_RR));
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
