/* Tricycle odometry from the steered wheel's encoder and the steering angle (MODELS.md §6,
 * TricycleOdometry encoders="steered": the front-driven bicycle's kinematics). */
#define N_WHEELS 1
#define HAS_AUX 1
#include "encoder_odometry.h"

static int64_t count_in(const Instance *inst, int i) { (void)i; return I(count_S); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    *dx = ds[0] * cos(alpha);
    *dy = 0.0;
    *dphi = ds[0] * sin(alpha) / V(d);
}

