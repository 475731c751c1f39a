/* Omni-wheel odometry from three encoders through the inverse of the omni Jacobian (docs/models.md §8). */
#define N_WHEELS 3
#define HAS_AUX 0
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) { return i == 0 ? U(count_1) : i == 1 ? U(count_2) : U(count_3); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double w[3] = {ds[0] / V(r), ds[1] / V(r), ds[2] / V(r)};
    (void)alpha;
    wmr_omni3_forward(V(theta_0), V(R_b), V(r), w, dx, dy, dphi);
}

