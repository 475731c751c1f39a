/* MecanumDynamics: pose and twist in the outputs, z[0..3] the wheel angles theta_FL..theta_RR. */
#define N_Z 4
