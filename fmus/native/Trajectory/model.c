/* Reference trajectory with differential-drive inverse kinematics (MODELS.md §5,
 * wmr_fmu.models.paths): a line, circle (signed radius) or lemniscate of Gerono placed
 * by (x0, y0, phi0); v = |p'|, omega = (x'y'' - y'x'')/|p'|², kappa = omega/v, and the
 * wheel speeds of DiffDrive.inverse. shape: 1 line, 2 circle, 3 lemniscate. */
#include <math.h>

#include "wmr_fmu.h"

#define WMR_PI 3.141592653589793
#define T_REF (inst->s.z[0])
#define PERIOD (inst->s.z[1])
#define N_LAP 4096

/* Lemniscate.lap_length: a * mean(hypot(cos u, cos 2u)) * 2 pi over N_LAP equal u (compensated sum) */
static double lap_length(double a) {
    double sum = 0.0, c = 0.0;
    int k;
    for (k = 0; k < N_LAP; k++) {
        double u = k * (2.0 * WMR_PI / N_LAP), y = hypot(cos(u), cos(2 * u)) - c, t = sum + y;
        c = (t - sum) - y;
        sum = t;
    }
    return a * (sum / N_LAP) * 2.0 * WMR_PI;
}

WmrStatus model_check(Instance *inst) {
    if (I(shape) < 1 || I(shape) > 3)
        return wmr_fail(inst, "shape must be one of 1=line, 2=circle, 3=lemniscate, got %d", (int)I(shape));
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(L) > 0.0)) return wmr_fail(inst, "L must be > 0, got %.17g", V(L));
    if (I(shape) == 2 && V(size) == 0.0) return wmr_fail(inst, "R must be nonzero (signed radius), got %.17g", V(size));
    if (I(shape) == 3 && !(V(size) > 0.0)) return wmr_fail(inst, "size must be > 0, got %.17g", V(size));
    if (!(V(speed) > 0.0)) return wmr_fail(inst, "speed must be > 0, got %.17g", V(speed));
    return WMR_OK;
}

void model_init(Instance *inst) {
    T_REF = 0.0;
    PERIOD = I(shape) == 3 ? lap_length(V(size)) / V(speed) : 0.0;
}

void model_outputs(Instance *inst) {
    double t = T_REF, a, b, da, db, dda, ddb, head, c = cos(V(phi0)), s = sin(V(phi0));
    double dx, dy, ddx, ddy, s2, speed, cross, half;
    if (I(shape) == 1) {
        a = V(speed) * t; b = 0.0; da = V(speed); db = 0.0; dda = ddb = 0.0; head = 0.0;
    } else if (I(shape) == 2) {
        double R = V(size), W = V(speed) / R, sn = sin(W * t), cs = cos(W * t);
        a = R * sn; b = R * (1 - cs);
        da = R * W * cs; db = R * W * sn;
        dda = -R * W * W * sn; ddb = R * W * W * cs;
        head = W * t;
    } else {
        double A = V(size), W = 2.0 * WMR_PI / PERIOD, u = W * t;
        double s1 = sin(u), c1 = cos(u), sn2 = sin(2 * u), c2 = cos(2 * u);
        a = A * s1; b = 0.5 * A * sn2;
        da = A * W * c1; db = A * W * c2;
        dda = -A * W * W * s1; ddb = -2 * A * W * W * sn2;
        head = -0.5 * WMR_PI + atan2(cos(u), -cos(2 * u));
    }
    V(x_ref) = (c * a - s * b) + V(x0);
    V(y_ref) = (s * a + c * b) + V(y0);
    dx = c * da - s * db;
    dy = s * da + c * db;
    ddx = c * dda - s * ddb;
    ddy = s * dda + c * ddb;
    s2 = dx * dx + dy * dy;
    speed = sqrt(s2);
    cross = dx * ddy - dy * ddx;
    V(phi_ref) = head + V(phi0) + 0.0;
    V(v_ref) = 1.0 * speed;
    V(omega_ref) = cross / s2;
    V(kappa_ref) = 1.0 * cross / (s2 * speed);
    half = V(omega_ref) * V(L) / 2.0;
    V(omega_L_ref) = (V(v_ref) - half) / V(r);
    V(omega_R_ref) = (V(v_ref) + half) / V(r);
}

WmrStatus model_step(Instance *inst, double h) {
    T_REF = inst->s.time + h;
    return WMR_OK;
}
