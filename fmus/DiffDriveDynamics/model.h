/* DiffDriveDynamics: the state [x, y, phi, v, omega, theta_L, theta_R] lives in the outputs. */
#define N_Z 0
