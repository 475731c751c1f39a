/* Unicycle / synchronous drive dynamics (docs/models.md §10, §8, wmr_fmu.models.dynamics.UnicycleDynamics):
 * state [x, y, phi, v, omega], v' = (F - c_v v)/m, omega' = (tau - c_omega omega)/J,
 * n_sub fixed RK4 sub-steps per communication step. */
#include <math.h>

#include "wmr_fmu.h"

#define ODE_N 5
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_REAL(v), ODE_REAL(omega)}
#include "ode_model.h"

static void rhs(const double *s, double *ds, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    ds[0] = s[3] * cos(s[2]);
    ds[1] = s[3] * sin(s[2]);
    ds[2] = s[4];
    ds[3] = (V(F) - V(c_v) * s[3]) / V(m);
    ds[4] = (V(tau) - V(c_omega) * s[4]) / V(J);
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(v) = V(v0);
    V(omega) = V(omega0);
}

void model_outputs(Instance *inst) { (void)inst; }
