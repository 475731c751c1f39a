/* Bicycle odometry from the encoded wheel and the measured steering angle (docs/models.md §6):
 * drive 1 = front (encoder on the steered wheel, BicycleFront), 2 = rear (BicycleRear, alpha saturated). */
#define N_WHEELS 1
#define HAS_AUX 1
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) { (void)i; return U(count); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    wmr_steered_forward(I(drive), ds[0], alpha, V(alpha_max), V(d), dx, dphi);
    *dy = 0.0;
}

