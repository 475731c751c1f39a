/* TrackedOdometryCan: the TrackedOdometry estimator (Tracked.forward, docs/models.md §8) as an
 * FMI-LS-BUS CAN node (fmus/_native/lsbus_odometry.h): WMR_ENC_01 (left, right sprocket) in. */
#define N_WHEELS 2
#define HAS_AUX 0
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    (void)alpha;
    wmr_tracked_forward(V(r), V(B), V(chi), V(x_v), ds[0] / V(r), ds[1] / V(r), dx, dy, dphi);
}
