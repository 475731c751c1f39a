/* Differential-drive odometry from the two wheel encoders through DiffDrive.forward
 * (docs/models.md §4, wmr_fmu.models.odometry.DiffDriveOdometry with the FMU adapter's timing). */
#define N_WHEELS 2
#define HAS_AUX 0
#include "encoder_odometry.h"
#include "kinematics.h"

static uint64_t count_in(const Instance *inst, int i) { return i == 0 ? U(count_L) : U(count_R); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    (void)alpha;
    wmr_diffdrive_forward(V(r), V(L), ds[0] / V(r), ds[1] / V(r), dx, dphi);
    *dy = 0.0;
}

