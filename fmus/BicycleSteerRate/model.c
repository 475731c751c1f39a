/* Rear-driven bicycle with the steering rate as input (MODELS.md §6):
 * q = [x, y, phi, alpha], q' = [v cos phi, v sin phi, v tan(alpha)/d, gamma],
 * alpha held in ±alpha_max (gamma pushing outwards at the limit is ignored). */
#include <math.h>

#include "steer.h"
#include "substep.h"

static void rhs(const double *q, double *dq, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double alpha = saturate(q[3], V(alpha_max)), gamma = V(gamma);
    int at_limit = (alpha >= V(alpha_max) && gamma > 0.0) || (alpha <= -V(alpha_max) && gamma < 0.0);
    dq[0] = V(v) * cos(q[2]);
    dq[1] = V(v) * sin(q[2]);
    dq[2] = V(v) * tan(alpha) / V(d);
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

WmrStatus model_step(Instance *inst, double h) {
    double q[4] = {V(x), V(y), V(phi), V(alpha)};
    sub_step(rhs, q, 4, h, I(n_sub), I(integrator), inst);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    V(alpha) = saturate(q[3], V(alpha_max));
    return WMR_OK;
}

void model_derivatives(Instance *inst, double dx[]) {
    double q[4] = {V(x), V(y), V(phi), V(alpha)};
    rhs(q, dx, inst);
}
