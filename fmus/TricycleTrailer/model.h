/* TricycleTrailer: the state [x, y, phi, theta_t] lives in the outputs. */
#define N_Z 0
