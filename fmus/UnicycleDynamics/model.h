/* UnicycleDynamics: the state [x, y, phi, v, omega] lives in the outputs. */
#define N_Z 0
