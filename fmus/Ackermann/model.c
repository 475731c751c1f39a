/* Ackermann-steered car (MODELS.md §7), written with tan(alpha) so alpha = 0 is exact:
 * omega = v tan(alpha)/d; front angles atan2(d t, d ∓ l t/2); rear wheel speeds
 * (v ∓ omega l/2)/r; front sign(v) hypot(v ∓ omega l/2, omega d)/r (front radius = r). */
#include "steer.h"
#include "twist_drive.h"

static void forward(const Instance *inst, double *v, double *omega) {
    *v = V(v);
    *omega = V(v) * tan(saturate(V(alpha), V(alpha_max))) / V(d);
}

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    forward(inst, v_x, omega);
    *v_y = 0.0;
}

static void extra_outputs(Instance *inst) {
    double v, w, ws[4], t = tan(saturate(V(alpha), V(alpha_max))), dt = V(d) * t;
    forward(inst, &v, &w);
    V(alpha_L) = atan2(dt, V(d) - V(l) * t / 2.0);
    V(alpha_R) = atan2(dt, V(d) + V(l) * t / 2.0);
    ackermann_wheel_speeds(v, w, V(d), V(l), V(r), ws);
    V(omega_RL) = ws[0];
    V(omega_RR) = ws[1];
    V(omega_FL) = ws[2];
    V(omega_FR) = ws[3];
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}
