/* FMI 2.0 entry points (Co-Simulation, and Model Exchange when N_X > 0) over
 * the model contract of wmr_fmu.h. */
#include "fmi2Functions.h"

#include "layer_core.h"

#define CORE_OK fmi2OK
#define CORE_ERROR fmi2Error
#define FMI2_STATUS(st) ((st) == WMR_OK ? fmi2OK : fmi2Error)

typedef struct {
    Instance inst;
    fmi2CallbackFunctions cb;
} Fmi2Instance;

static void fmi2_log(Instance *inst, int status, const char *category, const char *message) {
    Fmi2Instance *c = (Fmi2Instance *)inst;
    fmi2Status st = status == WMR_OK ? fmi2OK : status == WMR_WARNING ? fmi2Warning : fmi2Error;
    if (c->cb.logger) c->cb.logger(c->cb.componentEnvironment, inst->instanceName, st, category, "%s", message);
}

#define INST ((Instance *)c)
#define CHECK_C(fn)                 \
    if (!c) return fmi2Error;       \
    if (INST->state == MODE_ERROR) { \
        core_log(INST, WMR_ERROR, "logStatusError", fn ": the instance is in the error state"); \
        return fmi2Error;           \
    }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    INST->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Instance *c;
    (void)fmuResourceLocation; (void)visible;
    if (!functions) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate: GUID %s does not match %s of model %s",
                              fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN, MODEL_NAME);
        return NULL;
    }
    if (fmuType == fmi2ModelExchange && N_X == 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate: model %s supports Co-Simulation only", MODEL_NAME);
        return NULL;
    }
    c = (Fmi2Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->cb = *functions;
    c->inst.instanceName = instanceName ? core_strdup(instanceName) : core_strdup("");
    c->inst.env = functions->componentEnvironment;
    c->inst.log = fmi2_log;
    c->inst.loggingOn = loggingOn ? 1 : 0;
    c->inst.modelExchange = fmuType == fmi2ModelExchange;
    core_reset(&c->inst);
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free((void *)INST->instanceName);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK_C("fmi2SetupExperiment");
    if (INST->state != MODE_INSTANTIATED) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi2SetupExperiment: only allowed after instantiation");
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi2SetupExperiment: startTime must be finite, got %g", startTime);
        return fmi2Error;
    }
    core_set_time(INST, startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_C("fmi2EnterInitializationMode");
    if (INST->state != MODE_INSTANTIATED) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi2EnterInitializationMode: only allowed after instantiation");
        return fmi2Error;
    }
    INST->state = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_C("fmi2ExitInitializationMode");
    if (INST->state != MODE_INIT) {
        core_log(INST, WMR_ERROR, "logStatusError", "fmi2ExitInitializationMode: not in initialization mode");
        return fmi2Error;
    }
    if (core_exit_init(INST) != WMR_OK) return fmi2Error;
    INST->state = INST->modelExchange ? MODE_EVENT : MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK_C("fmi2Terminate");
    INST->state = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    core_reset(INST);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = INST;
    CHECK_C("fmi2GetReal");
    CORE_GET(VR_REAL, N_REAL, real, (fmi2Real), ALL_OF_TYPE)
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *inst = INST;
    CHECK_C("fmi2GetInteger");
    CORE_GET(VR_INT, N_INT, integer, (fmi2Integer), ALL_OF_TYPE)
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = INST;
    CHECK_C("fmi2GetBoolean");
    CORE_GET(VR_BOOL, N_BOOL, boolean, (fmi2Boolean), ALL_OF_TYPE)
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    CHECK_C("fmi2GetString");
    if (nvr == 0) return fmi2OK;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2GetString: model %s has no String variable (value reference %u)", MODEL_NAME, vr[0]);
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = INST;
    CHECK_C("fmi2SetReal");
    CORE_SET(VR_REAL, KIND_REAL, NAME_REAL, N_REAL, real, (double), ALL_OF_TYPE)
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *inst = INST;
    CHECK_C("fmi2SetInteger");
    CORE_SET(VR_INT, KIND_INT, NAME_INT, N_INT, integer, (int32_t), ALL_OF_TYPE)
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = INST;
    CHECK_C("fmi2SetBoolean");
    CORE_SET(VR_BOOL, KIND_BOOL, NAME_BOOL, N_BOOL, boolean, (int32_t) !!, ALL_OF_TYPE)
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    CHECK_C("fmi2SetString");
    if (nvr == 0) return fmi2OK;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2SetString: model %s has no String variable (value reference %u)", MODEL_NAME, vr[0]);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) { return FMI2_STATUS(core_fmu_state_get(INST, FMUstate)); }

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) { return FMI2_STATUS(core_fmu_state_set(INST, FMUstate)); }

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    return FMI2_STATUS(core_fmu_state_free(FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c; (void)FMUstate;
    return FMI2_STATUS(core_serialized_size(size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return FMI2_STATUS(core_serialize(INST, FMUstate, serializedState, size, "fmi2SerializeFMUstate"));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    return FMI2_STATUS(core_deserialize(INST, serializedState, size, FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (!c) return fmi2Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ---- Co-Simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    if (!c) return fmi2Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    if (!c) return fmi2Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_C("fmi2DoStep");
    return core_do_step(INST, currentCommunicationPoint, communicationStepSize) == WMR_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    if (!c) return fmi2Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2CancelStep: doStep never returns fmi2Pending");
    return fmi2Error;
}

static fmi2Status status_query(fmi2Component c, fmi2StatusKind s) {
    (void)s;
    if (!c) return fmi2Error;
    core_log(INST, WMR_ERROR, "logStatusError", "fmi2Get*Status: doStep is synchronous, no status to query");
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) { (void)value; return status_query(c, s); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (c && s == fmi2LastSuccessfulTime && value) { *value = INST->s.time; return fmi2OK; }
    return status_query(c, s);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) { (void)value; return status_query(c, s); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (c && s == fmi2Terminated && value) { *value = fmi2False; return fmi2OK; }
    return status_query(c, s);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) { (void)value; return status_query(c, s); }

/* ---- Model Exchange ---- */

#define CHECK_ME(fn)                                                                     \
    CHECK_C(fn);                                                                          \
    if (N_X == 0 || !INST->modelExchange) {                                              \
        core_log(INST, WMR_ERROR, "logStatusError", fn ": not a Model Exchange instance"); \
        return fmi2Error;                                                                 \
    }

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK_ME("fmi2EnterEventMode");
    INST->state = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    CHECK_ME("fmi2NewDiscreteStates");
    if (!info) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK_ME("fmi2EnterContinuousTimeMode");
    INST->state = MODE_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_ME("fmi2CompletedIntegratorStep");
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK_ME("fmi2SetTime");
    core_set_time(INST, time);
    INST->isDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK_ME("fmi2SetContinuousStates");
    return FMI2_STATUS(core_set_continuous_states(INST, x, nx, "fmi2SetContinuousStates"));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    CHECK_ME("fmi2GetDerivatives");
    return FMI2_STATUS(core_get_derivatives(INST, derivatives, nx, "fmi2GetDerivatives"));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    CHECK_ME("fmi2GetEventIndicators");
    return ni == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK_ME("fmi2GetContinuousStates");
    return FMI2_STATUS(core_get_continuous_states(INST, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    CHECK_ME("fmi2GetNominalsOfContinuousStates");
    return FMI2_STATUS(core_get_nominals(x_nominal, nx));
}
