/* Pose and covariance recurrence of EncoderOdometry over a series of steps (docs/models.md §4).
 * The same operations, in the same order, as odometry._scalar_step: compiled with
 * -ffp-contract=off the two give bit-equal results (sin/cos/ from the same libm). */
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
