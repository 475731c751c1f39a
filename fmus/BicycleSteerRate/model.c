/* Rear-driven bicycle with the steering rate as input (docs/models.md §6):
 * q = [x, y, phi, alpha], q' = [v cos phi, v sin phi, v tan(alpha)/d, gamma],
 * alpha held in ±alpha_max (gamma pushing outwards at the limit is ignored). */
#include <math.h>

#include "kinematics.h"

#define ODE_N 4
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_REAL(alpha)}
#define ODE_METHOD(inst) I(integrator)
#define ODE_AFTER_STEP(inst) (V(alpha) = wmr_saturate(V(alpha), V(alpha_max)))
#include "ode_model.h"

static void rhs(const double *q, double *dq, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double alpha = wmr_saturate(q[3], V(alpha_max)), gamma = V(gamma), v;
    int at_limit = (alpha >= V(alpha_max) && gamma > 0.0) || (alpha <= -V(alpha_max) && gamma < 0.0);
    wmr_bicycle_rear_forward(V(v), alpha, V(alpha_max), V(d), &v, &dq[2]);
    dq[0] = v * cos(q[2]);
    dq[1] = v * sin(q[2]);
    dq[3] = at_limit ? 0.0 : gamma;
}

WmrStatus model_check(Instance *inst) {
    /* the declared bounds (d, alpha_max, n_sub, integrator) are checked before: DECLARED_CHECKS */
    if (!(V(alpha0) >= -V(alpha_max) && V(alpha0) <= V(alpha_max)))
        return wmr_fail(inst, "alpha0 must be in [%.17g, %.17g], got %.17g", -V(alpha_max), V(alpha_max), V(alpha0));
    return WMR_OK;
}

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(alpha) = V(alpha0);
}

void model_outputs(Instance *inst) { (void)inst; }
