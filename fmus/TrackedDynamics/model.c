/* Tracked (skid-steer) vehicle with track slip (docs/models.md §8, §10,
 * wmr_fmu.models.dynamics.TrackedDynamics): traction mu N tanh(s/v_eps) of each track's slip
 * s = r omega_i - (v_x ∓ omega B/2), N = m g/2; lateral resistance mu_lat m g tanh(v_y/v_eps);
 * yaw moment mu_lat m g (l_t/4) tanh(omega l_t/(4 v_eps)); sprockets I_s omega_i' = tau_i - r F_i.
 * The slip law is stiff: ceil(h/h_max) RK4 sub-steps, h_max = 1/lambda of the linearised slip. */
#include <math.h>

#include "wmr_fmu.h"

#define MAX_SUB 1000000.0

static WmrStatus substeps(Instance *inst, double h, int *n_sub);
#define ODE_N 10
#define ODE_STATE {ODE_REAL(x), ODE_REAL(y), ODE_REAL(phi), ODE_REAL(v_x), ODE_REAL(v_y), \
                   ODE_REAL(omega), ODE_REAL(omega_L), ODE_REAL(omega_R), ODE_REAL(theta_L), ODE_REAL(theta_R)}
#define ODE_SUBSTEPS substeps
#include "ode_model.h"

static void rhs(const double *s, double *ds, const void *ctx) {
    const Instance *inst = (const Instance *)ctx;
    double vx = s[3], vy = s[4], w = s[5], wL = s[6], wR = s[7], c = cos(s[2]), sn = sin(s[2]);
    double N = V(m) * V(g) / 2.0, h = V(B) / 2.0;
    double F_L = V(mu) * N * tanh((V(r) * wL - (vx - w * h)) / V(v_eps));
    double F_R = V(mu) * N * tanh((V(r) * wR - (vx + w * h)) / V(v_eps));
    double F_y = V(mu_lat) * V(m) * V(g) * tanh(vy / V(v_eps));
    double M_r = V(mu_lat) * V(m) * V(g) * V(l_t) / 4.0 * tanh(w * V(l_t) / (4.0 * V(v_eps)));
    ds[0] = c * vx - sn * vy;
    ds[1] = sn * vx + c * vy;
    ds[2] = w;
    ds[3] = (F_L + F_R) / V(m) + w * vy;
    ds[4] = -F_y / V(m) - w * vx;
    ds[5] = ((V(B) / 2.0) * (F_R - F_L) - M_r) / V(J);
    ds[6] = (V(tau_L) - V(r) * F_L) / V(I_s);
    ds[7] = (V(tau_R) - V(r) * F_R) / V(I_s);
    ds[8] = wL;
    ds[9] = wR;
}

/* TrackedDynamics.max_substep: 1/lambda of the fastest slip mode */
static double max_substep(const Instance *inst) {
    double k = V(mu) * V(m) * V(g) / (2.0 * V(v_eps));
    double lam_track = k * ((V(r) * V(r)) / V(I_s) + 1.0 / V(m) + ((V(B) / 2.0) * (V(B) / 2.0)) / V(J));
    double lam_lat = V(mu_lat) * V(g) / V(v_eps);
    double lam_yaw = V(mu_lat) * V(m) * V(g) * ((V(l_t) / 4.0) * (V(l_t) / 4.0)) / (V(v_eps) * V(J));
    double lam = fmax(fmax(lam_track, lam_lat), lam_yaw);
    return 1.0 / lam;
}

WmrStatus model_check(Instance *inst) {
    (void)inst; /* every parameter check is a declared bound: DECLARED_CHECKS in model_vars.h */
    return WMR_OK;
}

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
    V(v_x) = V(v_y) = V(omega) = V(omega_L) = V(omega_R) = V(theta_L) = V(theta_R) = 0.0;
}

void model_outputs(Instance *inst) { (void)inst; }

/* ceil(h/max_substep) RK4 sub-steps, at least 1, at most MAX_SUB */
static WmrStatus substeps(Instance *inst, double h, int *n_sub) {
    double n = ceil(h / max_substep(inst));
    if (!(n <= MAX_SUB))
        return wmr_fail(inst, "communicationStepSize %.17g needs %.3g RK4 sub-steps of at most %.3g s (limit %.0f)",
                        h, n, max_substep(inst), MAX_SUB);
    *n_sub = n < 1.0 ? 1 : (int)n;
    return WMR_OK;
}
