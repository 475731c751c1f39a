/* Tracked (skid-steer) vehicle with slip (docs/models.md §8): track ICRs y_l = -y_r = chi B/2,
 * vehicle ICR x_v; omega = (V_R - V_L)/(y_l - y_r), v_x = (V_R y_l - V_L y_r)/(y_l - y_r),
 * v_y = -x_v omega, V = r omega_sprocket. */
#include "kinematics.h"
#include "twist_drive.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    wmr_tracked_forward(V(r), V(B), V(chi), V(x_v), V(omega_L), V(omega_R), v_x, v_y, omega);
}

static void extra_outputs(Instance *inst) { twist(inst, &V(v_x), &V(v_y), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
