/* DiffDriveGyroOdometry: z[0..15] P (4x4, row-major, over x, y, phi, b_g), z[16] time of the last
 * reading, z[17] the held gyro rate, z[18] the bias estimate; zi: last readings, latched flag,
 * cumulative counts (encoder_odometry.h's layout). */
#define N_Z 19
#define N_ZI (2 * 2 + 1)
