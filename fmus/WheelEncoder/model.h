/* WheelEncoder: no state; the count follows the input angle. */
#define N_Z 0
