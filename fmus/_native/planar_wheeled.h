/* A rigid body with a free planar twist nu = [v_x, v_y, omega] and N_WHEELS wheels tied
 * to it by a constant Jacobian W (theta' = W nu), as wmr_fmu.models.dynamics._PlanarWheeled:
 * M_body = diag(m, m, J) + I_w W'W, nu' = M_body^-1 (W'(tau - c_w W nu) + m [omega v_y, -omega v_x, 0]);
 * state [x, y, phi, v_x, v_y, omega] in the outputs, the wheel angles theta_1..N in the slots
 * WHEEL_ANGLES (ode_model.h). The including model.c defines N_WHEELS, WHEEL_ANGLES,
 * jacobian(inst, W), the torque and speed accessors below and model_check; this header gives
 * the rest of the model. */
#ifndef WMR_PLANAR_WHEELED_H
#define WMR_PLANAR_WHEELED_H

#include <math.h>

#include "kinematics.h"
#include "wmr_fmu.h"
#include "wmr_math.h"

#define ODE_N (6 + N_WHEELS)
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_REAL(v_x), ODE_REAL(v_y), ODE_REAL(omega), WHEEL_ANGLES}
#include "ode_model.h"

static void jacobian(const Instance *inst, double W[N_WHEELS][3]);
static double wheel_torque(const Instance *inst, int i);
static double *wheel_speed(Instance *inst, int i);

static void rhs(const double *s, double *ds, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double W[N_WHEELS][3], M[3][3] = {{0}}, Mi[3][3], Q[3] = {0, 0, 0}, f[3], spin[N_WHEELS];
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
    wmr_inv3(M, Mi);
    wmr_wheel_speeds(W, N_WHEELS, vx, vy, w, spin);
    for (k = 0; k < N_WHEELS; k++) {
        double e = wheel_torque(inst, k) - V(c_w) * spin[k];
        for (i = 0; i < 3; i++) Q[i] += W[k][i] * e;
        ds[6 + k] = spin[k];
    }
    f[0] = Q[0] + V(m) * (w * vy);
    f[1] = Q[1] + V(m) * (-w * vx);
    f[2] = Q[2] + V(m) * (0.0 * w);
    ds[0] = c * vx - sn * vy;
    ds[1] = sn * vx + c * vy;
    ds[2] = w;
    for (i = 0; i < 3; i++) ds[3 + i] = Mi[i][0] * f[0] + Mi[i][1] * f[1] + Mi[i][2] * f[2];
}

void model_init(Instance *inst) {
    double s[ODE_N] = {0};
    s[0] = V(x0);
    s[1] = V(y0);
    s[2] = V(phi0);
    ode_set(inst, s);
}

void model_outputs(Instance *inst) {
    double W[N_WHEELS][3], w[N_WHEELS];
    int k;
    jacobian(inst, W);
    wmr_wheel_speeds(W, N_WHEELS, V(v_x), V(v_y), V(omega), w);
    for (k = 0; k < N_WHEELS; k++) *wheel_speed(inst, k) = w[k];
}

#endif
