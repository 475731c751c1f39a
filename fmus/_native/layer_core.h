/* Version-neutral part of the FMI layer: variable access by value reference,
 * start values, input checks, the step, ME derivatives and FMU state.
 * Included once by fmi2_layer.c or fmi3_layer.c (one translation unit). */
#ifndef WMR_LAYER_CORE_H
#define WMR_LAYER_CORE_H

#define WMR_LAYER
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wmr_fmu.h"
#include "param_check.h"

enum { MODE_INSTANTIATED, MODE_INIT, MODE_STEP, MODE_EVENT, MODE_CONT, MODE_TERMINATED, MODE_ERROR };

WmrStatus wmr_fail(Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(inst->message, sizeof inst->message, fmt, ap);
    va_end(ap);
    return WMR_ERROR;
}

static void core_log(Instance *inst, int status, const char *category, const char *fmt, ...) {
    char buf[640];
    va_list ap;
    if (!inst->log) return;
    if (status == WMR_OK && !inst->loggingOn) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->log(inst, status, category, buf);
}

static char *core_strdup(const char *s) {
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

static void core_set_time(Instance *inst, double t) {
    inst->s.time = t;
#ifdef RI_time
    inst->s.real[RI_time] = t;
#endif
}

static void core_reset(Instance *inst) {
    int k;
    memset(&inst->s, 0, sizeof inst->s);
    for (k = 0; k < N_REAL; k++) inst->s.real[k] = START_REAL[k];
    for (k = 0; k < N_INT; k++) inst->s.integer[k] = START_INT[k];
    for (k = 0; k < N_BOOL; k++) inst->s.boolean[k] = START_BOOL[k];
#if N_U64 > 0
    for (k = 0; k < N_U64; k++) inst->s.u64[k] = START_U64[k];
#endif
    inst->state = MODE_INSTANTIATED;
    inst->initialized = 0;
    inst->isDirty = 1;
    inst->message[0] = '\0';
}

/* index of value reference vr in a table, -1 if absent */
static int core_find(const unsigned int *vrs, int n, unsigned int vr) {
    int k;
    for (k = 0; k < n; k++)
        if (vrs[k] == vr) return k;
    return -1;
}

/* May this variable be set now?  kind: 'p' fixed parameter, 't' tunable
 * parameter, 'i' input, 's' state/other with a start value, 'o' output,
 * 'c' calculated, 'l' local. */
static int core_settable(const Instance *inst, char kind) {
    int before = inst->state == MODE_INSTANTIATED || inst->state == MODE_INIT;
    switch (kind) {
    case 'i': return 1;
    case 't': return 1;
    case 'p': case 's': return before;
    default: return 0;
    }
}

static WmrStatus core_refresh(Instance *inst, int check_inputs);
static WmrStatus core_check_got(Instance *inst, const unsigned int *table, int k);

/* CORE_GET / CORE_SET expand inside an fmi2/fmi3 function: CORE_OK and
 * CORE_ERROR are that version's status values.
 * FILTER(k): the table entry k is of the type the caller serves (FMI 3 keeps
 * Int32 and Enumeration (Int64) variables in one integer table). */
#define ALL_OF_TYPE(k) 1

#define CORE_SET(TABLE_VR, KIND, NAME, N, FIELD, CAST, FILTER)                                \
    {                                                                                         \
        size_t j;                                                                             \
        for (j = 0; j < nvr; j++) {                                                           \
            int k = core_find(TABLE_VR, N, vr[j]);                                            \
            if (k < 0 || !FILTER(k)) {                                                                      \
                core_log(inst, WMR_ERROR, "logStatusError",                                   \
                         "set: no variable of this type with value reference %u", vr[j]);     \
                return CORE_ERROR;                                                             \
            }                                                                                 \
            if (!core_settable(inst, KIND[k])) {                                              \
                core_log(inst, WMR_ERROR, "logStatusError",                                   \
                         "set: variable %s (value reference %u) cannot be set in this state", \
                         NAME[k], vr[j]);                                                     \
                return CORE_ERROR;                                                             \
            }                                                                                 \
            inst->s.FIELD[k] = CAST(value[j]);                                                \
        }                                                                                     \
        inst->isDirty = 1;                                                                    \
        return CORE_OK;                                                                        \
    }

#define CORE_GET(TABLE_VR, N, FIELD, CAST, FILTER)                                            \
    {                                                                                         \
        size_t j;                                                                             \
        ModelState keep_;                                                                     \
        int preview_ = inst->state == MODE_INIT;                                              \
        if (preview_) {                                                                       \
            if (core_init_preview(inst, &keep_) != WMR_OK) return CORE_ERROR;                  \
        } else if (inst->isDirty && inst->initialized) core_refresh(inst, 0);                 \
        for (j = 0; j < nvr; j++) {                                                           \
            int k = core_find(TABLE_VR, N, vr[j]);                                            \
            if (k < 0 || !FILTER(k)) {                                                                      \
                core_log(inst, WMR_ERROR, "logStatusError",                                   \
                         "get: no variable of this type with value reference %u", vr[j]);     \
                if (preview_) inst->s = keep_;                                                \
                return CORE_ERROR;                                                             \
            }                                                                                 \
            value[j] = CAST(inst->s.FIELD[k]);                                                \
            if (core_check_got(inst, TABLE_VR, k) != WMR_OK) {                                \
                if (preview_) inst->s = keep_;                                                \
                return CORE_ERROR;                                                             \
            }                                                                                 \
        }                                                                                     \
        if (preview_) inst->s = keep_;                                                        \
        return CORE_OK;                                                                        \
    }

/* every real input must be finite before the model uses it */
static WmrStatus core_check_inputs(Instance *inst) {
    int k;
    for (k = 0; k < N_REAL; k++)
        if (KIND_REAL[k] == 'i' && !isfinite(inst->s.real[k]))
            return wmr_fail(inst, "input %s must be finite, got %g", NAME_REAL[k], inst->s.real[k]);
#ifdef WIDE_COUNTER_CHECKS
    WIDE_COUNTER_CHECKS
#endif
    return WMR_OK;
}

/* the declared bounds of the parameters (param_check.h), the inputs, then the model's own checks */
static WmrStatus core_check_all(Instance *inst) {
    if (wmr_check_declared(inst) != WMR_OK) return WMR_ERROR;
    if (core_check_inputs(inst) != WMR_OK) return WMR_ERROR;
    return model_check(inst);
}

/* every real output and local (ME derivatives) must be finite: a model fed extreme but accepted
 * values (r = 1e308, inputs of 1e308) can overflow. On failure the message names the variable. */
static WmrStatus core_check_outputs(Instance *inst) {
    int k;
    for (k = 0; k < N_REAL; k++)
        if ((KIND_REAL[k] == 'o' || KIND_REAL[k] == 'l') && !isfinite(inst->s.real[k]))
            return wmr_fail(inst, "output %s is not finite (%g) at t=%.17g: the parameters or inputs are too "
                            "extreme for the model", NAME_REAL[k], inst->s.real[k], inst->s.time);
    return WMR_OK;
}

/* a getter must not hand out a non-finite output with OK: table entry k of the table of value
 * references `table` (only VR_REAL holds reals) */
static WmrStatus core_check_got(Instance *inst, const unsigned int *table, int k) {
    if (table != VR_REAL || (KIND_REAL[k] != 'o' && KIND_REAL[k] != 'l') || isfinite(inst->s.real[k]))
        return WMR_OK;
    core_log(inst, WMR_ERROR, "logStatusError", "output %s is not finite (%g) at t=%.17g: the parameters or "
             "inputs are too extreme for the model", NAME_REAL[k], inst->s.real[k], inst->s.time);
    return WMR_ERROR;
}

static void core_store_derivatives(Instance *inst) {
#if N_X > 0
    double dx[N_X];
    int k;
    model_derivatives(inst, dx);
    for (k = 0; k < N_X; k++) inst->s.real[DX_RI[k]] = dx[k];
#else
    (void)inst;
#endif
}

/* outputs (and ME derivatives) from the current state and inputs; the ME
 * derivatives refuse non-finite inputs, output getters compute them as is */
static WmrStatus core_refresh(Instance *inst, int check_inputs) {
    if (check_inputs && core_check_inputs(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        return WMR_ERROR;
    }
    model_outputs(inst);
    core_store_derivatives(inst);
    inst->isDirty = 0;
    if (check_inputs && core_check_outputs(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        return WMR_ERROR;
    }
    return WMR_OK;
}

/* A getter in initialization mode: the values exitInitializationMode would give from the
 * current parameters and inputs (model_init + model_outputs), computed in place with the state
 * saved in *keep, which the getter puts back: initialization mode keeps no trace of it. */
static WmrStatus core_init_preview(Instance *inst, ModelState *keep) {
    *keep = inst->s;
    if (core_check_all(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "get in initialization mode: %s", inst->message);
        return WMR_ERROR;
    }
    model_init(inst);
    model_outputs(inst);
    core_store_derivatives(inst);
    return WMR_OK;
}

static WmrStatus core_exit_init(Instance *inst) {
    if (core_check_all(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        inst->state = MODE_ERROR;
        return WMR_ERROR;
    }
    model_init(inst);
    model_outputs(inst);
    core_store_derivatives(inst);
    inst->isDirty = 0;
    inst->initialized = 1;
    if (core_check_outputs(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        inst->state = MODE_ERROR;
        return WMR_ERROR;
    }
    return WMR_OK;
}

static WmrStatus core_do_step(Instance *inst, double t, double h) {
    WmrStatus st;
    if (inst->state != MODE_STEP) {
        core_log(inst, WMR_ERROR, "logStatusError", "doStep is only allowed in step mode (after exitInitializationMode)");
        return WMR_ERROR;
    }
    if (!(h > 0.0) || !isfinite(h)) {
        core_log(inst, WMR_ERROR, "logStatusError", "communicationStepSize must be finite and > 0, got %g", h);
        return WMR_ERROR;
    }
    if (!isfinite(t)) {
        core_log(inst, WMR_ERROR, "logStatusError", "currentCommunicationPoint must be finite, got %g", t);
        return WMR_ERROR;
    }
    if (core_check_all(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        return WMR_ERROR;
    }
    core_set_time(inst, t); /* model_step sees the communication point it starts from */
    st = model_step(inst, h);
    if (st != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        return WMR_ERROR;
    }
    core_set_time(inst, t + h);
    model_outputs(inst);
    inst->isDirty = 0;
    if (core_check_outputs(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        inst->state = MODE_ERROR;
        return WMR_ERROR;
    }
    return WMR_OK;
}

/* FMU state: a heap copy of ModelState plus the mode; serialised as raw bytes
 * behind a header (magic, size) so a state from another model is refused. */
typedef struct {
    uint32_t magic;
    uint32_t size;
    int32_t mode;
    int32_t initialized;
    ModelState s;
} CoreState;

#define CORE_MAGIC 0x574d5231u /* "WMR1" */

static CoreState *core_get_state(Instance *inst, CoreState *prev) {
    CoreState *cs = prev ? prev : (CoreState *)calloc(1, sizeof(CoreState));
    if (!cs) return NULL;
    cs->magic = CORE_MAGIC;
    cs->size = (uint32_t)sizeof(CoreState);
    cs->mode = inst->state;
    cs->initialized = inst->initialized;
    cs->s = inst->s;
    return cs;
}

static WmrStatus core_set_state(Instance *inst, const CoreState *cs) {
    if (!cs || cs->magic != CORE_MAGIC || cs->size != sizeof(CoreState)) {
        core_log(inst, WMR_ERROR, "logStatusError", "setFMUState: not a state of model %s", MODEL_NAME);
        return WMR_ERROR;
    }
    inst->s = cs->s;
    inst->state = cs->mode;
    inst->initialized = cs->initialized;
    inst->isDirty = 1;
    return WMR_OK;
}

/* The FMU-state entry points of both versions (fmi*GetFMUstate ... DeSerializeFMUstate);
 * fn names the caller in error messages. */

static WmrStatus core_fmu_state_get(Instance *inst, void **state) {
    CoreState *cs;
    if (!inst || !state) return WMR_ERROR;
    cs = core_get_state(inst, (CoreState *)*state);
    if (!cs) return WMR_ERROR;
    *state = cs;
    return WMR_OK;
}

static WmrStatus core_fmu_state_set(Instance *inst, const void *state) {
    if (!inst) return WMR_ERROR;
    return core_set_state(inst, (const CoreState *)state);
}

static WmrStatus core_fmu_state_free(void **state) {
    if (!state) return WMR_ERROR;
    free(*state);
    *state = NULL;
    return WMR_OK;
}

static WmrStatus core_serialized_size(size_t *size) {
    if (!size) return WMR_ERROR;
    *size = sizeof(CoreState);
    return WMR_OK;
}

static WmrStatus core_serialize(Instance *inst, const void *state, void *bytes, size_t size, const char *fn) {
    if (!inst || !state || !bytes) return WMR_ERROR;
    if (size < sizeof(CoreState)) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s: buffer of %lu bytes, need %u", fn,
                 (unsigned long)size, (unsigned)sizeof(CoreState));
        return WMR_ERROR;
    }
    memcpy(bytes, state, sizeof(CoreState));
    return WMR_OK;
}

static WmrStatus core_deserialize(Instance *inst, const void *bytes, size_t size, void **state) {
    CoreState tmp, *cs;
    if (!inst || !bytes || !state) return WMR_ERROR;
    if (size != sizeof(CoreState)) {
        core_log(inst, WMR_ERROR, "logStatusError",
                 "deSerializeFMUState: expected %u bytes for model %s, got %lu",
                 (unsigned)sizeof(CoreState), MODEL_NAME, (unsigned long)size);
        return WMR_ERROR;
    }
    memcpy(&tmp, bytes, sizeof tmp);
    if (tmp.magic != CORE_MAGIC || tmp.size != sizeof(CoreState)) {
        core_log(inst, WMR_ERROR, "logStatusError", "deSerializeFMUState: not a state of model %s", MODEL_NAME);
        return WMR_ERROR;
    }
    cs = (CoreState *)calloc(1, sizeof(CoreState));
    if (!cs) return WMR_ERROR;
    *cs = tmp;
    *state = cs;
    return WMR_OK;
}

/* Model Exchange: the continuous states are the real variables X_RI[0..N_X-1], their
 * derivatives DX_RI[]; nx must be N_X (the caller has checked it is an ME instance). */

static WmrStatus core_set_continuous_states(Instance *inst, const double x[], size_t nx, const char *fn) {
    size_t k;
    if (nx != (size_t)N_X || (nx && !x)) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s: expected %d states, got %lu", fn, N_X, (unsigned long)nx);
        return WMR_ERROR;
    }
#if N_X > 0
    for (k = 0; k < nx; k++) inst->s.real[X_RI[k]] = x[k];
#else
    (void)k;
#endif
    inst->isDirty = 1;
    return WMR_OK;
}

static WmrStatus core_get_derivatives(Instance *inst, double dx[], size_t nx, const char *fn) {
    size_t k;
    if (nx != (size_t)N_X || (nx && !dx)) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s: expected %d states, got %lu", fn, N_X, (unsigned long)nx);
        return WMR_ERROR;
    }
    if (core_refresh(inst, 1) != WMR_OK) return WMR_ERROR;
#if N_X > 0
    for (k = 0; k < nx; k++) dx[k] = inst->s.real[DX_RI[k]];
#else
    (void)k;
#endif
    return WMR_OK;
}

static WmrStatus core_get_continuous_states(Instance *inst, double x[], size_t nx) {
    size_t k;
    if (nx != (size_t)N_X || (nx && !x)) return WMR_ERROR;
#if N_X > 0
    for (k = 0; k < nx; k++) x[k] = inst->s.real[X_RI[k]];
#else
    (void)k;
    (void)inst;
#endif
    return WMR_OK;
}

static WmrStatus core_get_nominals(double x_nominal[], size_t nx) {
    size_t k;
    if (nx != (size_t)N_X || (nx && !x_nominal)) return WMR_ERROR;
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return WMR_OK;
}

#endif
