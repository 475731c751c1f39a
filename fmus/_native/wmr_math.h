/* The shared equations (docs/models.md §3), one function each, used by every model.
 * They mirror wmr_fmu/models/integrate.py operation by operation so the native
 * FMUs agree with the Python reference to rounding. */
#ifndef WMR_MATH_H
#define WMR_MATH_H

#define WMR_PI 3.141592653589793

/* Integrator codes, in the order of integrate.METHODS. */
enum { WMR_EULER = 0, WMR_RK2 = 1, WMR_EXACT = 2 };

/* |a| below which sinc uses its series 1 - a²/6 + a⁴/120 (integrate._SERIES) */
#define WMR_SINC_SERIES 1e-2

/* sin(a)/a, unnormalised, accurate at and near 0. */
double wmr_sinc(double a);

/* Pose q = [x, y, phi] after the body-frame displacement (dx forward [m],
 * dy left [m], dphi [rad]) with method WMR_EULER / WMR_RK2 / WMR_EXACT. */
void wmr_body_step(double q[3], double dx, double dy, double dphi, int method);

/* One fixed RK4 step of size h for x' = f(x, ctx), n <= WMR_RK4_MAX states. */
#define WMR_RK4_MAX 16
typedef void (*wmr_rhs)(const double *x, double *dx, const void *ctx);
void wmr_rk4_step(wmr_rhs f, double *x, int n, double h, const void *ctx);

/* n_sub equal RK4 sub-steps over [0, T] (integrate.rk4). */
void wmr_rk4(wmr_rhs f, double *x, int n, double T, int n_sub, const void *ctx);

/* adj(J) into A; returns det(J) (first row of J times first column of A). */
double wmr_adjugate3(const double J[3][3], double A[3][3]);

/* x = J^-1 b for a 3x3 J, as adj(J) b / det(J) (each component divided once). */
void wmr_solve3(const double J[3][3], const double b[3], double x[3]);

/* X = J^-1 as adj(J) with every entry divided by det(J). */
void wmr_inv3(const double J[3][3], double X[3][3]);

#endif
