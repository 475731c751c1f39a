/* Differential-drive odometry fused with a yaw-rate gyro: the EKF of
 * wmr_fmu.models.fusion.GyroOdometry over (x, y, phi, b_g) (docs/models.md §4, §11), with the
 * timing of the odometry FMUs: doStep(t_0) latches the readings, doStep(t_k) takes the increments
 * since t_(k-1) and the gyro rate set at t_(k-1). Translation from the wheels (slip model k), rotation
 * dphi = (omega_g - b) dt from the gyro; mode fused: the wheels' heading change is a measurement of
 * the bias. The counter arithmetic and the step Jacobians are encoder_odometry.h's. */
#define N_WHEELS 2
#define HAS_AUX 0
#define WMR_ODOMETRY_HELPERS_ONLY
#include "encoder_odometry.h"
#include "kinematics.h"

#define PG(i, j) (inst->s.z[4 * (i) + (j)])
#define G_T_LAST (inst->s.z[16])
#define G_HELD (inst->s.z[17])
#define G_BIAS (inst->s.z[18])
#define MODE_FUSED 1

static uint64_t count_in(const Instance *inst, int i) { return i == 0 ? U(count_L) : U(count_R); }

static void body(const Instance *inst, const double ds[N_WHEELS], double alpha, double *dx, double *dy, double *dphi) {
    (void)alpha;
    wmr_diffdrive_forward(V(r), V(L), ds[0] / V(r), ds[1] / V(r), dx, dphi);
    *dy = 0.0;
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    int k;
    for (k = 0; k < N_Z; k++) inst->s.z[k] = 0.0;
    for (k = 0; k < N_ZI; k++) inst->s.zi[k] = 0;
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    G_BIAS = V(bias0);
    PG(3, 3) = V(bias_sigma0) * V(bias_sigma0);
}

void model_outputs(Instance *inst) {
    V(bias) = G_BIAS;
    V(var_x) = PG(0, 0);
    V(var_y) = PG(1, 1);
    V(var_phi) = PG(2, 2);
    V(var_bias) = PG(3, 3);
}

/* the signed wheel travels [m] since the last readings, which it latches */
static void wheel_travel(Instance *inst, double ds[N_WHEELS]) {
    int m, bits = I(bits);
    for (m = 0; m < N_WHEELS; m++) {
        uint64_t u = counter(count_in(inst, m), bits);
        int64_t dn = wrap_delta(u, (uint64_t)LAST(m), bits);
        LAST(m) = (int64_t)u;
        TOTAL(m) += dn;
        ds[m] = V(r) * WMR_TWO_PI * (double)dn / (double)I(cpr);
    }
}

/* prediction: pose by the wheels' translation and the gyro's rotation, P+ = F P F' + Q */
static void predict(Instance *inst, const double ds[N_WHEELS], double w_g, double dt, const double B[3][N_WHEELS],
                    double dx, double dy) {
    double Fq[3][3], Fd[3][3], F[4][4], Q[4][4], G[3][N_WHEELS], Qs[N_WHEELS], T[4][4], q[3];
    double nd2 = V(noise_psd), dphi = (w_g - G_BIAS) * dt;
    int i, j, m, n;
    q[0] = V(x);
    q[1] = V(y);
    q[2] = V(phi);
    jacobians(q[2], dx, dy, dphi, I(integrator) - 1, Fq, Fd);
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) F[i][j] = Q[i][j] = 0.0;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) F[i][j] = Fq[i][j];
        F[i][3] = -dt * Fd[i][2];
    }
    F[3][3] = 1.0;
    for (m = 0; m < N_WHEELS; m++) Qs[m] = V(k) * fabs(ds[m]);
    for (i = 0; i < 3; i++)
        for (m = 0; m < N_WHEELS; m++) G[i][m] = Fd[i][0] * B[0][m] + Fd[i][1] * B[1][m];
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double gq = 0.0;
            for (m = 0; m < N_WHEELS; m++) gq += G[i][m] * Qs[m] * G[j][m];
            Q[i][j] = gq + nd2 * dt * Fd[i][2] * Fd[j][2];
        }
    Q[3][3] = V(bias_walk_psd) * dt;
    wmr_body_step(q, dx, dy, dphi, I(integrator) - 1);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            double s = 0.0;
            for (n = 0; n < 4; n++) s += F[i][n] * PG(n, j);
            T[i][j] = s;
        }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            double s = 0.0;
            for (n = 0; n < 4; n++) s += T[i][n] * F[j][n];
            PG(i, j) = s + Q[i][j];
        }
}

/* correction (mode fused): z = omega_g dt - dphi_wheels = b dt + noise, H = [0 0 0 dt] */
static void correct(Instance *inst, const double ds[N_WHEELS], double w_g, double dt, const double B[3][N_WHEELS],
                    double dphi_w) {
    double R = V(noise_psd) * dt, S, K[4], innov, A[4][4], T[4][4], Pn[4][4];
    int i, j, m, n;
    for (m = 0; m < N_WHEELS; m++) R += B[2][m] * V(k) * fabs(ds[m]) * B[2][m];
    S = dt * PG(3, 3) * dt + R;
    if (!(S > 0.0)) return;
    for (i = 0; i < 4; i++) K[i] = PG(i, 3) * dt / S;
    innov = w_g * dt - dphi_w - G_BIAS * dt;
    V(x) += K[0] * innov;
    V(y) += K[1] * innov;
    V(phi) += K[2] * innov;
    G_BIAS += K[3] * innov;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) A[i][j] = (i == j ? 1.0 : 0.0) - (j == 3 ? K[i] * dt : 0.0);
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            double s = 0.0;
            for (n = 0; n < 4; n++) s += A[i][n] * PG(n, j);
            T[i][j] = s;
        }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            double s = 0.0;
            for (n = 0; n < 4; n++) s += T[i][n] * A[j][n];
            Pn[i][j] = s + R * K[i] * K[j];
        }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) PG(i, j) = Pn[i][j];
}

WmrStatus model_step(Instance *inst, double h) {
    double t = inst->s.time, ds[N_WHEELS], e[N_WHEELS], B[3][N_WHEELS], dx, dy, dphi_w, dt, w_g;
    int i, j, m;
    (void)h;
    if (!LATCHED) {
        for (m = 0; m < N_WHEELS; m++) LAST(m) = (int64_t)counter(count_in(inst, m), I(bits));
        LATCHED = 1;
        G_T_LAST = t;
        G_HELD = V(omega_g);
        return WMR_OK;
    }
    dt = t - G_T_LAST;
    if (!(dt > 0.0)) return wmr_fail(inst, "dt must be > 0, got %.17g", dt);
    w_g = G_HELD;
    wheel_travel(inst, ds);
    body(inst, ds, 0.0, &dx, &dy, &dphi_w);
    for (m = 0; m < N_WHEELS; m++) {
        for (j = 0; j < N_WHEELS; j++) e[j] = j == m ? 1.0 : 0.0;
        body(inst, e, 0.0, &B[0][m], &B[1][m], &B[2][m]);
    }
    predict(inst, ds, w_g, dt, (const double(*)[N_WHEELS])B, dx, dy);
    if (I(mode) == MODE_FUSED) correct(inst, ds, w_g, dt, (const double(*)[N_WHEELS])B, dphi_w);
    for (i = 0; i < 4; i++)
        for (j = i + 1; j < 4; j++) PG(i, j) = PG(j, i) = 0.5 * (PG(i, j) + PG(j, i));
    G_T_LAST = t;
    G_HELD = V(omega_g);
    return WMR_OK;
}
