/* Three-wheeled omnidirectional platform dynamics (docs/models.md §8, §10,
 * wmr_fmu.models.dynamics.OmniDynamics, n = 3): W rows (-sin th_i, cos th_i, R_b)/r,
 * th_i = theta_0 + 2 pi i/3; wheels numbered 1..3 in the FMU. */
#define N_WHEELS 3
#define WHEEL_ANGLES ODE_Z(0), ODE_Z(1), ODE_Z(2)
#include "planar_wheeled.h"

static void jacobian(const Instance *inst, double W[N_WHEELS][3]) { wmr_omni3_jacobian(V(theta_0), V(R_b), V(r), W); }

static double wheel_torque(const Instance *inst, int i) { return i == 0 ? V(tau_1) : i == 1 ? V(tau_2) : V(tau_3); }

static double *wheel_speed(Instance *inst, int i) { return i == 0 ? &V(omega_1) : i == 1 ? &V(omega_2) : &V(omega_3); }

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
