/* Bicycle / tricycle / Ackermann mean-model dynamics without tyre slip (MODELS.md §6, §7, §10,
 * wmr_fmu.models.dynamics.BicycleDynamics, steering="angle"): state [x, y, phi, alpha, v]; alpha
 * = clip(input, ±alpha_max) imposed at the step start and held, then n_sub RK4 sub-steps of
 * x' = [v cos phi, v sin phi, v tan(alpha)/d, 0, v'], v' = e tau/(m + K k²), K = J + m a² + J_s,
 * k = tan(alpha)/d, e = 1/r (drive 1 = rear) or 1/(r cos alpha) (drive 2 = front). */
#include <math.h>

#include "steer.h"
#include "wmr_math.h"

#define ALPHA (inst->s.z[0])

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

WmrStatus model_step(Instance *inst, double h) {
    double s[5] = {V(x), V(y), V(phi), saturate(V(alpha), V(alpha_max)), V(v)};
    wmr_rk4(rhs, s, 5, h, I(n_sub), inst);
    V(x) = s[0];
    V(y) = s[1];
    V(phi) = s[2];
    ALPHA = saturate(s[3], V(alpha_max));
    V(v) = s[4];
    return WMR_OK;
}
