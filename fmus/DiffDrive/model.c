/* Differential drive kinematics (docs/models.md §2, §3): wheel speeds to pose. */
#include "kinematics.h"
#define TWIST_FORWARD
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    wmr_diffdrive_forward(V(r), V(L), V(omega_L), V(omega_R), v, omega);
}

static void extra_outputs(Instance *inst) { forward(inst, &V(v), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
