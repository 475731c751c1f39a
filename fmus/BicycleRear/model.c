/* Rear-wheel-driven bicycle (MODELS.md §6): v = v_r, omega = v_r tan(alpha)/d,
 * alpha saturated to ±alpha_max. */
#include "steer.h"
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    *v = V(v_r);
    *omega = V(v_r) * tan(saturate(V(alpha), V(alpha_max))) / V(d);
}

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    forward(inst, v_x, omega);
    *v_y = 0.0;
}

static void extra_outputs(Instance *inst) { forward(inst, &V(v), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
