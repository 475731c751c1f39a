/* Omni3Dynamics: pose and twist in the outputs, z[0..2] the wheel angles. */
#define N_Z 3
