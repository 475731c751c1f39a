/* Omni3OdometryCan: z/zi as Omni3Odometry (encoder_odometry.h); the frame checks' state in ls. */
#define N_Z 11
#define N_ZI (3 * 2 + 1)
#include "lsbus_odometry_state.h"
