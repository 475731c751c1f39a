/* Differential drive kinematics (MODELS.md §2, §3): wheel speeds to pose. */
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    *v = V(r) * (V(omega_L) + V(omega_R)) / 2.0;
    *omega = V(r) * (V(omega_R) - V(omega_L)) / V(L);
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
