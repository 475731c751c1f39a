/* Pose and covariance recurrences over a series of steps: EncoderOdometry (docs/models.md §4) and
 * GyroOdometry (wheel odometry + gyro EKF, §11).
 * The same operations, in the same order, as odometry._scalar_step and fusion._gyro_step: compiled
 * with -ffp-contract=off each pair gives bit-equal results (sin/cos from the same libm). */
#include <math.h>
#include <stdint.h>

static double sinc_(double a) {
    if (fabs(a) < 1e-2) { double a2 = a * a; return 1.0 - a2 / 6.0 + a2 * a2 / 120.0; }
    return sin(a) / a;
}

static double dsinc_(double a, double s) {
    if (fabs(a) < 1e-2) return -a / 3.0 + a * a * a / 30.0;
    return (cos(a) - s) / a;
}

/* method: 0 euler, 1 rk2, 2 exact. pose[3], P[6] = p00 p01 p02 p11 p12 p22 (in: start, out: end).
 * d: n x 3 (dx, dy, dphi); B: n x 3 x m (b_step = 0: one B for every step); Q: n x m.
 * poses_out: n x 3; P_out: n x 6 (either may be NULL). */
void wmr_odometry_run(int64_t n, int64_t m, int method, double *pose, double *P, const double *d,
                      const double *B, int64_t b_step, const double *Q, double *poses_out, double *P_out) {
    double x = pose[0], y = pose[1], phi = pose[2];
    double p00 = P[0], p01 = P[1], p02 = P[2], p11 = P[3], p12 = P[4], p22 = P[5];
    for (int64_t k = 0; k < n; k++) {
        double dx = d[3 * k], dy = d[3 * k + 1], dphi = d[3 * k + 2];
        double ang, s, ds, h, sc;
        if (method == 0) { ang = phi; s = 1.0; ds = 0.0; h = 0.0; }
        else if (method == 1) { ang = phi + 0.5 * dphi; s = 1.0; ds = 0.0; h = 0.5; }
        else { ang = phi + 0.5 * dphi; h = 0.5; s = sinc_(0.5 * dphi); ds = 0.5 * dsinc_(0.5 * dphi, s); }
        sc = s;
        double c = cos(ang), sn = sin(ang);
        double gx = c * dx - sn * dy, gy = sn * dx + c * dy;
        double a = -s * gy, b = s * gx;
        double f00 = s * c, f01 = -s * sn, f02 = -h * s * gy + ds * gx;
        double f10 = s * sn, f11 = s * c, f12 = h * s * gx + ds * gy;
        double m02 = p02 + a * p22, m12 = p12 + b * p22;
        double n00 = (p00 + a * p02) + a * m02;
        double n01 = (p01 + a * p12) + b * m02;
        double n11 = (p11 + b * p12) + b * m12;
        double n02 = m02, n12 = m12, n22 = p22;
        const double *Bk = B + b_step * k;
        const double *Qk = Q + m * k;
        for (int64_t w = 0; w < m; w++) {
            double b0 = Bk[w], b1 = Bk[m + w], b2 = Bk[2 * m + w], q = Qk[w];
            double g0 = f00 * b0 + f01 * b1 + f02 * b2;
            double g1 = f10 * b0 + f11 * b1 + f12 * b2;
            double g2 = b2;
            n00 = n00 + g0 * g0 * q; n01 = n01 + g0 * g1 * q; n02 = n02 + g0 * g2 * q;
            n11 = n11 + g1 * g1 * q; n12 = n12 + g1 * g2 * q; n22 = n22 + g2 * g2 * q;
        }
        p00 = n00; p01 = n01; p02 = n02; p11 = n11; p12 = n12; p22 = n22;
        x = x + sc * (c * dx - sn * dy);
        y = y + sc * (sn * dx + c * dy);
        phi = phi + dphi;
        if (poses_out) { poses_out[3 * k] = x; poses_out[3 * k + 1] = y; poses_out[3 * k + 2] = phi; }
        if (P_out) { double *o = P_out + 6 * k; o[0] = p00; o[1] = p01; o[2] = p02; o[3] = p11; o[4] = p12; o[5] = p22; }
    }
    pose[0] = x; pose[1] = y; pose[2] = phi;
    P[0] = p00; P[1] = p01; P[2] = p02; P[3] = p11; P[4] = p12; P[5] = p22;
}

/* GyroOdometry (fusion.py) over a series of steps: the operations of fusion._gyro_step, in its order.
 * st[17] (in: start, out: end) = x y phi b, P upper triangle p00 p01 p02 p03 p11 p12 p13 p22 p23 p33,
 * window accumulators z T R. d: n x 5 (dx, dy, dphi_wheels, omega_g, dt); B: n x 3 x m (b_step = 0: one B);
 * Q: n x m wheel variances. out: n x 14 (x y phi b, P upper triangle) after each step. */
