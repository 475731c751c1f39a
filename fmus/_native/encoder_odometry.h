/* Dead reckoning from N_WHEELS wrapping encoders through a drive's kinematics
 * (wmr_fmu.models.odometry.EncoderOdometry behind wmr_fmu.fmi.adapters.OdometryAdapter):
 * doStep(t_0) latches the readings; doStep(t_k) takes the signed increments since t_(k-1),
 * ds = r 2 pi dn/cpr, the body displacement body(ds, alpha_(k-1)), the step with the chosen
 * integrator, P+ = F_q P F_q' + G diag(k |ds|) G', G = F_d B, B = body of unit wheel travels.
 * The including model.c defines N_WHEELS, HAS_AUX (a measured steering angle input alpha,
 * held over the update interval), count_in(inst, i) and body(inst, ds, alpha, &dx, &dy, &dphi);
 * the parameters' bounds are declared in definition.py (DECLARED_CHECKS). This header gives
 * the model functions; with WMR_ODOMETRY_HELPERS_ONLY defined, only the counter arithmetic and the
 * step Jacobians (a model with its own state layout, e.g. DiffDriveGyroOdometry). */
#ifndef WMR_ENCODER_ODOMETRY_H
#define WMR_ENCODER_ODOMETRY_H

#include <math.h>
#include <stdint.h>

#include "wmr_fmu.h"
#include "wmr_math.h"

#define WMR_TWO_PI (2.0 * 3.141592653589793)
#define P_(i, j) (inst->s.z[3 * (i) + (j)])
#define T_LAST (inst->s.z[9])
#define AUX (inst->s.z[10])
#define LAST(k) (inst->s.zi[k])
#define LATCHED (inst->s.zi[N_WHEELS])
#define TOTAL(k) (inst->s.zi[N_WHEELS + 1 + (k)])

static uint64_t count_in(const Instance *inst, int i);
static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi);

#ifndef WMR_ODOMETRY_HELPERS_ONLY
WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    int k;
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(v) = 0.0;
    V(omega) = 0.0;
#ifdef RI_v_y
    V(v_y) = 0.0;
#endif
    for (k = 0; k < N_Z; k++) inst->s.z[k] = 0.0;
    for (k = 0; k < N_ZI; k++) inst->s.zi[k] = 0;
}

void model_outputs(Instance *inst) {
    V(var_x) = P_(0, 0);
    V(var_y) = P_(1, 1);
    V(var_phi) = P_(2, 2);
}
#endif

/* a reading modulo 2^bits, bits 2..64 (uint64 arithmetic, so 64-bit counters unwrap too) */
static uint64_t counter_mask(int bits) { return bits >= 64 ? ~(uint64_t)0 : ((uint64_t)1 << bits) - 1; }

static uint64_t counter(uint64_t n, int bits) { return n & counter_mask(bits); }

/* ((u - u_prev + 2^(bits-1)) mod 2^bits) - 2^(bits-1), in [-2^(bits-1), 2^(bits-1)) */
static int64_t wrap_delta(uint64_t u, uint64_t u_prev, int bits) {
    uint64_t half = (uint64_t)1 << (bits - 1), d = (u - u_prev + half) & counter_mask(bits);
    return d >= half ? (int64_t)(d - half) : -(int64_t)(half - d - 1) - 1;
}

static void sinc_d(double a, double *s, double *ds) {
    double a2 = a * a;
    if (fabs(a) < 1e-2) {
        *s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0;
        *ds = -a / 3.0 + a * a2 / 30.0;
    } else {
        *s = sin(a) / a;
        *ds = (cos(a) - sin(a) / a) / a;
    }
}

