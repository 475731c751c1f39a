/* Skid-steer odometry from the two sprocket encoders through Tracked.forward (MODELS.md §8). */
#define N_WHEELS 2
#define HAS_AUX 0
#include "encoder_odometry.h"

static int64_t count_in(const Instance *inst, int i) { return i == 0 ? I(count_L) : I(count_R); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double V_L = V(r) * (ds[0] / V(r)), V_R = V(r) * (ds[1] / V(r));
    double y_l = V(chi) * V(B) / 2.0, y_r = -y_l, span = y_l - y_r, w = (V_R - V_L) / span;
    (void)alpha;
    *dx = (V_R * y_l - V_L * y_r) / span;
    *dy = -V(x_v) * w;
    *dphi = w;
}

