/* BicycleSteerRate: the state [x, y, phi, alpha] lives in the outputs. */
#define N_Z 0
