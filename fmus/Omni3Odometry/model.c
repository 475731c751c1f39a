/* Omni-wheel odometry from three encoders through the inverse of the omni Jacobian (MODELS.md §8). */
#define N_WHEELS 3
#define HAS_AUX 0
#include "encoder_odometry.h"

static int64_t count_in(const Instance *inst, int i) { return i == 0 ? I(count_1) : i == 1 ? I(count_2) : I(count_3); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double J[3][3], d[3], w[3];
    int i;
    (void)alpha;
    wmr_omni3_jacobian(V(theta_0), V(R_b), V(r), J);
    for (i = 0; i < 3; i++) w[i] = ds[i] / V(r);
    wmr_solve3(J, w, d);
    *dx = d[0];
    *dy = d[1];
    *dphi = d[2];
}

