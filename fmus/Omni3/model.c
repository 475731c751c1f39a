/* Three omni wheels (90° rollers) at theta_i = theta_0 + 2 pi i/3 on radius R_b (docs/models.md §8):
 * inverse kinematics omega_i = (-sin theta_i v_x + cos theta_i v_y + R_b omega)/r; the forward
 * kinematics is its pseudo-inverse, for three wheels the inverse of the 3x3 matrix J. */
#include "kinematics.h"
#include "twist_drive.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    double w[3] = {V(omega_1), V(omega_2), V(omega_3)};
    wmr_omni3_forward(V(theta_0), V(R_b), V(r), w, v_x, v_y, omega);
}

static void extra_outputs(Instance *inst) { twist(inst, &V(v_x), &V(v_y), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
