/* Mecanum platform dynamics (MODELS.md §8, §10, wmr_fmu.models.dynamics.MecanumDynamics):
 * roller Jacobian W = [[1, -1, -k], [1, 1, k], [1, 1, -k], [1, -1, k]]/r, k = l_x + l_y,
 * wheels FL, FR, RL, RR. */
#define N_WHEELS 4
#include "planar_wheeled.h"

static void jacobian(const Instance *inst, double W[N_WHEELS][3]) {
    static const double sign[4][3] = {{1.0, -1.0, -1.0}, {1.0, 1.0, 1.0}, {1.0, 1.0, -1.0}, {1.0, -1.0, 1.0}};
    double k = V(l_x) + V(l_y);
    int i;
    for (i = 0; i < 4; i++) {
        W[i][0] = sign[i][0] / V(r);
        W[i][1] = sign[i][1] / V(r);
        W[i][2] = (sign[i][2] * k) / V(r);
    }
}

static double wheel_torque(const Instance *inst, int i) {
    return i == 0 ? V(tau_FL) : i == 1 ? V(tau_FR) : i == 2 ? V(tau_RL) : V(tau_RR);
}

static double *wheel_angle(Instance *inst, int i) { return &inst->s.z[i]; }

static double *wheel_speed(Instance *inst, int i) {
    return i == 0 ? &V(omega_FL) : i == 1 ? &V(omega_FR) : i == 2 ? &V(omega_RL) : &V(omega_RR);
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
