/* Differential drive kinematics (MODELS.md §2, §3): wheel speeds to pose. */
#include "kinematics.h"
#define TWIST_FORWARD
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    wmr_diffdrive_forward(V(r), V(L), V(omega_L), V(omega_R), v, omega);
}

static void extra_outputs(Instance *inst) { forward(inst, &V(v), &V(omega)); }

WmrStatus model_check(Instance *inst) {
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(L) > 0.0)) return wmr_fail(inst, "L must be > 0, got %.17g", V(L));
    return check_integrator(inst);
}
