/* Omni3OdometryCan: the Omni3Odometry estimator (inverse omni Jacobian, docs/models.md §8) as an FMI-LS-BUS
 * CAN node (fmus/_native/lsbus_odometry.h): WMR_ENC_01 (wheels 1, 2) and WMR_ENC_23 (Ticks2: wheel 3) in. */
#define N_WHEELS 3
#define HAS_AUX 0
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    double w[3] = {ds[0] / V(r), ds[1] / V(r), ds[2] / V(r)};
    (void)alpha;
    wmr_omni3_forward(V(theta_0), V(R_b), V(r), w, dx, dy, dphi);
}
