/* Differential drive Lagrange dynamics (docs/models.md §10, wmr_fmu.models.dynamics.DiffDriveDynamics):
 * state [x, y, phi, v, omega, theta_L, theta_R], effective mass m + 2 I_w/r², inertia
 * J + I_w b²/(2 r²), viscous rolling resistance c_roll per wheel:
 * v' = ((tau_L + tau_R)/r - 2 c_roll v)/m_eff, omega' = (b (tau_R - tau_L)/(2 r) - c_roll b² omega/2)/J_eff;
 * n_sub fixed RK4 sub-steps per communication step. */
#include <math.h>

#include "kinematics.h"
#include "wmr_fmu.h"

#define ODE_N 7
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_REAL(v), ODE_REAL(omega), ODE_REAL(theta_L), ODE_REAL(theta_R)}
#include "ode_model.h"

static void rhs(const double *s, double *ds, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double r = V(r), b = V(b), v = s[3], w = s[4];
    double mass_eff = V(m) + 2.0 * V(I_w) / (r * r);
    double inertia_eff = V(J) + V(I_w) * (b * b) / (2.0 * (r * r));
    ds[0] = v * cos(s[2]);
    ds[1] = v * sin(s[2]);
    ds[2] = w;
    ds[3] = ((V(tau_L) + V(tau_R)) / r - 2.0 * V(c_roll) * v) / mass_eff;
    ds[4] = (b * (V(tau_R) - V(tau_L)) / (2.0 * r) - 0.5 * V(c_roll) * (b * b) * w) / inertia_eff;
    wmr_diffdrive_inverse(r, b, v, w, &ds[5], &ds[6]);
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(v) = V(v0);
    V(omega) = V(omega0);
    V(theta_L) = 0.0;
    V(theta_R) = 0.0;
}

void model_outputs(Instance *inst) { wmr_diffdrive_inverse(V(r), V(b), V(v), V(omega), &V(omega_L), &V(omega_R)); }
