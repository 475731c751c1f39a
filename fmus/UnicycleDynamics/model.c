/* Unicycle / synchronous drive dynamics (MODELS.md §10, §8, wmr_fmu.models.dynamics.UnicycleDynamics):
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
    if (!(V(m) > 0.0)) return wmr_fail(inst, "m must be > 0, got %.17g", V(m));
    if (!(V(J) > 0.0)) return wmr_fail(inst, "J must be > 0, got %.17g", V(J));
    if (!(V(c_v) >= 0.0)) return wmr_fail(inst, "c_v must be >= 0, got %.17g", V(c_v));
    if (!(V(c_omega) >= 0.0)) return wmr_fail(inst, "c_omega must be >= 0, got %.17g", V(c_omega));
    if (I(n_sub) < 1) return wmr_fail(inst, "n_sub must be in 1..inf, got %d", (int)I(n_sub));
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
