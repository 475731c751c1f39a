/* Skid-steer odometry from the two sprocket encoders through Tracked.forward (docs/models.md §8). */
#define N_WHEELS 2
#define HAS_AUX 0
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) { return i == 0 ? U(count_L) : U(count_R); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    (void)alpha;
    wmr_tracked_forward(V(r), V(B), V(chi), V(x_v), ds[0] / V(r), ds[1] / V(r), dx, dy, dphi);
}

