/* MecanumOdometryCan: z/zi as MecanumOdometry (encoder_odometry.h); the frame checks' state in ls. */
#define N_Z 11
#define N_ZI (2 * 4 + 1)
#include "lsbus_odometry_state.h"
