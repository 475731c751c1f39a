/* FMI 3.0 entry points (Co-Simulation, and Model Exchange when N_X > 0) over
 * the model contract of wmr_fmu.h. Float64, Int32 and Boolean variables. */
#include "fmi3Functions.h"

#include "layer_core.h"
#ifdef WMR_LSBUS
#include "lsbus_layer.h"
#define LS_EVAL(fn)                                                 \
    if (INST->state == MODE_EVENT && ls_evaluate(INST) != WMR_OK) { \
        return fmi3Error;                                           \
    }
#define LS_TOUCH() ls_touch(INST)
#else
#define LS_EVAL(fn)
#define LS_TOUCH()
#endif

#define CORE_OK fmi3OK
#define CORE_ERROR fmi3Error
#define FMI3_STATUS(st) ((st) == WMR_OK ? fmi3OK : fmi3Error)

/* Enumerations are Int64 in FMI 3 (values 1..n, range-checked by model_check) */
#define IS_INT32(k) (!ENUM_INT[k])
#define IS_ENUM(k) (ENUM_INT[k])
#define TO_INT32(x) ((x) > INT32_MAX ? INT32_MAX : (x) < INT32_MIN ? INT32_MIN : (int32_t)(x))


typedef struct {
    Instance inst;
    fmi3LogMessageCallback logMessage;
    int eventModeUsed; /* Co-Simulation with Event Mode (FMI-LS-BUS FMUs: hasEventMode) */
} Fmi3Instance;

static void fmi3_log(Instance *inst, int status, const char *category, const char *message) {
    Fmi3Instance *c = (Fmi3Instance *)inst;
    fmi3Status st = status == WMR_OK ? fmi3OK : status == WMR_WARNING ? fmi3Warning : fmi3Error;
    if (c->logMessage) c->logMessage(inst->env, st, category, message);
}

#define INST ((Instance *)instance)
#define CHECK_I(fn)                                                                        \
    if (!instance) return fmi3Error;                                                      \
    if (INST->state == MODE_ERROR) {                                                      \
        core_log(INST, WMR_ERROR, "logStatusError", fn ": the instance is in the error state"); \
        return fmi3Error;                                                                 \
    }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    if (!instance) return fmi3Error;
    INST->loggingOn = loggingOn ? 1 : 0;
    return fmi3OK;
}

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, int me) {
    Fmi3Instance *c;
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        if (logMessage) {
            char buf[256];
            snprintf(buf, sizeof buf, "instantiate: instantiationToken %s does not match %s of model %s",
                     token ? token : "(null)", INSTANTIATION_TOKEN, MODEL_NAME);
            logMessage(env, fmi3Error, "logStatusError", buf);
        }
        return NULL;
    }
    if (me && N_X == 0) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "fmi3InstantiateModelExchange: this model supports Co-Simulation only");
        return NULL;
    }
    c = (Fmi3Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->logMessage = logMessage;
    c->inst.instanceName = instanceName ? core_strdup(instanceName) : core_strdup("");
    c->inst.env = env;
    c->inst.log = fmi3_log;
    c->inst.loggingOn = loggingOn ? 1 : 0;
    c->inst.modelExchange = me;
    core_reset(&c->inst);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                         fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
#ifndef WMR_LSBUS
    if (eventModeUsed) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "fmi3InstantiateCoSimulation: eventModeUsed is not supported (hasEventMode=false)");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, 0);
#else
    {
        Fmi3Instance *c = (Fmi3Instance *)instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                                                      logMessage, 0);
        if (c) c->eventModeUsed = eventModeUsed ? 1 : 0;
        return c;
    }
#endif
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "Scheduled Execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    free((void *)INST->instanceName);
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK_I("fmi3EnterInitializationMode");
    if (INST->state != MODE_INSTANTIATED) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi3EnterInitializationMode: only allowed after instantiation");
        return fmi3Error;
    }
    if (!isfinite(startTime)) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi3EnterInitializationMode: startTime must be finite, got %g", startTime);
        return fmi3Error;
    }
    core_set_time(INST, startTime);
    INST->state = MODE_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK_I("fmi3ExitInitializationMode");
    if (INST->state != MODE_INIT) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi3ExitInitializationMode: not in initialization mode");
        return fmi3Error;
    }
    if (core_exit_init(INST) != WMR_OK) return fmi3Error;
    INST->state = INST->modelExchange || ((Fmi3Instance *)instance)->eventModeUsed ? MODE_EVENT : MODE_STEP;
    LS_TOUCH();
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK_I("fmi3EnterEventMode");
#ifdef WMR_LSBUS
    if (!INST->modelExchange) {
        if (INST->state != MODE_STEP) {
            core_log(INST, WMR_ERROR, "logStatusError", "fmi3EnterEventMode: only allowed in Step Mode");
            return fmi3Error;
        }
        INST->state = MODE_EVENT;
        LS_TOUCH();
        return fmi3OK;
    }
