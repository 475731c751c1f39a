/* Bicycle / tricycle / Ackermann mean-model dynamics without tyre slip (docs/models.md §6, §7, §10,
 * wmr_fmu.models.dynamics.BicycleDynamics, steering="angle"): state [x, y, phi, alpha, v]; alpha
 * = clip(input, ±alpha_max) imposed at the step start and held, then n_sub RK4 sub-steps of
 * x' = [v cos phi, v sin phi, v tan(alpha)/d, 0, v'], v' = e tau/(m + K k²), K = J + m a² + J_s,
 * k = tan(alpha)/d, e = 1/r (drive 1 = rear) or 1/(r cos alpha) (drive 2 = front). */
#include <math.h>

#include "kinematics.h"

#define ALPHA (inst->s.z[0])
#define ODE_N 5
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_Z(0), ODE_REAL(v)}
#define ODE_BEFORE_STEP(inst) (ALPHA = wmr_saturate(V(alpha), V(alpha_max)))
#define ODE_AFTER_STEP(inst) (ALPHA = wmr_saturate(ALPHA, V(alpha_max)))
#include "ode_model.h"

static void rhs(const double *x, double *dx, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double alpha = x[3], v = x[4], gamma = 0.0, K = V(J) + V(m) * (V(a) * V(a)) + V(J_s);
    double c = cos(alpha), k = tan(alpha) / V(d), e = I(drive) == 1 ? 1.0 / V(r) : 1.0 / (V(r) * c);
    dx[0] = v * cos(x[2]);
    dx[1] = v * sin(x[2]);
    dx[2] = v * tan(alpha) / V(d);
    dx[3] = gamma;
    dx[4] = (e * V(tau) - K * k * gamma * v / (V(d) * c * c)) / (V(m) + K * k * k);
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
    ALPHA = 0.0;
}

void model_outputs(Instance *inst) {
    V(omega) = V(v) * tan(ALPHA) / V(d);
    V(v_s) = V(v) / cos(ALPHA);
    V(omega_w) = (I(drive) == 1 ? V(v) : V(v_s)) / V(r);
}
