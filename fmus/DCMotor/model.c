/* DC motor with gearbox (docs/models.md §11): L_a i' = u - R_a i - k_e N omega_w, |u| <= u_max,
 * tau = eta N k_t i. For held u, omega_w the current is stepped exactly:
 * i(T) = i_ss + (i0 - i_ss) exp(-T R_a/L_a), i_ss = (u - k_e N omega_w)/R_a (L_a = 0: i = i_ss). */
#include <math.h>

#include "wmr_fmu.h"

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) { V(i) = V(i0); }

void model_outputs(Instance *inst) {
    V(tau) = V(eta) * V(N) * V(k_t) * V(i);
    V(omega_m) = V(N) * V(omega_w);
}

WmrStatus model_step(Instance *inst, double h) {
    double u = V(u) < -V(u_max) ? -V(u_max) : V(u) > V(u_max) ? V(u_max) : V(u);
    double i_ss = (u - V(k_e) * V(N) * V(omega_w)) / V(R_a);
    double e = V(L_a) > 0.0 ? exp(-h * V(R_a) / V(L_a)) : 0.0;
    V(i) = i_ss + (V(i) - i_ss) * e;
    return WMR_OK;
}
