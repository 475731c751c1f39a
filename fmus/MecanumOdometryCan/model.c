/* MecanumOdometryCan: the MecanumOdometry estimator (Mecanum.forward, docs/models.md §8) as an
 * FMI-LS-BUS CAN node (fmus/_native/lsbus_odometry.h): WMR_ENC_01 (FL, FR) and WMR_ENC_23 (RL, RR) in. */
#define N_WHEELS 4
#define HAS_AUX 0
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double w[4] = {ds[0] / V(r), ds[1] / V(r), ds[2] / V(r), ds[3] / V(r)};
    (void)alpha;
    wmr_mecanum_forward(V(r), V(l_x), V(l_y), w, dx, dy, dphi);
}
