/* BicycleOdometry: z[0..8] P, z[9] time of the last reading, z[10] the held steering angle;
 * zi: last readings, latched flag, cumulative counts. */
#define N_Z 11
#define N_ZI (2 * 1 + 1)
