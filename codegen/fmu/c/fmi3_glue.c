/*
 * FMI 3.0 API (Model Exchange and Co-Simulation; no Scheduled Execution, no clocks, no event
 * mode in Co-Simulation) over the shared core (fmu_core.h). Hand-written; the FMI headers come
 * from the importer (fmpy/c-code when built by uvms fmu).
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

typedef char fmi3_vr_is_unsigned[(sizeof(fmi3ValueReference) == sizeof(unsigned)) ? 1 : -1];

#define INSTANCE(fn, modes)                                                                 \
    FMUInstance *c = (FMUInstance *)instance;                                               \
    if (!fmu_allowed(c, fn, modes)) return fmi3Error

#define ME_ONLY(fn)                                                                         \
    if (c->iface != FMU_ME)                                                                 \
    return (fmi3Status)fmu_error(c, "%s: not available in a Co-Simulation instance", fn)

#define CS_ONLY(fn)                                                                         \
    if (c->iface != FMU_CS)                                                                 \
    return (fmi3Status)fmu_error(c, "%s: not available in a Model Exchange instance", fn)

#define SETTERS (MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_EVENT | MODE_CONT)
#define ME_GETTERS (MODE_INIT | MODE_EVENT | MODE_CONT | MODE_TERMINATED | MODE_ERROR)
#define VRS(p) ((const unsigned *)(p))
#define CHUNK 64

static void fmi3_log_thunk(FMUInstance *c, FMUStatus status, const char *category, const char *message)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)c->log_cb;
    if (logger) logger((fmi3InstanceEnvironment)c->env, (fmi3Status)status, category, message);
}

static FMUStatus check_counts(FMUInstance *c, const char *fn, size_t nvr, size_t nvalues)
{
    if (nvr != nvalues)
        return fmu_error(c, "%s: %u value references but %u values (every variable of %s is "
                            "a scalar)", fn, (unsigned)nvr, (unsigned)nvalues, MODEL_IDENTIFIER);
    return FMU_OK;
}

/* ------------------------------------------------------------------ common */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    INSTANCE("fmi3SetDebugLogging", MODE_ANY);
    return (fmi3Status)fmu_set_debug_logging(c, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    return (fmi3Instance)fmu_instantiate(3, FMU_ME, instanceName, instantiationToken,
                                         loggingOn, fmi3_log_thunk, (FMUAnyFn)logMessage,
                                         instanceEnvironment);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    FMUInstance *c;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    c = fmu_instantiate(3, FMU_CS, instanceName, instantiationToken, loggingOn, fmi3_log_thunk,
                        (FMUAnyFn)logMessage, instanceEnvironment);
    if (!c) return NULL;
    if (eventModeUsed) {
        fmu_error(c, "fmi3InstantiateCoSimulation: event mode requested but the FMU has none "
                     "(hasEventMode=false)");
        fmu_free(c);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        fmu_error(c, "fmi3InstantiateCoSimulation: %u intermediate variables requested but the "
                     "FMU provides no intermediate update", (unsigned)nRequiredIntermediateVariables);
        fmu_free(c);
        return NULL;
    }
    return (fmi3Instance)c;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER
                   " does not support Scheduled Execution");
    (void)instanceName;
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    FMUInstance *c = (FMUInstance *)instance;
    if (!fmu_is_instance(c)) return;
    fmu_free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    FMUStatus s;
    INSTANCE("fmi3EnterInitializationMode", MODE_INSTANTIATED);
    s = fmu_setup_experiment(c, toleranceDefined, tolerance, startTime, stopTimeDefined,
                             stopTime);
    if (s != FMU_OK) return (fmi3Status)s;
    return (fmi3Status)fmu_enter_initialization(c);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    INSTANCE("fmi3ExitInitializationMode", MODE_INIT);
    return (fmi3Status)fmu_exit_initialization(c);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    INSTANCE("fmi3EnterEventMode", MODE_CONT | MODE_STEP);
    ME_ONLY("fmi3EnterEventMode");
    return (fmi3Status)fmu_enter_event_mode(c, "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    INSTANCE("fmi3Terminate", MODE_STEP | MODE_EVENT | MODE_CONT | MODE_ERROR);
    return (fmi3Status)fmu_terminate(c);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    INSTANCE("fmi3Reset", MODE_ANY);
    return (fmi3Status)fmu_reset(c);
}

