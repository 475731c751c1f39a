/* Tricycle (docs/models.md §6): the bicycle of its drive (front: v_s at the steered
 * wheel; rear: v_s at the rear-axle midpoint, alpha saturated) plus the rear
 * wheel speeds (v ∓ omega l/2)/r. drive: 1 = front, 2 = rear. */
#include "kinematics.h"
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
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
