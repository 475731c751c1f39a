/* n_sub fixed sub-steps of RK4 (integrator 1) or Euler (integrator 2) over a
 * communication step, as wmr_fmu.models.bicycle.sub_step. */
#ifndef WMR_SUBSTEP_H
#define WMR_SUBSTEP_H

#include "wmr_fmu.h"
#include "wmr_math.h"

static inline void sub_step(wmr_rhs f, double *x, int n, double T, int n_sub, int method, const void *ctx) {
    if (method == 1) {
        wmr_rk4(f, x, n, T, n_sub, ctx);
    } else {
        double h = T / n_sub, dx[WMR_RK4_MAX];
        int k, i;
        for (k = 0; k < n_sub; k++) {
            f(x, dx, ctx);
            for (i = 0; i < n; i++) x[i] = x[i] + h * dx[i];
        }
    }
}

#endif
