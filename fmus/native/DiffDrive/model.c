/* Differential drive kinematics (MODELS.md §2, §3): wheel speeds to pose. */
#include <math.h>

#include "wmr_fmu.h"
#include "wmr_math.h"

WmrStatus model_check(Instance *inst) {
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(L) > 0.0)) return wmr_fail(inst, "L must be > 0, got %.17g", V(L));
    if (I(integrator) < 1 || I(integrator) > 3)
        return wmr_fail(inst, "integrator must be one of 1=euler, 2=rk2, 3=exact, got %d", (int)I(integrator));
    return WMR_OK;
}

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
}

static void forward(const Instance *inst, double *v, double *omega) {
    *v = V(r) * (V(omega_L) + V(omega_R)) / 2.0;
    *omega = V(r) * (V(omega_R) - V(omega_L)) / V(L);
}

void model_outputs(Instance *inst) {
    forward(inst, &V(v), &V(omega));
}

WmrStatus model_step(Instance *inst, double h) {
    double v, omega, q[3] = {V(x), V(y), V(phi)};
    forward(inst, &v, &omega);
    wmr_body_step(q, v * h, 0.0 * h, omega * h, I(integrator) - 1);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    return WMR_OK;
}

void model_derivatives(Instance *inst, double dx[]) {
    double v, omega;
    forward(inst, &v, &omega);
    dx[0] = v * cos(V(phi));
    dx[1] = v * sin(V(phi));
    dx[2] = omega;
}
