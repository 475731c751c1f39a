/* Synchronous drive as the unicycle (docs/models.md §2, §8): inputs v, omega. */
#include "twist_drive.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    *v_x = V(v);
    *v_y = 0.0;
    *omega = V(omega);
}

static void extra_outputs(Instance *inst) { (void)inst; }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
