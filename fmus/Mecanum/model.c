/* Mecanum platform, 45° rollers (docs/models.md §8), k = l_x + l_y:
 * v_x = r/4 (FL + FR + RL + RR), v_y = r/4 (-FL + FR + RL - RR), omega = r/(4k)(-FL + FR - RL + RR). */
#include "kinematics.h"
#include "twist_drive.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    double w[4] = {V(omega_FL), V(omega_FR), V(omega_RL), V(omega_RR)};
    wmr_mecanum_forward(V(r), V(l_x), V(l_y), w, v_x, v_y, omega);
}

static void extra_outputs(Instance *inst) { twist(inst, &V(v_x), &V(v_y), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
