/* AckermannOdometryCan: the AckermannOdometry estimator (docs/models.md §7: rear-axle travel the mean of the
 * rear wheels', heading from the held steering angle, saturated) as an FMI-LS-BUS CAN node
 * (fmus/_native/lsbus_odometry.h): WMR_ENC_01 (RL, RR) and WMR_STEER in. */
#define N_WHEELS 2
#define HAS_AUX 1
#include "lsbus_odometry.h"

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    wmr_bicycle_rear_forward(0.5 * (ds[0] + ds[1]), alpha, V(alpha_max), V(d), dx, dphi);
    *dy = 0.0;
}
