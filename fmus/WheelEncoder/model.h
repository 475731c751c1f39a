/* WheelEncoder: z[0] theta at the last commit, z[1] effective angle, z[2] last step, z[3] slip kappa,
 * z[4] spare normal deviate; zi[0] 1 after the first step, zi[1] ideal count, zi[2] edges passed (mod miss_every),
 * zi[3] lost edges (mod 2^64), zi[4] reading noise, zi[5..8] xoshiro256** state, zi[9] 1 while z[4] holds a deviate. */
#define N_Z 5
#define N_ZI 10
