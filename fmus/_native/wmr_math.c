#include "wmr_math.h"

#include <math.h>

double wmr_sinc(double a) {
    if (fabs(a) < WMR_SINC_SERIES) {
        double a2 = a * a;
        return 1.0 - a2 / 6.0 + a2 * a2 / 120.0;
    }
    return sin(a) / a;
}

void wmr_body_step(double q[3], double dx, double dy, double dphi, int method) {
    double ang, scale, c, s;
    if (method == WMR_EULER) {
        ang = q[2];
        scale = 1.0;
    } else if (method == WMR_RK2) {
        ang = q[2] + 0.5 * dphi;
        scale = 1.0;
    } else {
        ang = q[2] + 0.5 * dphi;
        scale = wmr_sinc(0.5 * dphi);
    }
    c = cos(ang);
    s = sin(ang);
    q[0] = q[0] + scale * (c * dx - s * dy);
    q[1] = q[1] + scale * (s * dx + c * dy);
    q[2] = q[2] + dphi;
}

void wmr_rk4_step(wmr_rhs f, double *x, int n, double h, const void *ctx) {
    double k1[WMR_RK4_MAX], k2[WMR_RK4_MAX], k3[WMR_RK4_MAX], k4[WMR_RK4_MAX], t[WMR_RK4_MAX];
    int i;
    f(x, k1, ctx);
    for (i = 0; i < n; i++) t[i] = x[i] + 0.5 * h * k1[i];
    f(t, k2, ctx);
    for (i = 0; i < n; i++) t[i] = x[i] + 0.5 * h * k2[i];
    f(t, k3, ctx);
    for (i = 0; i < n; i++) t[i] = x[i] + h * k3[i];
    f(t, k4, ctx);
    for (i = 0; i < n; i++) x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

void wmr_rk4(wmr_rhs f, double *x, int n, double T, int n_sub, const void *ctx) {
    double h = T / n_sub;
    int k;
    for (k = 0; k < n_sub; k++) wmr_rk4_step(f, x, n, h, ctx);
}

double wmr_adjugate3(const double J[3][3], double A[3][3]) {
    A[0][0] = J[1][1] * J[2][2] - J[1][2] * J[2][1];
    A[0][1] = J[0][2] * J[2][1] - J[0][1] * J[2][2];
    A[0][2] = J[0][1] * J[1][2] - J[0][2] * J[1][1];
    A[1][0] = J[1][2] * J[2][0] - J[1][0] * J[2][2];
    A[1][1] = J[0][0] * J[2][2] - J[0][2] * J[2][0];
    A[1][2] = J[0][2] * J[1][0] - J[0][0] * J[1][2];
    A[2][0] = J[1][0] * J[2][1] - J[1][1] * J[2][0];
    A[2][1] = J[0][1] * J[2][0] - J[0][0] * J[2][1];
    A[2][2] = J[0][0] * J[1][1] - J[0][1] * J[1][0];
    return J[0][0] * A[0][0] + J[0][1] * A[1][0] + J[0][2] * A[2][0];
}

void wmr_solve3(const double J[3][3], const double b[3], double x[3]) {
    double A[3][3], det = wmr_adjugate3(J, A);
    int i;
    for (i = 0; i < 3; i++) x[i] = (A[i][0] * b[0] + A[i][1] * b[1] + A[i][2] * b[2]) / det;
}

void wmr_inv3(const double J[3][3], double X[3][3]) {
    double det = wmr_adjugate3(J, X);
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) X[i][j] /= det;
}
