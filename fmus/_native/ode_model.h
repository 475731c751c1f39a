/* model_step and the Model Exchange derivatives of a model whose state is integrated from
 * its rates function: the including model.c defines, before including this header,
 *   ODE_N      the number of states,
 *   ODE_STATE  their slots in order, {ODE_REAL(x), ODE_REAL(y), ..., ODE_Z(0), ...},
 * and rhs(s, ds, inst) (wmr_rhs, s and ds in that order). The ME states of the definition
 * are the first N_X slots. Optional, each a macro defined before the include:
 *   ODE_METHOD(inst)         1 = RK4 (default), 2 = Euler (substep.h's integrator codes),
 *   ODE_SUBSTEPS(inst, h, n) a WmrStatus, sets the int *n of sub-steps (default I(n_sub)),
 *   ODE_BEFORE_STEP(inst)    what the step imposes on the state first (e.g. a held input),
 *   ODE_AFTER_STEP(inst)     what it imposes after (e.g. a limit). */
#ifndef WMR_ODE_MODEL_H
#define WMR_ODE_MODEL_H

#include <stddef.h>

#include "substep.h"
#include "wmr_fmu.h"

/* a state slot: the byte offset of its double in ModelState */
#define ODE_REAL(name) (offsetof(ModelState, real) + RI_##name * sizeof(double))
#define ODE_Z(k) (offsetof(ModelState, z) + (k) * sizeof(double))

#ifndef ODE_METHOD
#define ODE_METHOD(inst) 1
#endif
#ifndef ODE_SUBSTEPS
#define ODE_SUBSTEPS(inst, h, n) (*(n) = (int)I(n_sub), WMR_OK)
#endif
#ifndef ODE_BEFORE_STEP
#define ODE_BEFORE_STEP(inst) ((void)(inst))
#endif
#ifndef ODE_AFTER_STEP
#define ODE_AFTER_STEP(inst) ((void)(inst))
#endif

static void rhs(const double *s, double *ds, const void *ctx);

static const size_t ode_slot[ODE_N] = ODE_STATE;

#define ODE_AT(inst, k) (*(double *)((char *)&(inst)->s + ode_slot[k]))

static void ode_get(Instance *inst, double s[ODE_N]) {
    int k;
    for (k = 0; k < ODE_N; k++) s[k] = ODE_AT(inst, k);
}

static void ode_set(Instance *inst, const double s[ODE_N]) {
    int k;
    for (k = 0; k < ODE_N; k++) ODE_AT(inst, k) = s[k];
}

WmrStatus model_step(Instance *inst, double h) {
    double s[ODE_N];
    int n_sub = 1;
    if (ODE_SUBSTEPS(inst, h, &n_sub) != WMR_OK) return WMR_ERROR;
    ODE_BEFORE_STEP(inst);
    ode_get(inst, s);
    sub_step(rhs, s, ODE_N, h, n_sub, ODE_METHOD(inst), inst);
    ode_set(inst, s);
    ODE_AFTER_STEP(inst);
    return WMR_OK;
}

#if N_X > 0
void model_derivatives(Instance *inst, double dx[]) {
    double s[ODE_N], ds[ODE_N];
    int k;
    ode_get(inst, s);
    rhs(s, ds, inst);
    for (k = 0; k < N_X; k++) dx[k] = ds[k];
}
#endif

#endif
