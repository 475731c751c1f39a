/* Tracked (skid-steer) vehicle with slip (MODELS.md §8): track ICRs y_l = -y_r = chi B/2,
 * vehicle ICR x_v; omega = (V_R - V_L)/(y_l - y_r), v_x = (V_R y_l - V_L y_r)/(y_l - y_r),
 * v_y = -x_v omega, V = r omega_sprocket. */
#include "kinematics.h"
#include "twist_drive.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    wmr_tracked_forward(V(r), V(B), V(chi), V(x_v), V(omega_L), V(omega_R), v_x, v_y, omega);
}

static void extra_outputs(Instance *inst) { twist(inst, &V(v_x), &V(v_y), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(B) > 0.0)) return wmr_fail(inst, "B must be > 0, got %.17g", V(B));
    if (!(V(chi) >= 1.0)) return wmr_fail(inst, "chi must be in [1.0, inf], got %.17g", V(chi));
    return check_integrator(inst);
}