#endif
    if (!INST->modelExchange) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi3EnterEventMode: Co-Simulation without event mode");
        return fmi3Error;
    }
    INST->state = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK_I("fmi3Terminate");
    INST->state = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    core_reset(INST);
    return fmi3OK;
}

#define NO_TYPE(NAME, T, CT)                                                                      \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT value[], \
                    size_t nValues) {                                                             \
        (void)value; (void)nValues;                                                               \
        if (!instance) return fmi3Error;                                                          \
        if (nvr == 0) return fmi3OK;                                                              \
        core_log(INST, WMR_ERROR, "logStatusError", #NAME ": model %s has no " T                  \
                 " variable (value reference %u)", MODEL_NAME, vr[0]);                            \
        return fmi3Error;                                                                         \
    }

#define NVALUES_CHECK(fn)                                                                          \
    if (nValues != nvr) {                                                                          \
        core_log(INST, WMR_ERROR, "logStatusError", fn ": arrays are not supported, nValues must equal nValueReferences"); \
        return fmi3Error;                                                                          \
    }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3GetFloat64");
    LS_EVAL("fmi3GetFloat64");
    NVALUES_CHECK("fmi3GetFloat64");
    CORE_GET(VR_REAL, N_REAL, real, (fmi3Float64), ALL_OF_TYPE)
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3SetFloat64");
    LS_TOUCH();
    NVALUES_CHECK("fmi3SetFloat64");
    CORE_SET(VR_REAL, KIND_REAL, NAME_REAL, N_REAL, real, (double), ALL_OF_TYPE)
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3GetInt32");
    LS_EVAL("fmi3GetInt32");
    NVALUES_CHECK("fmi3GetInt32");
    CORE_GET(VR_INT, N_INT, integer, (fmi3Int32), IS_INT32)
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3SetInt32");
    LS_TOUCH();
    NVALUES_CHECK("fmi3SetInt32");
    CORE_SET(VR_INT, KIND_INT, NAME_INT, N_INT, integer, (int32_t), IS_INT32)
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3GetInt64");
    LS_EVAL("fmi3GetInt64");
    NVALUES_CHECK("fmi3GetInt64");
    CORE_GET(VR_INT, N_INT, integer, (fmi3Int64), IS_ENUM)
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3SetInt64");
    LS_TOUCH();
    NVALUES_CHECK("fmi3SetInt64");
    CORE_SET(VR_INT, KIND_INT, NAME_INT, N_INT, integer, TO_INT32, IS_ENUM)
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3GetBoolean");
    LS_EVAL("fmi3GetBoolean");
    NVALUES_CHECK("fmi3GetBoolean");
    CORE_GET(VR_BOOL, N_BOOL, boolean, (fmi3Boolean), ALL_OF_TYPE)
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean value[], size_t nValues) {
    Instance *inst = INST;
    CHECK_I("fmi3SetBoolean");
    LS_TOUCH();
    NVALUES_CHECK("fmi3SetBoolean");
    CORE_SET(VR_BOOL, KIND_BOOL, NAME_BOOL, N_BOOL, boolean, (int32_t) !!, ALL_OF_TYPE)
}

