/* Wheel-speed PI controller with output limits and clamping anti-windup
 * (wmr_fmu.models.control): e = omega_ref - omega_meas at the step start,
 * u = clip(K_p e + z, u_min, u_max); z+ = clip(z + K_i T e, u_min, u_max) unless
 * the unclipped output is past a limit and e pushes further out. */
#include "wmr_fmu.h"

#define Z (inst->s.z[0])

static double clip(double v, double lo, double hi) { return v < lo ? lo : v > hi ? hi : v; }

WmrStatus model_check(Instance *inst) {
    /* the declared bounds (K_p, K_i, finite limits) are checked before: DECLARED_CHECKS */
    if (!(V(u_min) < V(u_max)))
        return wmr_fail(inst, "u_min must be < u_max, got u_min=%.17g, u_max=%.17g", V(u_min), V(u_max));
    return WMR_OK;
}

void model_init(Instance *inst) { Z = V(z0); }

void model_outputs(Instance *inst) {
    double e = V(omega_ref) - V(omega_meas);
    V(u) = clip(V(K_p) * e + Z, V(u_min), V(u_max));
}

WmrStatus model_step(Instance *inst, double h) {
    double e = V(omega_ref) - V(omega_meas), u = V(K_p) * e + Z;
    int frozen = (u > V(u_max) && e > 0.0) || (u < V(u_min) && e < 0.0);
    if (!frozen) Z = clip(Z + V(K_i) * h * e, V(u_min), V(u_max));
    return WMR_OK;
}
