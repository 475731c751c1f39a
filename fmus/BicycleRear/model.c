/* Rear-wheel-driven bicycle (MODELS.md §6): v = v_r, omega = v_r tan(alpha)/d,
 * alpha saturated to ±alpha_max. */
#include "steer.h"
#define TWIST_FORWARD
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    wmr_bicycle_rear_forward(V(v_r), V(alpha), V(alpha_max), V(d), v, omega);
}

static void extra_outputs(Instance *inst) { forward(inst, &V(v), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    if (!(V(d) > 0.0)) return wmr_fail(inst, "d must be > 0, got %.17g", V(d));
    if (check_alpha_max(inst, V(alpha_max)) != WMR_OK) return WMR_ERROR;
    return check_integrator(inst);
}
