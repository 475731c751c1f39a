/* TricycleOdometryCan: the TricycleOdometry estimator (docs/models.md §6, encoder on the steered wheel: the
 * front-driven bicycle's kinematics) as an FMI-LS-BUS CAN node (fmus/_native/lsbus_odometry.h):
 * WMR_ENC_01 (Ticks0) and WMR_STEER in. */
#define N_WHEELS 1
#define HAS_AUX 1
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    wmr_bicycle_front_forward(ds[0], alpha, V(d), dx, dphi);
    *dy = 0.0;
}
