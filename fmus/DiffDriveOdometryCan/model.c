/* DiffDriveOdometryCan: the DiffDriveOdometry estimator (DiffDrive.forward, docs/models.md §4) as an
 * FMI-LS-BUS CAN node (fmus/_native/lsbus_odometry.h): WMR_ENC_01 in, pose and frames out. */
#define N_WHEELS 2
#define HAS_AUX 0
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    (void)alpha;
    wmr_diffdrive_forward(V(r), V(L), ds[0] / V(r), ds[1] / V(r), dx, dphi);
    *dy = 0.0;
}