void wmr_gyro_run(int64_t n, int64_t m, int method, int fused, double nd2, double bw2, double window,
                  double qvar, double *st, const double *d, const double *B, int64_t b_step, const double *Q,
                  double *out) {
    double x = st[0], y = st[1], phi = st[2], bias = st[3];
    double p00 = st[4], p01 = st[5], p02 = st[6], p03 = st[7], p11 = st[8], p12 = st[9], p13 = st[10];
    double p22 = st[11], p23 = st[12], p33 = st[13], az = st[14], aT = st[15], aR = st[16];
    for (int64_t k = 0; k < n; k++) {
        const double *dk = d + 5 * k;
        double dx = dk[0], dy = dk[1], dphi_w = dk[2], w_g = dk[3], dt = dk[4];
        double dphi = (w_g - bias) * dt;
        double ang, s, ds, h;
        if (method == 0) { ang = phi; s = 1.0; ds = 0.0; h = 0.0; }
        else if (method == 1) { ang = phi + 0.5 * dphi; s = 1.0; ds = 0.0; h = 0.5; }
        else { ang = phi + 0.5 * dphi; h = 0.5; s = sinc_(0.5 * dphi); ds = 0.5 * dsinc_(0.5 * dphi, s); }
        double c = cos(ang), sn = sin(ang);
        double gx = c * dx - sn * dy, gy = sn * dx + c * dy;
        double a = -s * gy, b = s * gx;
        double f00 = s * c, f01 = -s * sn, f02 = -h * s * gy + ds * gx;
        double f10 = s * sn, f11 = s * c, f12 = h * s * gx + ds * gy;
        double e0 = -dt * f02, e1 = -dt * f12, e2 = -dt;
        double m00 = p00 + a * p02 + e0 * p03;
        double m01 = p01 + a * p12 + e0 * p13;
        double m02 = p02 + a * p22 + e0 * p23;
        double m03 = p03 + a * p23 + e0 * p33;
        double m11 = p11 + b * p12 + e1 * p13;
        double m12 = p12 + b * p22 + e1 * p23;
        double m13 = p13 + b * p23 + e1 * p33;
        double m22 = p22 + e2 * p23;
        double m23 = p23 + e2 * p33;
        double s00 = 0.0, s01 = 0.0, s11 = 0.0;
        const double *Bk = B + b_step * k;
        const double *Qk = Q + m * k;
        for (int64_t w = 0; w < m; w++) {
            double b0 = Bk[w], b1 = Bk[m + w], q = Qk[w];
            double g0 = f00 * b0 + f01 * b1;
            double g1 = f10 * b0 + f11 * b1;
            s00 = s00 + g0 * g0 * q;
            s01 = s01 + g0 * g1 * q;
            s11 = s11 + g1 * g1 * q;
        }
        double qn = nd2 * dt;
        p00 = (m00 + a * m02 + e0 * m03) + s00 + qn * (f02 * f02);
        p01 = (m01 + b * m02 + e1 * m03) + s01 + qn * (f02 * f12);
        p02 = (m02 + e2 * m03) + qn * f02;
        p03 = m03;
        p11 = (m11 + b * m12 + e1 * m13) + s11 + qn * (f12 * f12);
        p12 = (m12 + e2 * m13) + qn * f12;
        p13 = m13;
        p22 = (m22 + e2 * m23) + qn;
        p23 = m23;
        p33 = p33 + bw2 * dt;
        x = x + s * gx;
        y = y + s * gy;
        phi = phi + dphi;
        if (fused) {
            double z = w_g * dt - dphi_w, T = dt, r = 0.0, R;
            for (int64_t w = 0; w < m; w++) { double b2 = Bk[2 * m + w]; r = r + b2 * (Qk[w] * b2); }
            R = r + qn;
            if (window > 0) {
                az = az + z; aT = aT + dt; aR = aR + R;
                z = az; T = aT; R = aR;
                if (T >= window) {
                    r = 0.0;
                    for (int64_t w = 0; w < m; w++) { double b2 = Bk[2 * m + w]; r = r + b2 * (qvar * b2); }
                    R = R + r;
                    az = 0.0; aT = 0.0; aR = 0.0;
                } else {
                    R = -1.0;
                }
            }
            double S = T * p33 * T + R;
            if (R >= 0 && S > 0) {
                double k0 = p03 * T / S, k1 = p13 * T / S, k2 = p23 * T / S, k3 = p33 * T / S;
                double innov = z - bias * T;
                x = x + k0 * innov;
                y = y + k1 * innov;
                phi = phi + k2 * innov;
                bias = bias + k3 * innov;
                double u0 = k0 * T, u1 = k1 * T, u2 = k2 * T, u3 = k3 * T;
                double c03 = p03 - u0 * p33, c13 = p13 - u1 * p33, c23 = p23 - u2 * p33, c33 = p33 - u3 * p33;
                double r0 = R * k0, r1 = R * k1, r2 = R * k2, r3 = R * k3;
                double n00 = (p00 - u0 * p03) - u0 * c03 + r0 * k0;
                double n01 = (p01 - u0 * p13) - u1 * c03 + r0 * k1;
                double n02 = (p02 - u0 * p23) - u2 * c03 + r0 * k2;
                double n03 = c03 - u3 * c03 + r0 * k3;
                double n11 = (p11 - u1 * p13) - u1 * c13 + r1 * k1;
                double n12 = (p12 - u1 * p23) - u2 * c13 + r1 * k2;
                double n13 = c13 - u3 * c13 + r1 * k3;
                double n22 = (p22 - u2 * p23) - u2 * c23 + r2 * k2;
                double n23 = c23 - u3 * c23 + r2 * k3;
                double n33 = c33 - u3 * c33 + r3 * k3;
                p00 = n00; p01 = n01; p02 = n02; p03 = n03; p11 = n11;
                p12 = n12; p13 = n13; p22 = n22; p23 = n23; p33 = n33;
            }
        }
        if (out) {
            double *o = out + 14 * k;
            o[0] = x; o[1] = y; o[2] = phi; o[3] = bias;
            o[4] = p00; o[5] = p01; o[6] = p02; o[7] = p03; o[8] = p11;
            o[9] = p12; o[10] = p13; o[11] = p22; o[12] = p23; o[13] = p33;
        }
    }
    st[0] = x; st[1] = y; st[2] = phi; st[3] = bias;
    st[4] = p00; st[5] = p01; st[6] = p02; st[7] = p03; st[8] = p11; st[9] = p12; st[10] = p13;
    st[11] = p22; st[12] = p23; st[13] = p33; st[14] = az; st[15] = aT; st[16] = aR;
}