/* ------------------------------------------------------------------ values */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    FMUStatus s;
    INSTANCE("fmi3GetFloat64", MODE_GETTERS);
    s = check_counts(c, "fmi3GetFloat64", nValueReferences, nValues);
    if (s != FMU_OK) return (fmi3Status)s;
    return (fmi3Status)fmu_get_real(c, "fmi3GetFloat64", VRS(valueReferences),
                                    nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    FMUStatus s;
    INSTANCE("fmi3SetFloat64", SETTERS);
    s = check_counts(c, "fmi3SetFloat64", nValueReferences, nValues);
    if (s != FMU_OK) return (fmi3Status)s;
    return (fmi3Status)fmu_set_real(c, "fmi3SetFloat64", VRS(valueReferences),
                                    nValueReferences, values);
}

static fmi3Status get_ints(FMUInstance *c, const char *fn, unsigned types,
                           const fmi3ValueReference *vr, size_t n, size_t nv, void *values,
                           int wide)
{
    int64_t buf[CHUNK];
    size_t done, k;
    FMUStatus s = check_counts(c, fn, n, nv);
    if (s != FMU_OK) return (fmi3Status)s;
    if (n > 0 && (!vr || !values)) return (fmi3Status)fmu_error(c, "%s: NULL array", fn);
    for (done = 0; done < n; done += CHUNK) {
        size_t m = n - done < CHUNK ? n - done : CHUNK;
        s = fmu_get_int(c, fn, types, VRS(vr) + done, m, buf);
        if (s != FMU_OK) return (fmi3Status)s;
        for (k = 0; k < m; ++k) {
            if (wide) ((fmi3Int64 *)values)[done + k] = buf[k];
            else ((fmi3Int32 *)values)[done + k] = (fmi3Int32)buf[k];
        }
    }
    return fmi3OK;
}

static fmi3Status set_ints(FMUInstance *c, const char *fn, unsigned types,
                           const fmi3ValueReference *vr, size_t n, size_t nv,
                           const void *values, int wide)
{
    int64_t buf[CHUNK];
    size_t k;
    FMUStatus s = check_counts(c, fn, n, nv);
    if (s != FMU_OK) return (fmi3Status)s;
    if (n > 0 && (!vr || !values)) return (fmi3Status)fmu_error(c, "%s: NULL array", fn);
    if (n > CHUNK) return (fmi3Status)fmu_error(c, "%s: at most %d values per call", fn, CHUNK);
    for (k = 0; k < n; ++k)
        buf[k] = wide ? ((const fmi3Int64 *)values)[k] : ((const fmi3Int32 *)values)[k];
    return (fmi3Status)fmu_set_int(c, fn, types, VRS(vr), n, buf);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    INSTANCE("fmi3GetInt32", MODE_GETTERS);
    return get_ints(c, "fmi3GetInt32", 1u << FMU_TYPE_INT32, valueReferences, nValueReferences,
                    nValues, values, 0);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    INSTANCE("fmi3SetInt32", SETTERS);
    return set_ints(c, "fmi3SetInt32", 1u << FMU_TYPE_INT32, valueReferences, nValueReferences,
                    nValues, values, 0);
}

/* Enumerations are accessed as Int64 in FMI 3. */
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int64 values[], size_t nValues)
{
    INSTANCE("fmi3GetInt64", MODE_GETTERS);
    return get_ints(c, "fmi3GetInt64", 1u << FMU_TYPE_ENUM, valueReferences, nValueReferences,
                    nValues, values, 1);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int64 values[], size_t nValues)
{
    INSTANCE("fmi3SetInt64", SETTERS);
    return set_ints(c, "fmi3SetInt64", 1u << FMU_TYPE_ENUM, valueReferences, nValueReferences,
                    nValues, values, 1);
}