NO_TYPE(fmi3GetFloat32, "Float32", fmi3Float32)
NO_TYPE(fmi3GetInt8, "Int8", fmi3Int8)
NO_TYPE(fmi3GetUInt8, "UInt8", fmi3UInt8)
NO_TYPE(fmi3GetInt16, "Int16", fmi3Int16)
NO_TYPE(fmi3GetUInt16, "UInt16", fmi3UInt16)
NO_TYPE(fmi3GetUInt32, "UInt32", fmi3UInt32)
NO_TYPE(fmi3GetUInt64, "UInt64", fmi3UInt64)
NO_TYPE(fmi3GetString, "String", fmi3String)
NO_TYPE(fmi3SetFloat32, "Float32", const fmi3Float32)
NO_TYPE(fmi3SetInt8, "Int8", const fmi3Int8)
NO_TYPE(fmi3SetUInt8, "UInt8", const fmi3UInt8)
NO_TYPE(fmi3SetInt16, "Int16", const fmi3Int16)
NO_TYPE(fmi3SetUInt16, "UInt16", const fmi3UInt16)
NO_TYPE(fmi3SetUInt32, "UInt32", const fmi3UInt32)
NO_TYPE(fmi3SetUInt64, "UInt64", const fmi3UInt64)
NO_TYPE(fmi3SetString, "String", const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3GetBinary");
    return FMI3_STATUS(ls_get_binary(INST, vr, nvr, valueSizes, values, nValues));
#endif
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    if (!instance) return fmi3Error;
    return nvr == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3SetBinary");
    return FMI3_STATUS(ls_set_binary(INST, vr, nvr, valueSizes, values, nValues));
#endif
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    if (!instance) return fmi3Error;
    return nvr == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3GetClock");
    return FMI3_STATUS(ls_get_clock(INST, vr, nvr, values));
#endif
    (void)vr; (void)values;
    if (!instance) return fmi3Error;
    return nvr == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3SetClock");
    return FMI3_STATUS(ls_set_clock(INST, vr, nvr, values));
#endif
    (void)vr; (void)values;
    if (!instance) return fmi3Error;
    return nvr == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    if (!instance) return fmi3Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi3GetNumberOfVariableDependencies: see the ModelStructure instead");
    return fmi3Error;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    if (!instance) return fmi3Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi3GetVariableDependencies: see the ModelStructure instead");
    return fmi3Error;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return FMI3_STATUS(core_fmu_state_get(INST, FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return FMI3_STATUS(core_fmu_state_set(INST, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    return FMI3_STATUS(core_fmu_state_free(FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)instance; (void)FMUState;
    return FMI3_STATUS(core_serialized_size(size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    return FMI3_STATUS(core_serialize(INST, FMUState, serializedState, size, "fmi3SerializeFMUState"));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState *FMUState) {
    return FMI3_STATUS(core_deserialize(INST, serializedState, size, FMUState));
}

static fmi3Status not_provided(fmi3Instance instance, const char *what) {
    if (!instance) return fmi3Error;
    core_log(INST, WMR_ERROR, "logStatusError", "%s is not provided by model %s", what, MODEL_NAME);
    return fmi3Error;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return not_provided(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return not_provided(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return not_provided(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return not_provided(instance, "fmi3ExitConfigurationMode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3GetIntervalDecimal");
    return FMI3_STATUS(ls_get_interval(INST, vr, nvr, intervals, qualifiers));
#endif
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3GetIntervalFraction");
    return FMI3_STATUS(ls_get_interval_fraction(INST, vr, nvr, counters, resolutions, qualifiers));
#endif
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return not_provided(instance, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
#ifdef WMR_LSBUS
    CHECK_I("fmi3GetShiftDecimal");
    return FMI3_STATUS(ls_get_shift(INST, vr, nvr, shifts));
#endif
    (void)vr; (void)nvr; (void)shifts;
    return not_provided(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return not_provided(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return not_provided(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    CHECK_I("fmi3EvaluateDiscreteStates");
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    CHECK_I("fmi3UpdateDiscreteStates");
#ifdef WMR_LSBUS
    if (!INST->modelExchange) {
        int defined = 0;
        double next = 0.0;
        if (INST->state != MODE_EVENT) {
            core_log(INST, WMR_ERROR, "logStatusError", "fmi3UpdateDiscreteStates: only allowed in Event Mode");
            return fmi3Error;
        }
        if (ls_update(INST, &defined, &next) != WMR_OK) return fmi3Error;
        if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
        if (terminateSimulation) *terminateSimulation = fmi3False;
        if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
        if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
        if (nextEventTimeDefined) *nextEventTimeDefined = defined ? fmi3True : fmi3False;
        if (nextEventTime) *nextEventTime = defined ? next : 0.0;
        return fmi3OK;
    }
#endif
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---- Model Exchange ---- */

#define CHECK_ME(fn)                                                                     \
    CHECK_I(fn);                                                                          \
    if (N_X == 0 || !INST->modelExchange) {                                              \
        core_log(INST, WMR_ERROR, "logStatusError", fn ": not a Model Exchange instance"); \
        return fmi3Error;                                                                 \
    }

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CHECK_ME("fmi3EnterContinuousTimeMode");
    INST->state = MODE_CONT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_ME("fmi3CompletedIntegratorStep");
    if (enterEventMode) *enterEventMode = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CHECK_ME("fmi3SetTime");
    core_set_time(INST, time);
    INST->isDirty = 1;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    CHECK_ME("fmi3SetContinuousStates");
    return FMI3_STATUS(core_set_continuous_states(INST, x, nx, "fmi3SetContinuousStates"));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nx) {
    CHECK_ME("fmi3GetContinuousStateDerivatives");
    return FMI3_STATUS(core_get_derivatives(INST, derivatives, nx, "fmi3GetContinuousStateDerivatives"));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t ni) {
    (void)eventIndicators;
    CHECK_ME("fmi3GetEventIndicators");
    return ni == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    CHECK_ME("fmi3GetContinuousStates");
    return FMI3_STATUS(core_get_continuous_states(INST, x, nx));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    CHECK_ME("fmi3GetNominalsOfContinuousStates");
    return FMI3_STATUS(core_get_nominals(nominals, nx));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    CHECK_I("fmi3GetNumberOfEventIndicators");
    if (!nEventIndicators) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    CHECK_I("fmi3GetNumberOfContinuousStates");
    if (!nContinuousStates) return fmi3Error;
    *nContinuousStates = INST->modelExchange ? (size_t)N_X : 0;
    return fmi3OK;
}

/* ---- Co-Simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK_I("fmi3EnterStepMode");
    INST->state = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return not_provided(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    WmrStatus st;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_I("fmi3DoStep");
    st = core_do_step(INST, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->s.time;
    return st == WMR_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition");
}
