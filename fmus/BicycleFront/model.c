/* Front-wheel-driven bicycle (docs/models.md §6): v = v_s cos(alpha), omega = v_s sin(alpha)/d. */
#include "kinematics.h"
#define TWIST_FORWARD
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    wmr_bicycle_front_forward(V(v_s), V(alpha), V(d), v, omega);
}

static void extra_outputs(Instance *inst) { forward(inst, &V(v), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