/* Types the FMUs do not have: only empty requests succeed. */
#define NO_SUCH_GETTER(NAME, T)                                                             \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],     \
                    size_t nValueReferences, T values[], size_t nValues)                    \
    {                                                                                       \
        INSTANCE(#NAME, MODE_GETTERS);                                                      \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return (fmi3Status)fmu_no_such_type(c, #NAME, VRS(valueReferences), nValueReferences); \
    }
#define NO_SUCH_SETTER(NAME, T)                                                             \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],     \
                    size_t nValueReferences, const T values[], size_t nValues)              \
    {                                                                                       \
        INSTANCE(#NAME, SETTERS);                                                           \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return (fmi3Status)fmu_no_such_type(c, #NAME, VRS(valueReferences), nValueReferences); \
    }

NO_SUCH_GETTER(fmi3GetFloat32, fmi3Float32)
NO_SUCH_GETTER(fmi3GetInt8, fmi3Int8)
NO_SUCH_GETTER(fmi3GetUInt8, fmi3UInt8)
NO_SUCH_GETTER(fmi3GetInt16, fmi3Int16)
NO_SUCH_GETTER(fmi3GetUInt16, fmi3UInt16)
NO_SUCH_GETTER(fmi3GetUInt32, fmi3UInt32)
NO_SUCH_GETTER(fmi3GetUInt64, fmi3UInt64)
NO_SUCH_GETTER(fmi3GetBoolean, fmi3Boolean)
NO_SUCH_GETTER(fmi3GetString, fmi3String)
NO_SUCH_SETTER(fmi3SetFloat32, fmi3Float32)
NO_SUCH_SETTER(fmi3SetInt8, fmi3Int8)
NO_SUCH_SETTER(fmi3SetUInt8, fmi3UInt8)
NO_SUCH_SETTER(fmi3SetInt16, fmi3Int16)
NO_SUCH_SETTER(fmi3SetUInt16, fmi3UInt16)
NO_SUCH_SETTER(fmi3SetUInt32, fmi3UInt32)
NO_SUCH_SETTER(fmi3SetUInt64, fmi3UInt64)
NO_SUCH_SETTER(fmi3SetBoolean, fmi3Boolean)
NO_SUCH_SETTER(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    INSTANCE("fmi3GetBinary", MODE_GETTERS);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return (fmi3Status)fmu_no_such_type(c, "fmi3GetBinary", VRS(valueReferences),
                                        nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    INSTANCE("fmi3SetBinary", SETTERS);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return (fmi3Status)fmu_no_such_type(c, "fmi3SetBinary", VRS(valueReferences),
                                        nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    INSTANCE("fmi3GetClock", MODE_ANY);
    (void)values;
    return (fmi3Status)fmu_no_such_type(c, "fmi3GetClock", VRS(valueReferences),
                                        nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    INSTANCE("fmi3SetClock", MODE_ANY);
    (void)values;
    return (fmi3Status)fmu_no_such_type(c, "fmi3SetClock", VRS(valueReferences),
                                        nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    INSTANCE("fmi3GetNumberOfVariableDependencies", MODE_ANY);
    (void)valueReference;
    (void)nDependencies;
    return (fmi3Status)fmu_error(c, "fmi3GetNumberOfVariableDependencies: not provided "
                                    "(providesPerElementDependencies=false; see ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    INSTANCE("fmi3GetVariableDependencies", MODE_ANY);
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return (fmi3Status)fmu_error(c, "fmi3GetVariableDependencies: not provided "
                                    "(providesPerElementDependencies=false; see ModelStructure)");
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    INSTANCE("fmi3GetFMUState", MODE_ANY);
    return (fmi3Status)fmu_get_state(c, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    INSTANCE("fmi3SetFMUState", MODE_ANY);
    return (fmi3Status)fmu_set_state(c, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    INSTANCE("fmi3FreeFMUState", MODE_ANY);
    return (fmi3Status)fmu_free_state(c, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size)
{
    INSTANCE("fmi3SerializedFMUStateSize", MODE_ANY);
    (void)FMUState;
    if (!size) return (fmi3Status)fmu_error(c, "fmi3SerializedFMUStateSize: size is NULL");
    *size = fmu_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    INSTANCE("fmi3SerializeFMUState", MODE_ANY);
    return (fmi3Status)fmu_serialize(c, "fmi3SerializeFMUState", FMUState, serializedState,
                                     size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    INSTANCE("fmi3DeserializeFMUState", MODE_ANY);
    return (fmi3Status)fmu_deserialize(c, "fmi3DeserializeFMUState", serializedState, size,
                                       FMUState);
}

/* ------------------------------------------------------------------ partial derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    INSTANCE("fmi3GetDirectionalDerivative",
             MODE_INIT | MODE_STEP | MODE_EVENT | MODE_CONT | MODE_TERMINATED);
#if !FMU_ME_DIRECTIONAL
    if (c->iface == FMU_ME)
        return (fmi3Status)fmu_error(c, "fmi3GetDirectionalDerivative: not provided for Model "
                                        "Exchange (providesDirectionalDerivatives=false)");
#endif
#if !FMU_CS_DIRECTIONAL
    if (c->iface == FMU_CS)
        return (fmi3Status)fmu_error(c, "fmi3GetDirectionalDerivative: not provided for "
                                        "Co-Simulation (providesDirectionalDerivatives=false)");
#endif
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return (fmi3Status)fmu_error(c, "fmi3GetDirectionalDerivative: %u seeds for %u knowns, "
                                        "%u sensitivities for %u unknowns (scalar variables)",
                                     (unsigned)nSeed, (unsigned)nKnowns, (unsigned)nSensitivity,
                                     (unsigned)nUnknowns);
    return (fmi3Status)fmu_directional(c, "fmi3GetDirectionalDerivative", VRS(unknowns),
                                       nUnknowns, VRS(knowns), nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    INSTANCE("fmi3GetAdjointDerivative", MODE_ANY);
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return (fmi3Status)fmu_error(c, "fmi3GetAdjointDerivative: not provided "
                                    "(providesAdjointDerivatives=false)");
}

/* ------------------------------------------------------------------ not provided */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    INSTANCE("fmi3EnterConfigurationMode", MODE_ANY);
    return (fmi3Status)fmu_error(c, "fmi3EnterConfigurationMode: the FMU has no structural "
                                    "parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    INSTANCE("fmi3ExitConfigurationMode", MODE_ANY);
    return (fmi3Status)fmu_error(c, "fmi3ExitConfigurationMode: the FMU has no structural "
                                    "parameters");
}

#define NO_CLOCKS(fn)                                                                       \
    (nValueReferences == 0 ? fmi3OK                                                         \
                           : (fmi3Status)fmu_error(c, fn ": the FMU has no clocks"))

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    INSTANCE("fmi3GetIntervalDecimal", MODE_ANY);
    (void)valueReferences;
    (void)intervals;
    (void)qualifiers;
    return NO_CLOCKS("fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    INSTANCE("fmi3GetIntervalFraction", MODE_ANY);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return NO_CLOCKS("fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    INSTANCE("fmi3GetShiftDecimal", MODE_ANY);
    (void)valueReferences;
    (void)shifts;
    return NO_CLOCKS("fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance,
                                const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    INSTANCE("fmi3GetShiftFraction", MODE_ANY);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return NO_CLOCKS("fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    INSTANCE("fmi3SetIntervalDecimal", MODE_ANY);
    (void)valueReferences;
    (void)intervals;
    return NO_CLOCKS("fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    INSTANCE("fmi3SetIntervalFraction", MODE_ANY);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return NO_CLOCKS("fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    INSTANCE("fmi3SetShiftDecimal", MODE_ANY);
    (void)valueReferences;
    (void)shifts;
    return NO_CLOCKS("fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance,
                                const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    INSTANCE("fmi3SetShiftFraction", MODE_ANY);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return NO_CLOCKS("fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    INSTANCE("fmi3EvaluateDiscreteStates", MODE_ANY);
    return (fmi3Status)fmu_error(c, "fmi3EvaluateDiscreteStates: the FMU has no clocked "
                                    "partitions");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    INSTANCE("fmi3ActivateModelPartition", MODE_ANY);
    (void)clockReference;
    (void)activationTime;
    return (fmi3Status)fmu_error(c, "fmi3ActivateModelPartition: Scheduled Execution is not "
                                    "supported");
}

/* ------------------------------------------------------------------ model exchange */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    int need, term, nom, val, def;
    double next;
    FMUStatus s;
    INSTANCE("fmi3UpdateDiscreteStates", MODE_EVENT);
    ME_ONLY("fmi3UpdateDiscreteStates");
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return (fmi3Status)fmu_error(c, "fmi3UpdateDiscreteStates: NULL output argument");
    s = fmu_update_discrete(c, "fmi3UpdateDiscreteStates", &need, &term, &nom, &val, &def,
                            &next);
    *discreteStatesNeedUpdate = need != 0;
    *terminateSimulation = term != 0;
    *nominalsOfContinuousStatesChanged = nom != 0;
    *valuesOfContinuousStatesChanged = val != 0;
    *nextEventTimeDefined = def != 0;
    *nextEventTime = next;
    return (fmi3Status)s;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    INSTANCE("fmi3EnterContinuousTimeMode", MODE_EVENT);
    ME_ONLY("fmi3EnterContinuousTimeMode");
    return (fmi3Status)fmu_enter_continuous_mode(c, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    int e = 0, t = 0;
    FMUStatus s;
    INSTANCE("fmi3CompletedIntegratorStep", MODE_CONT);
    ME_ONLY("fmi3CompletedIntegratorStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return (fmi3Status)fmu_error(c, "fmi3CompletedIntegratorStep: NULL output argument");
    s = fmu_completed_step(c, "fmi3CompletedIntegratorStep", &e, &t);
    *enterEventMode = e != 0;
    *terminateSimulation = t != 0;
    return (fmi3Status)s;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    INSTANCE("fmi3SetTime", MODE_EVENT | MODE_CONT);
    ME_ONLY("fmi3SetTime");
    return (fmi3Status)fmu_set_time(c, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    INSTANCE("fmi3SetContinuousStates", MODE_CONT);
    ME_ONLY("fmi3SetContinuousStates");
    return (fmi3Status)fmu_set_states(c, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    INSTANCE("fmi3GetContinuousStateDerivatives", ME_GETTERS);
    ME_ONLY("fmi3GetContinuousStateDerivatives");
    return (fmi3Status)fmu_get_derivatives(c, "fmi3GetContinuousStateDerivatives", derivatives,
                                           nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    INSTANCE("fmi3GetEventIndicators", ME_GETTERS);
    ME_ONLY("fmi3GetEventIndicators");
    return (fmi3Status)fmu_get_event_indicators(c, "fmi3GetEventIndicators", eventIndicators,
                                                nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    INSTANCE("fmi3GetContinuousStates", ME_GETTERS);
    ME_ONLY("fmi3GetContinuousStates");
    return (fmi3Status)fmu_get_states(c, "fmi3GetContinuousStates", continuousStates,
                                      nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    INSTANCE("fmi3GetNominalsOfContinuousStates", ME_GETTERS | MODE_INSTANTIATED);
    ME_ONLY("fmi3GetNominalsOfContinuousStates");
    return (fmi3Status)fmu_get_nominals(c, "fmi3GetNominalsOfContinuousStates", nominals,
                                        nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    INSTANCE("fmi3GetNumberOfEventIndicators", MODE_ANY);
    if (!nEventIndicators)
        return (fmi3Status)fmu_error(c, "fmi3GetNumberOfEventIndicators: NULL argument");
    *nEventIndicators = FMU_NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    INSTANCE("fmi3GetNumberOfContinuousStates", MODE_ANY);
    if (!nContinuousStates)
        return (fmi3Status)fmu_error(c, "fmi3GetNumberOfContinuousStates: NULL argument");
    *nContinuousStates = FMU_NX;
    return fmi3OK;
}

/* ------------------------------------------------------------------ co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    INSTANCE("fmi3EnterStepMode", MODE_ANY);
    return (fmi3Status)fmu_error(c, "fmi3EnterStepMode: the FMU has no event mode in "
                                    "Co-Simulation (hasEventMode=false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    INSTANCE("fmi3GetOutputDerivatives", MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    CS_ONLY("fmi3GetOutputDerivatives");
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    return (fmi3Status)fmu_error(c, "fmi3GetOutputDerivatives: no output derivatives "
                                    "(maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    FMUStatus s;
    INSTANCE("fmi3DoStep", MODE_STEP);
    CS_ONLY("fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)fmu_error(c, "fmi3DoStep: NULL output argument");
    s = fmu_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = c->d.time;
    return (fmi3Status)s;
}
