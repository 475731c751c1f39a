/* Gyro: z[0] last measurement, z[1] spare normal deviate; zi[0] 1 after the first step,
 * zi[1..4] xoshiro256** state, zi[5] 1 while z[1] holds a spare deviate. */
#define N_Z 2
#define N_ZI 6
