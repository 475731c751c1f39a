/* Mecanum odometry from four wheel encoders through Mecanum.forward (MODELS.md §8). */
#define N_WHEELS 4
#define HAS_AUX 0
#include "encoder_odometry.h"

static int64_t count_in(const Instance *inst, int i) {
    return i == 0 ? I(count_FL) : i == 1 ? I(count_FR) : i == 2 ? I(count_RL) : I(count_RR);
}

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double fl = ds[0] / V(r), fr = ds[1] / V(r), rl = ds[2] / V(r), rr = ds[3] / V(r), q = V(r) / 4.0;
    (void)alpha;
    *dx = q * (fl + fr + rl + rr);
    *dy = q * (-fl + fr + rl - rr);
    *dphi = q / (V(l_x) + V(l_y)) * (-fl + fr - rl + rr);
}

