#include "kinematics.h"

#include <math.h>

#include "wmr_math.h"

double wmr_saturate(double alpha, double alpha_max) {
    return alpha < -alpha_max ? -alpha_max : alpha > alpha_max ? alpha_max : alpha;
}

static double sign(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0; }

/* wheels at -/+ half-track speed offset: ((v - half)/r, (v + half)/r), half = omega y [m/s] */
static void wheel_pair(double v, double half, double r, double *w_l, double *w_r) {
    *w_l = (v - half) / r;
    *w_r = (v + half) / r;
}

void wmr_diffdrive_forward(double r, double L, double w_L, double w_R, double *v, double *omega) {
    *v = r * (w_L + w_R) / 2.0;
    *omega = r * (w_R - w_L) / L;
}

void wmr_diffdrive_inverse(double r, double L, double v, double omega, double *w_L, double *w_R) {
    wheel_pair(v, omega * L / 2.0, r, w_L, w_R);
}

void wmr_tracked_forward(double r, double B, double chi, double x_v, double w_L, double w_R,
                         double *v_x, double *v_y, double *omega) {
    double V_L = r * w_L, V_R = r * w_R;
    double y_l = chi * B / 2.0, y_r = -y_l, span = y_l - y_r, w = (V_R - V_L) / span;
    *v_x = (V_R * y_l - V_L * y_r) / span;
    *v_y = -x_v * w;
    *omega = w;
}

void wmr_tracked_inverse(double r, double B, double chi, double v_x, double omega, double *w_L, double *w_R) {
    wheel_pair(v_x, omega * (chi * B / 2.0), r, w_L, w_R);
}

void wmr_mecanum_forward(double r, double l_x, double l_y, const double w[4], double *v_x, double *v_y, double *omega) {
    double fl = w[0], fr = w[1], rl = w[2], rr = w[3], q = r / 4.0;
    *v_x = q * (fl + fr + rl + rr);
    *v_y = q * (-fl + fr + rl - rr);
    *omega = q / (l_x + l_y) * (-fl + fr - rl + rr);
}

void wmr_mecanum_inverse(double r, double l_x, double l_y, double v_x, double v_y, double omega, double w[4]) {
    double kw = (l_x + l_y) * omega;
    w[0] = (v_x - v_y - kw) / r;
    w[1] = (v_x + v_y + kw) / r;
    w[2] = (v_x + v_y - kw) / r;
    w[3] = (v_x - v_y + kw) / r;
}

void wmr_mecanum_jacobian(double r, double l_x, double l_y, double W[4][3]) {
    static const double sgn[4][3] = {{1.0, -1.0, -1.0}, {1.0, 1.0, 1.0}, {1.0, 1.0, -1.0}, {1.0, -1.0, 1.0}};
    double k = l_x + l_y;
    int i;
    for (i = 0; i < 4; i++) {
        W[i][0] = sgn[i][0] / r;
        W[i][1] = sgn[i][1] / r;
        W[i][2] = (sgn[i][2] * k) / r;
    }
}

void wmr_omni3_jacobian(double theta_0, double R_b, double r, double W[3][3]) {
    int i;
    for (i = 0; i < 3; i++) {
        double th = theta_0 + 2.0 * WMR_PI * i / 3;
        W[i][0] = -sin(th) / r;
        W[i][1] = cos(th) / r;
        W[i][2] = R_b / r;
    }
}

void wmr_omni3_forward(double theta_0, double R_b, double r, const double w[3], double *v_x, double *v_y, double *omega) {
    double W[3][3], t[3];
    wmr_omni3_jacobian(theta_0, R_b, r, W);
    wmr_solve3(W, w, t);
    *v_x = t[0];
    *v_y = t[1];
    *omega = t[2];
}

void wmr_omni3_inverse(double theta_0, double R_b, double r, double v_x, double v_y, double omega, double w[3]) {
    double W[3][3];
    wmr_omni3_jacobian(theta_0, R_b, r, W);
    wmr_wheel_speeds(W, 3, v_x, v_y, omega, w);
}

void wmr_wheel_speeds(const double (*W)[3], int n, double v_x, double v_y, double omega, double *w) {
    int k;
    for (k = 0; k < n; k++) w[k] = W[k][0] * v_x + W[k][1] * v_y + W[k][2] * omega;
}

void wmr_bicycle_front_forward(double v_s, double alpha, double d, double *v, double *omega) {
    *v = v_s * cos(alpha);
    *omega = v_s * sin(alpha) / d;
}

void wmr_bicycle_front_inverse(double d, double v, double omega, double *v_s, double *alpha) {
    double sgn = v < 0 ? -1.0 : 1.0;
    *v_s = sgn * hypot(v, d * omega);
    *alpha = atan2(sgn * d * omega, sgn * v);
}

void wmr_bicycle_rear_forward(double v_r, double alpha, double alpha_max, double d, double *v, double *omega) {
    *v = v_r;
    *omega = v_r * tan(wmr_saturate(alpha, alpha_max)) / d;
}

void wmr_bicycle_rear_inverse(double d, double alpha_max, double v, double omega, double *v_r, double *alpha) {
    double sgn = v < 0 ? -1.0 : 1.0;
    *v_r = v;
    *alpha = wmr_saturate(atan2(sgn * d * omega, fabs(v)), alpha_max);
}

void wmr_bicycle_steer_rate_inverse(double d, double v, double omega, double kappa_dot, double *alpha, double *gamma) {
    double dk = d * omega / v;
    *gamma = d * kappa_dot / (1.0 + dk * dk);
    *alpha = atan(d * omega / v);
}

void wmr_steered_forward(int drive, double v_s, double alpha, double alpha_max, double d, double *v, double *omega) {
    if (drive == WMR_DRIVE_FRONT)
        wmr_bicycle_front_forward(v_s, alpha, d, v, omega);
    else
        wmr_bicycle_rear_forward(v_s, alpha, alpha_max, d, v, omega);
}

void wmr_steered_inverse(int drive, double d, double alpha_max, double v, double omega, double *v_s, double *alpha) {
    if (drive == WMR_DRIVE_FRONT)
        wmr_bicycle_front_inverse(d, v, omega, v_s, alpha);
    else
        wmr_bicycle_rear_inverse(d, alpha_max, v, omega, v_s, alpha);
}

void wmr_ackermann_angles(double alpha, double d, double l, double *alpha_L, double *alpha_R) {
    double t = tan(alpha), dt = d * t;
    *alpha_L = atan2(dt, d - l * t / 2.0);
    *alpha_R = atan2(dt, d + l * t / 2.0);
}

void wmr_ackermann_wheel_speeds(double v, double omega, double d, double l, double r, double w[4]) {
    double half = omega * l / 2.0, wd = omega * d;
    wheel_pair(v, half, r, &w[0], &w[1]);
    w[2] = sign(v) * hypot(v - half, wd) / r;
    w[3] = sign(v) * hypot(v + half, wd) / r;
}

void wmr_ackermann_inverse(double d, double l, double r, double alpha_max, double v, double omega,
                           double *alpha, double w[4]) {
    double v_r, v_body, yaw;
    wmr_bicycle_rear_inverse(d, alpha_max, v, omega, &v_r, alpha);
    wmr_bicycle_rear_forward(v_r, *alpha, alpha_max, d, &v_body, &yaw);
    wmr_ackermann_wheel_speeds(v_body, yaw, d, l, r, w);
}
