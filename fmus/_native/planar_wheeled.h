/* A rigid body with a free planar twist nu = [v_x, v_y, omega] and N_WHEELS wheels tied
 * to it by a constant Jacobian W (theta' = W nu), as wmr_fmu.models.dynamics._PlanarWheeled:
 * M_body = diag(m, m, J) + I_w W'W, nu' = M_body^-1 (W'(tau - c_w W nu) + m [omega v_y, -omega v_x, 0]);
 * state [x, y, phi, v_x, v_y, omega, theta_1..N] in the outputs. The including model.c
 * defines N_WHEELS, jacobian(inst, W), the input and angle/speed accessors below and
 * model_check; this header gives the rest of the model. */
#ifndef WMR_PLANAR_WHEELED_H
#define WMR_PLANAR_WHEELED_H

#include <math.h>

#include "wmr_fmu.h"
#include "wmr_math.h"

#define N_PW (6 + N_WHEELS)

static void jacobian(const Instance *inst, double W[N_WHEELS][3]);
static double wheel_torque(const Instance *inst, int i);
static double *wheel_angle(Instance *inst, int i);
static double *wheel_speed(Instance *inst, int i);

/* 3x3 inverse by the adjugate */
static void inv3(const double A[3][3], double X[3][3]) {
    double det;
    int i, j;
    X[0][0] = A[1][1] * A[2][2] - A[1][2] * A[2][1];
    X[0][1] = A[0][2] * A[2][1] - A[0][1] * A[2][2];
    X[0][2] = A[0][1] * A[1][2] - A[0][2] * A[1][1];
    X[1][0] = A[1][2] * A[2][0] - A[1][0] * A[2][2];
    X[1][1] = A[0][0] * A[2][2] - A[0][2] * A[2][0];
    X[1][2] = A[0][2] * A[1][0] - A[0][0] * A[1][2];
    X[2][0] = A[1][0] * A[2][1] - A[1][1] * A[2][0];
    X[2][1] = A[0][1] * A[2][0] - A[0][0] * A[2][1];
    X[2][2] = A[0][0] * A[1][1] - A[0][1] * A[1][0];
    det = A[0][0] * X[0][0] + A[0][1] * X[1][0] + A[0][2] * X[2][0];
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) X[i][j] /= det;
}

static void pw_rhs(const double *s, double *ds, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double W[N_WHEELS][3], M[3][3] = {{0}}, Mi[3][3], Q[3] = {0, 0, 0}, f[3];
    double vx = s[3], vy = s[4], w = s[5], c = cos(s[2]), sn = sin(s[2]);
    int i, j, k;
    jacobian(inst, W);
    M[0][0] = V(m);
    M[1][1] = V(m);
    M[2][2] = V(J);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double acc = 0.0;
            for (k = 0; k < N_WHEELS; k++) acc += W[k][i] * W[k][j];
            M[i][j] += V(I_w) * acc;
        }
    inv3(M, Mi);
    for (k = 0; k < N_WHEELS; k++) {
        double spin = W[k][0] * vx + W[k][1] * vy + W[k][2] * w, e = wheel_torque(inst, k) - V(c_w) * spin;
        for (i = 0; i < 3; i++) Q[i] += W[k][i] * e;
        ds[6 + k] = spin;
    }
    f[0] = Q[0] + V(m) * (w * vy);
    f[1] = Q[1] + V(m) * (-w * vx);
    f[2] = Q[2] + V(m) * (0.0 * w);
    ds[0] = c * vx - sn * vy;
    ds[1] = sn * vx + c * vy;
    ds[2] = w;
    for (i = 0; i < 3; i++) ds[3 + i] = Mi[i][0] * f[0] + Mi[i][1] * f[1] + Mi[i][2] * f[2];
}

static void pw_get(Instance *inst, double s[N_PW]) {
    int k;
    s[0] = V(x); s[1] = V(y); s[2] = V(phi); s[3] = V(v_x); s[4] = V(v_y); s[5] = V(omega);
    for (k = 0; k < N_WHEELS; k++) s[6 + k] = *wheel_angle(inst, k);
}

static void pw_set(Instance *inst, const double s[N_PW]) {
    int k;
    V(x) = s[0]; V(y) = s[1]; V(phi) = s[2]; V(v_x) = s[3]; V(v_y) = s[4]; V(omega) = s[5];
    for (k = 0; k < N_WHEELS; k++) *wheel_angle(inst, k) = s[6 + k];
}

void model_init(Instance *inst) {
    double s[N_PW] = {0};
    s[0] = V(x0);
    s[1] = V(y0);
    s[2] = V(phi0);
    pw_set(inst, s);
}

void model_outputs(Instance *inst) {
    double W[N_WHEELS][3];
    int k;
    jacobian(inst, W);
    for (k = 0; k < N_WHEELS; k++) *wheel_speed(inst, k) = W[k][0] * V(v_x) + W[k][1] * V(v_y) + W[k][2] * V(omega);
}

WmrStatus model_step(Instance *inst, double h) {
    double s[N_PW];
    pw_get(inst, s);
    wmr_rk4(pw_rhs, s, N_PW, h, I(n_sub), inst);
    pw_set(inst, s);
    return WMR_OK;
}

/* ME states: the pose and the twist (the wheel angles are not variables and feed nothing) */
void model_derivatives(Instance *inst, double dx[]) {
    double s[N_PW], ds[N_PW];
    int k;
    pw_get(inst, s);
    pw_rhs(s, ds, inst);
    for (k = 0; k < 6; k++) dx[k] = ds[k];
}

#endif
