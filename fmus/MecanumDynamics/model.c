/* Mecanum platform dynamics (docs/models.md §8, §10, wmr_fmu.models.dynamics.MecanumDynamics):
 * roller Jacobian W = [[1, -1, -k], [1, 1, k], [1, 1, -k], [1, -1, k]]/r, k = l_x + l_y,
 * wheels FL, FR, RL, RR. */
#define N_WHEELS 4
#define WHEEL_ANGLES ODE_Z(0), ODE_Z(1), ODE_Z(2), ODE_Z(3)
#include "planar_wheeled.h"

static void jacobian(const Instance *inst, double W[N_WHEELS][3]) { wmr_mecanum_jacobian(V(r), V(l_x), V(l_y), W); }

static double wheel_torque(const Instance *inst, int i) {
    return i == 0 ? V(tau_FL) : i == 1 ? V(tau_FR) : i == 2 ? V(tau_RL) : V(tau_RR);
}

static double *wheel_speed(Instance *inst, int i) {
    return i == 0 ? &V(omega_FL) : i == 1 ? &V(omega_FR) : i == 2 ? &V(omega_RL) : &V(omega_RR);
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
