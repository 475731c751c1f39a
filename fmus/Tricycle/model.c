/* Tricycle (MODELS.md §6): the bicycle of its drive (front: v_s at the steered
 * wheel; rear: v_s at the rear-axle midpoint, alpha saturated) plus the rear
 * wheel speeds (v ∓ omega l/2)/r. drive: 1 = front, 2 = rear. */
#include "steer.h"
#define TWIST_FORWARD
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    wmr_steered_forward(I(drive), V(v_s), V(alpha), V(alpha_max), V(d), v, omega);
}

static void extra_outputs(Instance *inst) {
    forward(inst, &V(v), &V(omega));
    wmr_diffdrive_inverse(V(r), V(l), V(v), V(omega), &V(omega_RL), &V(omega_RR));
}

WmrStatus model_check(Instance *inst) {
    if (I(drive) < 1 || I(drive) > 2)
        return wmr_fail(inst, "drive must be one of 1=front, 2=rear, got %d", (int)I(drive));
    if (!(V(l) > 0.0)) return wmr_fail(inst, "l must be > 0, got %.17g", V(l));
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(d) > 0.0)) return wmr_fail(inst, "d must be > 0, got %.17g", V(d));
    if (I(drive) == 2 && check_alpha_max(inst, V(alpha_max)) != WMR_OK) return WMR_ERROR;
    return check_integrator(inst);
}
