/* DiffDriveOdometry: z[0..8] pose covariance P (row major), z[9] time of the last reading;
 * zi[0], zi[1] last counter readings, zi[2] 1 once a reading is latched, zi[3], zi[4]
 * cumulative signed counts (the no-loss distance). */
#define N_Z 10
#define N_ZI 5
