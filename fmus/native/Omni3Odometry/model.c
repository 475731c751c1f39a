/* Omni-wheel odometry from three encoders through the inverse of the omni Jacobian (MODELS.md §8). */
#define N_WHEELS 3
#define HAS_AUX 0
#include "encoder_odometry.h"

#define WMR_PI 3.141592653589793

static int64_t count_in(const Instance *inst, int i) { return i == 0 ? I(count_1) : i == 1 ? I(count_2) : I(count_3); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double J[3][3], A[3][3], det, w[3];
    int i;
    (void)alpha;
    for (i = 0; i < 3; i++) {
        double th = V(theta_0) + 2.0 * WMR_PI * i / 3;
        J[i][0] = -sin(th) / V(r);
        J[i][1] = cos(th) / V(r);
        J[i][2] = V(R_b) / V(r);
        w[i] = ds[i] / V(r);
    }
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
    *dx = (A[0][0] * w[0] + A[0][1] * w[1] + A[0][2] * w[2]) / det;
    *dy = (A[1][0] * w[0] + A[1][1] * w[1] + A[1][2] * w[2]) / det;
    *dphi = (A[2][0] * w[0] + A[2][1] * w[1] + A[2][2] * w[2]) / det;
}

static WmrStatus check_drive(Instance *inst) {
    if (!(V(R_b) > 0.0)) return wmr_fail(inst, "R_b must be > 0, got %.17g", V(R_b));
    return WMR_OK;
}
