/* WheelSpeedPI: z[0] is the integral part of the output. */
#define N_Z 1
