/* Car odometry (docs/models.md §7): rear-axle travel the mean of the rear wheels', heading change
 * from the mean steering angle through Ackermann.forward (alpha saturated). */
#define N_WHEELS 2
#define HAS_AUX 1
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) { return i == 0 ? U(count_RL) : U(count_RR); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    wmr_bicycle_rear_forward(0.5 * (ds[0] + ds[1]), alpha, V(alpha_max), V(d), dx, dphi);
    *dy = 0.0;
}

