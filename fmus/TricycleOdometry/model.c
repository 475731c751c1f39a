/* Tricycle odometry from the steered wheel's encoder and the steering angle (docs/models.md §6,
 * TricycleOdometry encoders="steered": the front-driven bicycle's kinematics). */
#define N_WHEELS 1
#define HAS_AUX 1
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) { (void)i; return U(count_S); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    wmr_bicycle_front_forward(ds[0], alpha, V(d), dx, dphi);
    *dy = 0.0;
}

