/*
 * FMI 2.0 API (Model Exchange and Co-Simulation) over the shared core (fmu_core.h).
 * Hand-written; the FMI headers come from the importer (fmpy/c-code when built by uvms fmu).
 * Every function checks its instance and the call sequence before doing anything.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

typedef char fmi2_vr_is_unsigned[(sizeof(fmi2ValueReference) == sizeof(unsigned)) ? 1 : -1];

#define INSTANCE(fn, modes)                                                                 \
    FMUInstance *c = (FMUInstance *)comp;                                                   \
    if (!fmu_allowed(c, fn, modes)) return fmi2Error

#define ME_ONLY(fn)                                                                         \
    if (c->iface != FMU_ME)                                                                 \
    return (fmi2Status)fmu_error(c, "%s: not available in a Co-Simulation instance", fn)

#define CS_ONLY(fn)                                                                         \
    if (c->iface != FMU_CS)                                                                 \
    return (fmi2Status)fmu_error(c, "%s: not available in a Model Exchange instance", fn)

#define SETTERS (MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_EVENT | MODE_CONT)
#define ME_GETTERS (MODE_INIT | MODE_EVENT | MODE_CONT | MODE_TERMINATED | MODE_ERROR)
#define INT_TYPES ((1u << FMU_TYPE_INT32) | (1u << FMU_TYPE_ENUM))
#define CHUNK 64

/* The FMI 2 logger is printf-like: hand it the message with '%' doubled. */
static void fmi2_log_thunk(FMUInstance *c, FMUStatus status, const char *category, const char *message)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->log_cb;
    char buf[2100];
    size_t i, j = 0;
    if (!logger) return;
    for (i = 0; message[i] && j + 2 < sizeof buf; ++i) {
        if (message[i] == '%') buf[j++] = '%';
        buf[j++] = message[i];
    }
    buf[j] = '\0';
    logger((fmi2ComponentEnvironment)c->env, c->name, (fmi2Status)status, category, buf);
}

/* ------------------------------------------------------------------ common */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    INSTANCE("fmi2SetDebugLogging", MODE_ANY);
    return (fmi2Status)fmu_set_debug_logging(c, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    FMUInterface iface = fmuType == fmi2CoSimulation ? FMU_CS : FMU_ME;
    FMUAnyFn cb = functions ? (FMUAnyFn)functions->logger : (FMUAnyFn)0;
    void *env = functions ? functions->componentEnvironment : NULL;
    FMUInstance *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL; /* the standard requires the callbacks */
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        if (functions->logger)
            functions->logger(env, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", "fmi2Instantiate: unknown fmuType %d",
                              (int)fmuType);
        return NULL;
    }
    c = fmu_instantiate(2, iface, instanceName, fmuGUID, loggingOn, fmi2_log_thunk, cb, env);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    FMUInstance *c = (FMUInstance *)comp;
    if (!fmu_is_instance(c)) return;
    fmu_free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    INSTANCE("fmi2SetupExperiment", MODE_INSTANTIATED);
    return (fmi2Status)fmu_setup_experiment(c, toleranceDefined, tolerance, startTime,
                                            stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    INSTANCE("fmi2EnterInitializationMode", MODE_INSTANTIATED);
    return (fmi2Status)fmu_enter_initialization(c);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    INSTANCE("fmi2ExitInitializationMode", MODE_INIT);
    return (fmi2Status)fmu_exit_initialization(c);
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    INSTANCE("fmi2Terminate", MODE_STEP | MODE_EVENT | MODE_CONT | MODE_ERROR);
    return (fmi2Status)fmu_terminate(c);
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    INSTANCE("fmi2Reset", MODE_ANY);
    return (fmi2Status)fmu_reset(c);
}

