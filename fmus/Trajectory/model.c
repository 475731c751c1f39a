/* Reference trajectory with the inverse kinematics of a chosen drive (docs/models.md §5,
 * wmr_fmu.models.paths): a line, circle (signed radius) or lemniscate of Gerono placed
 * by (x0, y0, phi0); v = |p'|, omega = (x'y'' - y'x'')/|p'|², kappa = omega/v,
 * kappa_dot from the third derivative, and the drive inputs of paths.drive_inputs (each
 * drive's inverse). shape: 1 line, 2 circle, 3 lemniscate; drive: 1 diffdrive,
 * 2 unicycle, 3 bicycle_front, 4 bicycle_rear, 5 bicycle_steer_rate, 6 tricycle,
 * 7 ackermann, 8 mecanum, 9 omni3, 10 tracked; tricycle_drive: 1 front, 2 rear.
 * Outputs the chosen drive does not set are 0. */
#include <math.h>

#include "kinematics.h"
#include "kinematics.h"
#include "wmr_math.h"
#include "wmr_fmu.h"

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
    /* the declared bounds (enumerations, geometry, speed) are checked before: DECLARED_CHECKS */
    if (I(shape) == 2 && V(size) == 0.0) return wmr_fail(inst, "R must be nonzero (signed radius), got %.17g", V(size));
    if (I(shape) == 3 && !(V(size) > 0.0)) return wmr_fail(inst, "size must be > 0, got %.17g", V(size));
    return WMR_OK;
}

void model_init(Instance *inst) {
    T_REF = 0.0;
    PERIOD = I(shape) == 3 ? lap_length(V(size)) / V(speed) : 0.0;
}

/* Each drive's inverse kinematics (kinematics.h) of the path's v and omega */
static void drive_outputs(Instance *inst, double v, double omega, double kappa_dot) {
    V(omega_L_ref) = V(omega_R_ref) = V(v_s_ref) = V(v_r_ref) = V(alpha_ref) = V(gamma_ref) = 0.0;
    V(omega_FL_ref) = V(omega_FR_ref) = V(omega_RL_ref) = V(omega_RR_ref) = 0.0;
    V(omega_1_ref) = V(omega_2_ref) = V(omega_3_ref) = 0.0;
    switch (I(drive)) {
    case 1:
        wmr_diffdrive_inverse(V(r), V(L), v, omega, &V(omega_L_ref), &V(omega_R_ref));
        break;
    case 3:
        wmr_bicycle_front_inverse(V(d), v, omega, &V(v_s_ref), &V(alpha_ref));
        break;
    case 4:
        wmr_bicycle_rear_inverse(V(d), V(alpha_max), v, omega, &V(v_r_ref), &V(alpha_ref));
        break;
    case 5:
        wmr_bicycle_steer_rate_inverse(V(d), v, omega, kappa_dot, &V(alpha_ref), &V(gamma_ref));
        break;
    case 6:
        wmr_steered_inverse(I(tricycle_drive), V(d), V(alpha_max), v, omega, &V(v_s_ref), &V(alpha_ref));
        wmr_diffdrive_inverse(V(r), V(l), v, omega, &V(omega_RL_ref), &V(omega_RR_ref));
        break;
    case 7: {
        double ws[4];
        wmr_ackermann_inverse(V(d), V(l), V(r), V(alpha_max), v, omega, &V(alpha_ref), ws);
        V(omega_RL_ref) = ws[0];
        V(omega_RR_ref) = ws[1];
        V(omega_FL_ref) = ws[2];
        V(omega_FR_ref) = ws[3];
        break;
    }
    case 8: {
        double ws[4];
        wmr_mecanum_inverse(V(r), V(l_x), V(l_y), v, 0.0, omega, ws);
        V(omega_FL_ref) = ws[0];
        V(omega_FR_ref) = ws[1];
        V(omega_RL_ref) = ws[2];
        V(omega_RR_ref) = ws[3];
        break;
    }
    case 9: {
        double ws[3];
        wmr_omni3_inverse(V(theta_0), V(R_b), V(r), v, 0.0, omega, ws);
        V(omega_1_ref) = ws[0];
        V(omega_2_ref) = ws[1];
        V(omega_3_ref) = ws[2];
        break;
    }
    case 10:
        wmr_tracked_inverse(V(r), V(B), V(chi), v, omega, &V(omega_L_ref), &V(omega_R_ref));
        break;
    default: /* 2 unicycle: its inputs are v_ref, omega_ref */
        break;
    }
}

void model_outputs(Instance *inst) {
    double t = T_REF, a, b, da, db, dda, ddb, ddda, dddb, head, c = cos(V(phi0)), s = sin(V(phi0));
    double dx, dy, ddx, ddy, dddx, dddy, s2, speed, cross, dcross, kappa_dot;
    if (I(shape) == 1) {
        a = V(speed) * t; b = 0.0; da = V(speed); db = 0.0; dda = ddb = ddda = dddb = 0.0; head = 0.0;
    } else if (I(shape) == 2) {
        double R = V(size), W = V(speed) / R, sn = sin(W * t), cs = cos(W * t);
        a = R * sn; b = R * (1 - cs);
        da = R * W * cs; db = R * W * sn;
        dda = -R * W * W * sn; ddb = R * W * W * cs;
        ddda = -R * (W * W * W) * cs; dddb = -R * (W * W * W) * sn;
        head = W * t;
    } else {
        double A = V(size), W = 2.0 * WMR_PI / PERIOD, u = W * t;
        double s1 = sin(u), c1 = cos(u), sn2 = sin(2 * u), c2 = cos(2 * u);
        a = A * s1; b = 0.5 * A * sn2;
        da = A * W * c1; db = A * W * c2;
        dda = -A * W * W * s1; ddb = -2 * A * W * W * sn2;
        ddda = -A * (W * W * W) * c1; dddb = -4 * A * (W * W * W) * c2;
        head = -0.5 * WMR_PI + atan2(cos(u), -cos(2 * u));
    }
    V(x_ref) = (c * a - s * b) + V(x0);
    V(y_ref) = (s * a + c * b) + V(y0);
    dx = c * da - s * db;
    dy = s * da + c * db;
    ddx = c * dda - s * ddb;
    ddy = s * dda + c * ddb;
    dddx = c * ddda - s * dddb;
    dddy = s * ddda + c * dddb;
    s2 = dx * dx + dy * dy;
    speed = sqrt(s2);
    cross = dx * ddy - dy * ddx;
    dcross = dx * dddy - dy * dddx;
    kappa_dot = (dcross * s2 - 3.0 * cross * (dx * ddx + dy * ddy)) / (s2 * s2 * speed);
    V(phi_ref) = head + V(phi0) + 0.0;
    V(v_ref) = 1.0 * speed;
    V(omega_ref) = cross / s2;
    V(kappa_ref) = 1.0 * cross / (s2 * speed);
    drive_outputs(inst, V(v_ref), V(omega_ref), kappa_dot);
}

WmrStatus model_step(Instance *inst, double h) {
    T_REF = inst->s.time + h;
    return WMR_OK;
}
