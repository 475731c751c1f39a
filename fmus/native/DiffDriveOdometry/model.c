/* Differential-drive odometry from two wrapping encoders (MODELS.md §4,
 * wmr_fmu.models.odometry.DiffDriveOdometry with the FMU adapter's timing):
 * the first step latches the readings; each later step takes the signed increments
 * dn = sign-extended (n - n_prev) mod 2^bits, ds = r 2 pi dn/cpr, integrates the body
 * displacement with the chosen integrator and propagates the covariance
 * P+ = F_q P F_q' + G diag(k |ds|) G', G = F_d B. */
#include <math.h>
#include <stdint.h>

#include "wmr_fmu.h"
#include "wmr_math.h"

#define WMR_TWO_PI (2.0 * 3.141592653589793)
#define P_(i, j) (inst->s.z[3 * (i) + (j)])
#define T_LAST (inst->s.z[9])
#define LAST(k) (inst->s.zi[k])
#define LATCHED (inst->s.zi[2])
#define TOTAL(k) (inst->s.zi[3 + (k)])

WmrStatus model_check(Instance *inst) {
    if (!(V(r) > 0.0)) return wmr_fail(inst, "r must be > 0, got %.17g", V(r));
    if (!(V(L) > 0.0)) return wmr_fail(inst, "L must be > 0, got %.17g", V(L));
    if (I(cpr) < 1) return wmr_fail(inst, "cpr must be > 0, got %d", (int)I(cpr));
    if (I(bits) < 2 || I(bits) > 32) return wmr_fail(inst, "bits must be in 2..32, got %d", (int)I(bits));
    if (!(V(k) >= 0.0)) return wmr_fail(inst, "k must be >= 0, got %.17g", V(k));
    if (I(integrator) < 1 || I(integrator) > 3)
        return wmr_fail(inst, "integrator must be one of 1=euler, 2=rk2, 3=exact, got %d", (int)I(integrator));
    return WMR_OK;
}

void model_init(Instance *inst) {
    int k;
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(v) = 0.0;
    V(omega) = 0.0;
    for (k = 0; k < 10; k++) inst->s.z[k] = 0.0;
    for (k = 0; k < 5; k++) inst->s.zi[k] = 0;
}

void model_outputs(Instance *inst) {
    V(var_x) = P_(0, 0);
    V(var_y) = P_(1, 1);
    V(var_phi) = P_(2, 2);
}

/* counter reading taken modulo 2^bits */
static int64_t counter(int64_t n, int bits) {
    int64_t mod = (int64_t)1 << bits, m = n % mod;
    return m < 0 ? m + mod : m;
}

/* signed increment in [-2^(bits-1), 2^(bits-1)) (odometry.wrap_delta) */
static int64_t wrap_delta(int64_t u, int64_t u_prev, int bits) {
    int64_t mod = (int64_t)1 << bits, half = mod >> 1, d = (u - u_prev + half) % mod;
    return (d < 0 ? d + mod : d) - half;
}

/* DiffDrive.forward on wheel angles ds/r: (dx, dphi) */
static void body(const Instance *inst, double ds_L, double ds_R, double *dx, double *dphi) {
    double wl = ds_L / V(r), wr = ds_R / V(r);
    *dx = V(r) * (wl + wr) / 2.0;
    *dphi = V(r) * (wr - wl) / V(L);
}

/* odometry._sinc_and_derivative */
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

/* odometry.step_jacobians for dy = 0 (F_q, F_d of body_step) */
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

WmrStatus model_step(Instance *inst, double h) {
    double t = inst->s.time, ds[2], dx, dphi, Fq[3][3], Fd[3][3], B[3][2], G[3][2], Q[2], T[3][3], Pn[3][3];
    double q[3], dt;
    int64_t u[2];
    int i, j, m, bits = I(bits);
    (void)h;
    u[0] = counter(I(count_L), bits);
    u[1] = counter(I(count_R), bits);
    if (!LATCHED) {
        LAST(0) = u[0];
        LAST(1) = u[1];
        LATCHED = 1;
        T_LAST = t;
        return WMR_OK;
    }
    dt = t - T_LAST;
    if (!(dt > 0.0)) return wmr_fail(inst, "dt must be > 0, got %.17g", dt);
    for (m = 0; m < 2; m++) {
        int64_t dn = wrap_delta(u[m], LAST(m), bits);
        LAST(m) = u[m];
        TOTAL(m) += dn;
        ds[m] = V(r) * WMR_TWO_PI * (double)dn / (double)I(cpr);
    }
    body(inst, ds[0], ds[1], &dx, &dphi);
    jacobians(V(phi), dx, 0.0, dphi, I(integrator) - 1, Fq, Fd);
    /* B = the body displacement of a unit travel of each wheel */
    body(inst, 1.0, 0.0, &B[0][0], &B[2][0]);
    body(inst, 0.0, 1.0, &B[0][1], &B[2][1]);
    B[1][0] = B[1][1] = 0.0;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 2; j++) G[i][j] = Fd[i][0] * B[0][j] + Fd[i][1] * B[1][j] + Fd[i][2] * B[2][j];
    Q[0] = V(k) * fabs(ds[0]);
    Q[1] = V(k) * fabs(ds[1]);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) T[i][j] = Fq[i][0] * P_(0, j) + Fq[i][1] * P_(1, j) + Fq[i][2] * P_(2, j);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++)
            Pn[i][j] = (T[i][0] * Fq[j][0] + T[i][1] * Fq[j][1] + T[i][2] * Fq[j][2])
                       + (G[i][0] * Q[0] * G[j][0] + G[i][1] * Q[1] * G[j][1]);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) P_(i, j) = Pn[i][j];
    q[0] = V(x);
    q[1] = V(y);
    q[2] = V(phi);
    wmr_body_step(q, dx, 0.0, dphi, I(integrator) - 1);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    V(v) = dx / dt;
    V(omega) = dphi / dt;
    T_LAST = t;
    return WMR_OK;
}