/* ------------------------------------------------------------------ values */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    INSTANCE("fmi2GetReal", MODE_GETTERS);
    return (fmi2Status)fmu_get_real(c, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    INSTANCE("fmi2SetReal", SETTERS);
    return (fmi2Status)fmu_set_real(c, "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    int64_t buf[CHUNK];
    size_t done, k;
    INSTANCE("fmi2GetInteger", MODE_GETTERS);
    if (nvr > 0 && (!vr || !value)) return (fmi2Status)fmu_error(c, "fmi2GetInteger: NULL array");
    for (done = 0; done < nvr; done += CHUNK) {
        size_t m = nvr - done < CHUNK ? nvr - done : CHUNK;
        FMUStatus s = fmu_get_int(c, "fmi2GetInteger", INT_TYPES, vr + done, m, buf);
        if (s != FMU_OK) return (fmi2Status)s;
        for (k = 0; k < m; ++k) value[done + k] = (fmi2Integer)buf[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    int64_t buf[CHUNK];
    size_t done, k;
    INSTANCE("fmi2SetInteger", SETTERS);
    if (nvr > 0 && (!vr || !value)) return (fmi2Status)fmu_error(c, "fmi2SetInteger: NULL array");
    if (nvr > CHUNK)
        return (fmi2Status)fmu_error(c, "fmi2SetInteger: at most %d values per call", CHUNK);
    for (done = 0; done < nvr; done += CHUNK) {
        size_t m = nvr - done < CHUNK ? nvr - done : CHUNK;
        for (k = 0; k < m; ++k) buf[k] = value[done + k];
        {
            FMUStatus s = fmu_set_int(c, "fmi2SetInteger", INT_TYPES, vr + done, m, buf);
            if (s != FMU_OK) return (fmi2Status)s;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    INSTANCE("fmi2GetBoolean", MODE_GETTERS);
    (void)value;
    return (fmi2Status)fmu_no_such_type(c, "fmi2GetBoolean", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    INSTANCE("fmi2SetBoolean", SETTERS);
    (void)value;
    return (fmi2Status)fmu_no_such_type(c, "fmi2SetBoolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    INSTANCE("fmi2GetString", MODE_GETTERS);
    (void)value;
    return (fmi2Status)fmu_no_such_type(c, "fmi2GetString", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    INSTANCE("fmi2SetString", SETTERS);
    (void)value;
    return (fmi2Status)fmu_no_such_type(c, "fmi2SetString", vr, nvr);
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    INSTANCE("fmi2GetFMUstate", MODE_ANY);
    return (fmi2Status)fmu_get_state(c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate)
{
    INSTANCE("fmi2SetFMUstate", MODE_ANY);
    return (fmi2Status)fmu_set_state(c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    INSTANCE("fmi2FreeFMUstate", MODE_ANY);
    return (fmi2Status)fmu_free_state(c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size)
{
    INSTANCE("fmi2SerializedFMUstateSize", MODE_ANY);
    (void)FMUstate;
    if (!size) return (fmi2Status)fmu_error(c, "fmi2SerializedFMUstateSize: size is NULL");
    *size = fmu_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    INSTANCE("fmi2SerializeFMUstate", MODE_ANY);
    return (fmi2Status)fmu_serialize(c, "fmi2SerializeFMUstate", FMUstate,
                                     (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    INSTANCE("fmi2DeSerializeFMUstate", MODE_ANY);
    return (fmi2Status)fmu_deserialize(c, "fmi2DeSerializeFMUstate",
                                       (const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp,
                                        const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    INSTANCE("fmi2GetDirectionalDerivative",
             MODE_INIT | MODE_STEP | MODE_EVENT | MODE_CONT | MODE_TERMINATED);
#if !FMU_ME_DIRECTIONAL
    if (c->iface == FMU_ME)
        return (fmi2Status)fmu_error(c, "fmi2GetDirectionalDerivative: not provided for Model "
                                        "Exchange (providesDirectionalDerivative=false)");
#endif
#if !FMU_CS_DIRECTIONAL
    if (c->iface == FMU_CS)
        return (fmi2Status)fmu_error(c, "fmi2GetDirectionalDerivative: not provided for "
                                        "Co-Simulation (providesDirectionalDerivative=false)");
#endif
    return (fmi2Status)fmu_directional(c, "fmi2GetDirectionalDerivative", vUnknown_ref,
                                       nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}

/* ------------------------------------------------------------------ model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component comp)
{
    INSTANCE("fmi2EnterEventMode", MODE_CONT);
    ME_ONLY("fmi2EnterEventMode");
    return (fmi2Status)fmu_enter_event_mode(c, "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *eventInfo)
{
    int need, term, nom, val, def;
    double next;
    FMUStatus s;
    INSTANCE("fmi2NewDiscreteStates", MODE_EVENT);
    ME_ONLY("fmi2NewDiscreteStates");
    if (!eventInfo) return (fmi2Status)fmu_error(c, "fmi2NewDiscreteStates: eventInfo is NULL");
    s = fmu_update_discrete(c, "fmi2NewDiscreteStates", &need, &term, &nom, &val, &def, &next);
    eventInfo->newDiscreteStatesNeeded = need;
    eventInfo->terminateSimulation = term;
    eventInfo->nominalsOfContinuousStatesChanged = nom;
    eventInfo->valuesOfContinuousStatesChanged = val;
    eventInfo->nextEventTimeDefined = def;
    eventInfo->nextEventTime = next;
    return (fmi2Status)s;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp)
{
    INSTANCE("fmi2EnterContinuousTimeMode", MODE_EVENT);
    ME_ONLY("fmi2EnterContinuousTimeMode");
    return (fmi2Status)fmu_enter_continuous_mode(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    int e = 0, t = 0;
    FMUStatus s;
    INSTANCE("fmi2CompletedIntegratorStep", MODE_CONT);
    ME_ONLY("fmi2CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return (fmi2Status)fmu_error(c, "fmi2CompletedIntegratorStep: NULL output argument");
    s = fmu_completed_step(c, "fmi2CompletedIntegratorStep", &e, &t);
    *enterEventMode = e;
    *terminateSimulation = t;
    return (fmi2Status)s;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time)
{
    INSTANCE("fmi2SetTime", MODE_EVENT | MODE_CONT);
    ME_ONLY("fmi2SetTime");
    return (fmi2Status)fmu_set_time(c, time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx)
{
    INSTANCE("fmi2SetContinuousStates", MODE_CONT);
    ME_ONLY("fmi2SetContinuousStates");
    return (fmi2Status)fmu_set_states(c, x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx)
{
    INSTANCE("fmi2GetDerivatives", ME_GETTERS);
    ME_ONLY("fmi2GetDerivatives");
    return (fmi2Status)fmu_get_derivatives(c, "fmi2GetDerivatives", derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni)
{
    INSTANCE("fmi2GetEventIndicators", ME_GETTERS);
    ME_ONLY("fmi2GetEventIndicators");
    return (fmi2Status)fmu_get_event_indicators(c, "fmi2GetEventIndicators", eventIndicators,
                                                ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx)
{
    INSTANCE("fmi2GetContinuousStates", ME_GETTERS);
    ME_ONLY("fmi2GetContinuousStates");
    return (fmi2Status)fmu_get_states(c, "fmi2GetContinuousStates", x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[],
                                             size_t nx)
{
    INSTANCE("fmi2GetNominalsOfContinuousStates", ME_GETTERS | MODE_INSTANTIATED);
    ME_ONLY("fmi2GetNominalsOfContinuousStates");
    return (fmi2Status)fmu_get_nominals(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
}

/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    INSTANCE("fmi2SetRealInputDerivatives", MODE_INSTANTIATED | MODE_INIT | MODE_STEP);
    CS_ONLY("fmi2SetRealInputDerivatives");
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)fmu_error(c, "fmi2SetRealInputDerivatives: inputs are not interpolated "
                                    "(canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    INSTANCE("fmi2GetRealOutputDerivatives", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi2GetRealOutputDerivatives");
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)fmu_error(c, "fmi2GetRealOutputDerivatives: no output derivatives "
                                    "(maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    INSTANCE("fmi2DoStep", MODE_STEP);
    CS_ONLY("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    return (fmi2Status)fmu_do_step(c, "fmi2DoStep", currentCommunicationPoint,
                                   communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component comp)
{
    INSTANCE("fmi2CancelStep", MODE_STEP);
    CS_ONLY("fmi2CancelStep");
    return (fmi2Status)fmu_error(c, "fmi2CancelStep: fmi2DoStep never runs asynchronously");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value)
{
    INSTANCE("fmi2GetStatus", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi2GetStatus");
    (void)value;
    return (fmi2Status)fmu_error(c, "fmi2GetStatus: status kind %d not provided (fmi2DoStep "
                                    "is synchronous)", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    INSTANCE("fmi2GetRealStatus", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi2GetRealStatus");
    if (!value) return (fmi2Status)fmu_error(c, "fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime)
        return (fmi2Status)fmu_error(c, "fmi2GetRealStatus: status kind %d not provided",
                                     (int)s);
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value)
{
    INSTANCE("fmi2GetIntegerStatus", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi2GetIntegerStatus");
    (void)value;
    return (fmi2Status)fmu_error(c, "fmi2GetIntegerStatus: status kind %d not provided",
                                 (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value)
{
    INSTANCE("fmi2GetBooleanStatus", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi2GetBooleanStatus");
    if (!value) return (fmi2Status)fmu_error(c, "fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated)
        return (fmi2Status)fmu_error(c, "fmi2GetBooleanStatus: status kind %d not provided",
                                     (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value)
{
    INSTANCE("fmi2GetStringStatus", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi2GetStringStatus");
    (void)value;
    return (fmi2Status)fmu_error(c, "fmi2GetStringStatus: status kind %d not provided", (int)s);
}
