/* Three omni wheels (90° rollers) at theta_i = theta_0 + 2 pi i/3 on radius R_b (MODELS.md §8):
 * inverse kinematics omega_i = (-sin theta_i v_x + cos theta_i v_y + R_b omega)/r; the forward
 * kinematics is its pseudo-inverse, for three wheels the inverse of the 3x3 matrix J. */
#include "twist_drive.h"

#define WMR_PI 3.141592653589793

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    double J[3][3], A[3][3], det, w[3] = {V(omega_1), V(omega_2), V(omega_3)};
    int i;
    for (i = 0; i < 3; i++) {
        double th = V(theta_0) + 2.0 * WMR_PI * i / 3;
        J[i][0] = -sin(th) / V(r);
        J[i][1] = cos(th) / V(r);
        J[i][2] = V(R_b) / V(r);
    }
    /* adjugate: A = adj(J), J^-1 = A / det */
    A[0][0] = J[1][1] * J[2][2] - J[1][2] * J[2][1];
    A[0][1] = J[0][2] * J[2][1] - J[0][1] * J[2][2];
    A[0][2] = J[0][1] * J[1][2] - J[0][2] * J[1][1];
    A[1][0] = J[1][2] * J[2][0] - J[1][0] * J[2][2];
    A[1][1] = J[0][0] * J[2][2] - J[0][2] * J[2][0];
    A[1][2] = J[0][2] * J[1][0] - J[0][0] * J[1][2];
    A[2][0] = J[1][0] * J[2][1] - J[1][1] * J[2][0];
    A[2][1] = J[0][1] * J[2][0] - J[0][0] * J[2][1];
    A[2][2] = J[0][0] * J[1][1] - J[0][1] * J[1][0];
    det = J[0][0] * A[0][0] + J[0][1] * A[1][0] + J[0][2] * A[2][0];
    *v_x = (A[0][0] * w[0] + A[0][1] * w[1] + A[0][2] * w[2]) / det;
    *v_y = (A[1][0] * w[0] + A[1][1] * w[1] + A[1][2] * w[2]) / det;
    *omega = (A[2][0] * w[0] + A[2][1] * w[1] + A[2][2] * w[2]) / det;
}

static void extra_outputs(Instance *inst) { twist(inst, &V(v_x), &V(v_y), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(R_b) > 0.0)) return wmr_fail(inst, "R_b must be > 0, got %.17g", V(R_b));
    return check_integrator(inst);
}
