/* Front-wheel-driven tricycle towing a trailer (docs/models.md §6):
 * q = [x, y, phi, theta_t], v = v_s cos(alpha), omega = v_s sin(alpha)/d,
 * theta_t' = (v sin(beta) - e omega cos(beta))/L_t with beta = phi - theta_t;
 * trailer axle x_t = x - e cos(phi) - L_t cos(theta_t) (same for y with sin). */
#include <math.h>

#include "kinematics.h"

#define ODE_N 4
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_REAL(theta_t)}
#define ODE_METHOD(inst) I(integrator)
#include "ode_model.h"

static void rhs(const double *q, double *dq, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double v, w, b = q[2] - q[3];
    wmr_bicycle_front_forward(V(v_s), V(alpha), V(d), &v, &w);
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
