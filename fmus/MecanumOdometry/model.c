/* Mecanum odometry from four wheel encoders through Mecanum.forward (docs/models.md §8). */
#define N_WHEELS 4
#define HAS_AUX 0
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) {
    return i == 0 ? U(count_FL) : i == 1 ? U(count_FR) : i == 2 ? U(count_RL) : U(count_RR);
}

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double w[4] = {ds[0] / V(r), ds[1] / V(r), ds[2] / V(r), ds[3] / V(r)};
    (void)alpha;
    wmr_mecanum_forward(V(r), V(l_x), V(l_y), w, dx, dy, dphi);
}

