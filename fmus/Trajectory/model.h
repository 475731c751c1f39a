/* Trajectory: z[0] is the time the reference is evaluated at; z[1] the lemniscate period. */
#define N_Z 2
