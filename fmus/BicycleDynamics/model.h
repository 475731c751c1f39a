/* BicycleDynamics: pose and v in the outputs, z[0] the steering angle alpha (imposed at each step start). */
#define N_Z 1
