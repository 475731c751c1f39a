/* DC motor with gearbox (MODELS.md §11): L_a i' = u - R_a i - k_e N omega_w, |u| <= u_max,
 * tau = eta N k_t i. For held u, omega_w the current is stepped exactly:
 * i(T) = i_ss + (i0 - i_ss) exp(-T R_a/L_a), i_ss = (u - k_e N omega_w)/R_a (L_a = 0: i = i_ss). */
#include <math.h>

#include "wmr_fmu.h"

WmrStatus model_check(Instance *inst) {
    if (!(V(R_a) > 0.0)) return wmr_fail(inst, "R_a must be > 0, got %.17g", V(R_a));
    if (!(V(L_a) >= 0.0)) return wmr_fail(inst, "L_a must be >= 0, got %.17g", V(L_a));
    if (!(V(k_t) > 0.0)) return wmr_fail(inst, "k_t must be > 0, got %.17g", V(k_t));
    if (!(V(k_e) > 0.0)) return wmr_fail(inst, "k_e must be > 0, got %.17g", V(k_e));
    if (!(V(N) > 0.0)) return wmr_fail(inst, "N must be > 0, got %.17g", V(N));
    if (!(V(eta) > 0.0 && V(eta) <= 1.0)) return wmr_fail(inst, "eta must be in (0.0, 1.0], got %.17g", V(eta));
    if (!(V(u_max) > 0.0)) return wmr_fail(inst, "u_max must be > 0, got %.17g", V(u_max));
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
