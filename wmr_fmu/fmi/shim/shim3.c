/* FMI 3 status shim around pythonfmu3 0.3.4's export library (see shim.h). */
#define _GNU_SOURCE
#include "fmi3Functions.h"

#define SHIM_EXPORT FMI3_Export
#define SHIM_FATAL fmi3Fatal
#define SHIM_ERROR fmi3Error
#include "shim.h"

typedef struct {
    shim_core core;
    fmi3InstanceEnvironment env;   /* the host's environment and callbacks */
    fmi3LogMessageCallback log;
    fmi3IntermediateUpdateCallback intermediate_update;
    fmi3ClockUpdateCallback clock_update;
} shim3;

#include "forward3.inc"

static void shim3_log(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    shim3 *s = env;
    if (s->log && shim_log_seen(&s->core, status, category) && shim_log_passes(&s->core, category, 0))
        s->log(s->env, status, category, message);
}

static void shim3_intermediate_update(fmi3InstanceEnvironment env, fmi3Float64 t, fmi3Boolean clocks,
                                      fmi3Boolean evaluate, fmi3Boolean step_finished, fmi3Boolean can_return,
                                      fmi3Boolean *early, fmi3Float64 *early_time)
{
    shim3 *s = env;
    s->intermediate_update(s->env, t, clocks, evaluate, step_finished, can_return, early, early_time);
}

static void shim3_clock_update(fmi3InstanceEnvironment env)
{
    shim3 *s = env;
    s->clock_update(s->env);
}

static int shim_missing(shim_core *core, const char *function)
{
    shim3 *s = (shim3 *)core;
    char message[256];
    if (s && s->log && shim_log_passes(core, "logStatusError", 0)) {
        snprintf(message, sizeof message, "%s is not provided by pythonfmu3's library", function);
        s->log(s->env, fmi3Error, "logStatusError", message);
    }
    return fmi3Error;
}

SHIM_EXPORT const char *fmi3GetVersion(void)
{
    return inner.fmi3GetVersion ? inner.fmi3GetVersion() : fmi3Version;
}

/* A shim instance for the host's environment and callbacks; NULL (reported) when the inner
 * library or its instantiate function is missing. */
static shim3 *shim3_new(void *function, fmi3String resourcePath, fmi3Boolean loggingOn,
                        fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    static char message[4096];
    if (!function) {
        if (log)
            log(env, fmi3Fatal, "logStatusFatal",
                shim_lib ? "pythonfmu3's library has no such instantiate function" : shim_load_error);
        return NULL;
    }
    if (!shim_check_imports(resourcePath, message, sizeof message)) {
        if (log)
            log(env, fmi3Error, "logStatusError", message);
        return NULL;
    }
    shim3 *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->core.logging_on = loggingOn == fmi3True;
    s->env = env;
    s->log = log;
    shim_enter(&s->core);
    return s;
}

static fmi3Instance shim3_done(shim3 *s, fmi3Instance inner_instance)
{
    if (inner_instance && !shim_live_add(s)) {
        if (inner.fmi3FreeInstance)
            inner.fmi3FreeInstance(inner_instance);
        inner_instance = NULL;
    }
    if (!inner_instance) {
        free(s);
        return NULL;
    }
    s->core.inner = inner_instance;
    return s;
}

SHIM_EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                                      fmi3LogMessageCallback logMessage)
{
    shim3 *s = shim3_new(inner.fmi3InstantiateModelExchange, resourcePath, loggingOn, instanceEnvironment, logMessage);
    if (!s)
        return NULL;
    return shim3_done(s, inner.fmi3InstantiateModelExchange(instanceName, instantiationToken, resourcePath,
                                                            visible, fmi3True, s, shim3_log));
}

SHIM_EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                                     fmi3String resourcePath, fmi3Boolean visible,
                                                     fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                                     fmi3Boolean earlyReturnAllowed,
                                                     const fmi3ValueReference requiredIntermediateVariables[],
                                                     size_t nRequiredIntermediateVariables,
                                                     fmi3InstanceEnvironment instanceEnvironment,
                                                     fmi3LogMessageCallback logMessage,
                                                     fmi3IntermediateUpdateCallback intermediateUpdate)
{
    shim3 *s = shim3_new(inner.fmi3InstantiateCoSimulation, resourcePath, loggingOn, instanceEnvironment, logMessage);
    if (!s)
        return NULL;
    s->intermediate_update = intermediateUpdate;
    return shim3_done(s, inner.fmi3InstantiateCoSimulation(
        instanceName, instantiationToken, resourcePath, visible, fmi3True, eventModeUsed, earlyReturnAllowed,
        requiredIntermediateVariables, nRequiredIntermediateVariables, s, shim3_log,
        intermediateUpdate ? shim3_intermediate_update : NULL));
}

SHIM_EXPORT fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                                           fmi3String resourcePath, fmi3Boolean visible,
                                                           fmi3Boolean loggingOn,
                                                           fmi3InstanceEnvironment instanceEnvironment,
                                                           fmi3LogMessageCallback logMessage,
                                                           fmi3ClockUpdateCallback clockUpdate,
                                                           fmi3LockPreemptionCallback lockPreemption,
                                                           fmi3UnlockPreemptionCallback unlockPreemption)
{
    shim3 *s = shim3_new(inner.fmi3InstantiateScheduledExecution, resourcePath, loggingOn, instanceEnvironment, logMessage);
    if (!s)
        return NULL;
    s->clock_update = clockUpdate;
    return shim3_done(s, inner.fmi3InstantiateScheduledExecution(
        instanceName, instantiationToken, resourcePath, visible, fmi3True, s, shim3_log,
        clockUpdate ? shim3_clock_update : NULL, lockPreemption, unlockPreemption));
}

SHIM_EXPORT void fmi3FreeInstance(fmi3Instance instance)
{
    shim3 *s = instance;
    if (!shim_live(s, 1))
        return;
    shim_enter(&s->core);
    if (inner.fmi3FreeInstance && !shim_exiting)
        inner.fmi3FreeInstance(s->core.inner);
    shim_free_categories(&s->core);
    free(s);
}

SHIM_EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[])
{
    shim3 *s = instance;
    if (shim_exiting || !shim_live(s, 0))
        return fmi3Error;
    return shim_set_logging(&s->core, loggingOn == fmi3True, nCategories, categories) ? fmi3OK : fmi3Error;
}
