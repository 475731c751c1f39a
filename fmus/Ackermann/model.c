/* Ackermann-steered car (docs/models.md §7), written with tan(alpha) so alpha = 0 is exact:
 * omega = v tan(alpha)/d; front angles atan2(d t, d ∓ l t/2); rear wheel speeds
 * (v ∓ omega l/2)/r; front sign(v) hypot(v ∓ omega l/2, omega d)/r (front radius = r). */
#include "kinematics.h"
#define TWIST_FORWARD
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    wmr_bicycle_rear_forward(V(v), V(alpha), V(alpha_max), V(d), v, omega);
}

static void extra_outputs(Instance *inst) {
    double v, w, ws[4];
    forward(inst, &v, &w);
    wmr_ackermann_angles(wmr_saturate(V(alpha), V(alpha_max)), V(d), V(l), &V(alpha_L), &V(alpha_R));
    wmr_ackermann_wheel_speeds(v, w, V(d), V(l), V(r), ws);
    V(omega_RL) = ws[0];
    V(omega_RR) = ws[1];
    V(omega_FL) = ws[2];
    V(omega_FR) = ws[3];
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
