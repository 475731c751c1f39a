/* BicycleOdometryCan: the BicycleOdometry estimator (docs/models.md §6; drive 1 front, 2 rear) as an
 * FMI-LS-BUS CAN node (fmus/_native/lsbus_odometry.h): WMR_ENC_01 (Ticks0) and WMR_STEER in. */
#define N_WHEELS 1
#define HAS_AUX 1
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    wmr_steered_forward(I(drive), ds[0], alpha, V(alpha_max), V(d), dx, dphi);
    *dy = 0.0;
}
