/* Front-wheel-driven bicycle (MODELS.md §6): v = v_s cos(alpha), omega = v_s sin(alpha)/d. */
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    *v = V(v_s) * cos(V(alpha));
    *omega = V(v_s) * sin(V(alpha)) / V(d);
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
