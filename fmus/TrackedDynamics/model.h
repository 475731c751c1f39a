/* TrackedDynamics: the state [x, y, phi, v_x, v_y, omega, omega_L, omega_R, theta_L, theta_R] lives in the outputs. */
#define N_Z 0
