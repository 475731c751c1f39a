/* DCMotor: the state, the armature current, is the output i. */
#define N_Z 0