/* odometry.step_jacobians */
static void jacobians(double phi, double dx, double dy, double dphi, int method, double Fq[3][3], double Fd[3][3]) {
    double ang, s, ds, h, c, sn, gx, gy;
    int i, j;
    if (method == WMR_EULER) {
        ang = phi; s = 1.0; ds = 0.0; h = 0.0;
    } else if (method == WMR_RK2) {
        ang = phi + 0.5 * dphi; s = 1.0; ds = 0.0; h = 0.5;
    } else {
        ang = phi + 0.5 * dphi; h = 0.5;
        sinc_d(0.5 * dphi, &s, &ds);
        ds = 0.5 * ds;
    }
    c = cos(ang);
    sn = sin(ang);
    gx = c * dx - sn * dy;
    gy = sn * dx + c * dy;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) Fq[i][j] = Fd[i][j] = 0.0;
    Fq[2][2] = Fd[2][2] = 1.0;
    Fq[0][0] = Fq[1][1] = 1.0;
    Fq[0][2] = -s * gy;
    Fq[1][2] = s * gx;
    Fd[0][0] = Fd[1][1] = s * c;
    Fd[0][1] = -s * sn;
    Fd[1][0] = s * sn;
    Fd[0][2] = -h * s * gy + ds * gx;
    Fd[1][2] = h * s * gx + ds * gy;
}

#ifndef WMR_ODOMETRY_HELPERS_ONLY
static double aux_now(const Instance *inst) {
#if HAS_AUX
    return V(alpha);
#else
    (void)inst;
    return 0.0;
#endif
}

WmrStatus model_step(Instance *inst, double h) {
    double t = inst->s.time, ds[N_WHEELS], e[N_WHEELS], dx, dy, dphi, dt, q[3];
    double Fq[3][3], Fd[3][3], B[3][N_WHEELS], G[3][N_WHEELS], Q[N_WHEELS], T[3][3], Pn[3][3];
    uint64_t u[N_WHEELS];
    int i, j, m, bits = I(bits);
    (void)h;
    for (m = 0; m < N_WHEELS; m++) u[m] = counter(count_in(inst, m), bits);
    if (!LATCHED) {
        for (m = 0; m < N_WHEELS; m++) LAST(m) = (int64_t)u[m];
        LATCHED = 1;
        T_LAST = t;
        AUX = aux_now(inst);
        return WMR_OK;
    }
    dt = t - T_LAST;
    if (!(dt > 0.0)) return wmr_fail(inst, "dt must be > 0, got %.17g", dt);
    for (m = 0; m < N_WHEELS; m++) {
        int64_t dn = wrap_delta(u[m], (uint64_t)LAST(m), bits);
        LAST(m) = (int64_t)u[m];
        TOTAL(m) += dn;
        ds[m] = V(r) * WMR_TWO_PI * (double)dn / (double)I(cpr);
    }
    body(inst, ds, AUX, &dx, &dy, &dphi);
    jacobians(V(phi), dx, dy, dphi, I(integrator) - 1, Fq, Fd);
    for (m = 0; m < N_WHEELS; m++) {
        for (j = 0; j < N_WHEELS; j++) e[j] = j == m ? 1.0 : 0.0;
        body(inst, e, AUX, &B[0][m], &B[1][m], &B[2][m]);
    }
    for (i = 0; i < 3; i++)
        for (j = 0; j < N_WHEELS; j++) G[i][j] = Fd[i][0] * B[0][j] + Fd[i][1] * B[1][j] + Fd[i][2] * B[2][j];
    for (m = 0; m < N_WHEELS; m++) Q[m] = V(k) * fabs(ds[m]);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) T[i][j] = Fq[i][0] * P_(0, j) + Fq[i][1] * P_(1, j) + Fq[i][2] * P_(2, j);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double gq = 0.0;
            for (m = 0; m < N_WHEELS; m++) gq += G[i][m] * Q[m] * G[j][m];
            Pn[i][j] = (T[i][0] * Fq[j][0] + T[i][1] * Fq[j][1] + T[i][2] * Fq[j][2]) + gq;
        }
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) P_(i, j) = Pn[i][j];
    q[0] = V(x);
    q[1] = V(y);
    q[2] = V(phi);
    wmr_body_step(q, dx, dy, dphi, I(integrator) - 1);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    V(v) = dx / dt;
#ifdef RI_v_y
    V(v_y) = dy / dt;
#endif
    V(omega) = dphi / dt;
    T_LAST = t;
    AUX = aux_now(inst);
    return WMR_OK;
}
#endif /* WMR_ODOMETRY_HELPERS_ONLY */

#endif
