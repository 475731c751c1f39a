/* Front-wheel-driven tricycle towing a trailer (MODELS.md §6):
 * q = [x, y, phi, theta_t], v = v_s cos(alpha), omega = v_s sin(alpha)/d,
 * theta_t' = (v sin(beta) - e omega cos(beta))/L_t with beta = phi - theta_t;
 * trailer axle x_t = x - e cos(phi) - L_t cos(theta_t) (same for y with sin). */
#include <math.h>

#include "substep.h"

static void rhs(const double *q, double *dq, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double v = V(v_s) * cos(V(alpha)), w = V(v_s) * sin(V(alpha)) / V(d), b = q[2] - q[3];
    dq[0] = v * cos(q[2]);
    dq[1] = v * sin(q[2]);
    dq[2] = w;
    dq[3] = (v * sin(b) - V(e) * w * cos(b)) / V(L_t);
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(theta_t) = V(theta_t0);
}

void model_outputs(Instance *inst) {
    V(beta) = V(phi) - V(theta_t);
    V(x_t) = V(x) - V(e) * cos(V(phi)) - V(L_t) * cos(V(theta_t));
    V(y_t) = V(y) - V(e) * sin(V(phi)) - V(L_t) * sin(V(theta_t));
}

WmrStatus model_step(Instance *inst, double h) {
    double q[4] = {V(x), V(y), V(phi), V(theta_t)};
    sub_step(rhs, q, 4, h, I(n_sub), I(integrator), inst);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    V(theta_t) = q[3];
    return WMR_OK;
}

void model_derivatives(Instance *inst, double dx[]) {
    double q[4] = {V(x), V(y), V(phi), V(theta_t)};
    rhs(q, dx, inst);
}
