/* Tracked: the pose lives in the output variables x, y, phi (no extra state). */
#define N_Z 0
