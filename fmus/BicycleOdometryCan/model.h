/* BicycleOdometryCan: z/zi as BicycleOdometry (encoder_odometry.h: z[10] the held steering angle); the frame
 * checks' state in ls. */
#define N_Z 11
#define N_ZI (1 * 2 + 1)
#include "lsbus_odometry_state.h"
