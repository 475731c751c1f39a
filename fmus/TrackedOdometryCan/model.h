/* TrackedOdometryCan: z/zi as TrackedOdometry (encoder_odometry.h); the frame checks' state in ls. */
#define N_Z 11
#define N_ZI (2 * 2 + 1)
#include "lsbus_odometry_state.h"
