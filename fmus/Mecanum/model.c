/* Mecanum platform, 45° rollers (MODELS.md §8), k = l_x + l_y:
 * v_x = r/4 (FL + FR + RL + RR), v_y = r/4 (-FL + FR + RL - RR), omega = r/(4k)(-FL + FR - RL + RR). */
#include "twist_drive.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    double fl = V(omega_FL), fr = V(omega_FR), rl = V(omega_RL), rr = V(omega_RR), q = V(r) / 4.0;
    *v_x = q * (fl + fr + rl + rr);
    *v_y = q * (-fl + fr + rl - rr);
    *omega = q / (V(l_x) + V(l_y)) * (-fl + fr - rl + rr);
}

static void extra_outputs(Instance *inst) { twist(inst, &V(v_x), &V(v_y), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
