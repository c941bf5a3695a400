/*
 * Shared FMI layer of the UVMS FMUs: instance, state machine, typed value access, FMU state,
 * serialisation, logging (see fmu_core.h for the policy). Hand-written; C99, libc and libm only.
 */
#define FMU_DEFINE_TABLES
#include "fmu_core.h"

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SNAPSHOT_MAGIC 0x50414e5353564d55ull /* "UMVSSNAP" little-endian: live snapshot */
#define SERIAL_MAGIC "UVMSFMUS"
#define SERIAL_TOKEN_BYTES 40
#define SERIAL_HEADER_BYTES (8 + 4 + 4 + 8 + SERIAL_TOKEN_BYTES + 8)

typedef struct {
    uint64_t magic;
    FMUData d;
} FMUSnapshot;

/* ------------------------------------------------------------------ logging */

static const char *category_name(unsigned category)
{
    switch (category) {
    case LOG_EVENTS: return "logEvents";
    case LOG_WARNING: return "logStatusWarning";
    default: return "logStatusError";
    }
}

static void vlog(FMUInstance *c, FMUStatus status, unsigned category, const char *fmt,
                 va_list ap)
{
    char buf[1024];
    if (!c || !c->log_fn) return;
    if (category == LOG_EVENTS && !(c->logging_on && (c->categories & LOG_EVENTS))) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    c->log_fn(c, status, category_name(category), buf);
}

void fmu_log(FMUInstance *c, FMUStatus status, unsigned category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, category, fmt, ap);
    va_end(ap);
}

FMUStatus fmu_error(FMUInstance *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(c, FMU_ERROR, LOG_ERROR, fmt, ap);
    va_end(ap);
    return FMU_ERROR;
}

FMUStatus fmu_fail(FMUInstance *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(c, FMU_ERROR, LOG_ERROR, fmt, ap);
    va_end(ap);
    if (c) c->d.mode = MODE_ERROR;
    return FMU_ERROR;
}

FMUStatus fmu_set_debug_logging(FMUInstance *c, int on, size_t n, const char *const cats[])
{
    unsigned mask = 0;
    size_t i;
    if (n > 0 && !cats) return fmu_error(c, "SetDebugLogging: categories is NULL");
    for (i = 0; i < n; ++i) {
        if (!cats[i]) return fmu_error(c, "SetDebugLogging: category %u is NULL", (unsigned)i);
        if (strcmp(cats[i], "logEvents") == 0) mask |= LOG_EVENTS;
        else if (strcmp(cats[i], "logStatusWarning") == 0) mask |= LOG_WARNING;
        else if (strcmp(cats[i], "logStatusError") == 0) mask |= LOG_ERROR;
        else return fmu_error(c, "SetDebugLogging: unknown log category \"%s\"", cats[i]);
    }
    c->logging_on = on != 0;
    c->categories = on ? (n == 0 ? LOG_ALL : mask) : 0;
    return FMU_OK;
}

/* ------------------------------------------------------------------ instance */

const char *fmu_mode_name(unsigned mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INIT: return "Initialization Mode";
    case MODE_STEP: return "Step Mode";
    case MODE_EVENT: return "Event Mode";
    case MODE_CONT: return "Continuous-Time Mode";
    case MODE_TERMINATED: return "Terminated";
    case MODE_ERROR: return "Error";
    default: return "an unknown mode";
    }
}

int fmu_is_instance(const FMUInstance *c)
{
    return c != NULL && c->magic == FMU_INSTANCE_MAGIC;
}

int fmu_allowed(FMUInstance *c, const char *fn, unsigned modes)
{
    if (!fmu_is_instance(c)) return 0; /* nothing to log through */
    if (!(c->d.mode & modes)) {
        fmu_error(c, "%s: illegal call sequence: not allowed in %s", fn,
                  fmu_mode_name(c->d.mode));
        return 0;
    }
    return 1;
}

static void apply_start_values(FMUInstance *c)
{
    unsigned vr;
    for (vr = 0; vr < FMU_N_VR; ++vr) {
        const FMUVariable *v = &fmu_variables[vr];
        if (v->type == FMU_TYPE_REAL) c->d.r[vr] = v->start;
        else c->d.i[vr] = (int32_t)v->start;
    }
}

FMUInstance *fmu_instantiate(int fmi_version, FMUInterface iface, const char *name,
                             const char *token, int logging_on, FMULogFn log_fn,
                             FMUAnyFn log_cb, void *env)
{
    FMUInstance *c = (FMUInstance *)calloc(1, sizeof(FMUInstance));
    size_t len;
    if (!c) return NULL;
    c->fmi_version = fmi_version;
    c->iface = iface;
    c->log_fn = log_fn;
    c->log_cb = log_cb;
    c->env = env;
    c->logging_on = logging_on != 0;
    c->categories = logging_on ? LOG_ALL : 0;
    len = name ? strlen(name) : 0;
    c->name = (char *)calloc(len + 1, 1);
    if (!c->name) {
        free(c);
        return NULL;
    }
    if (name) memcpy(c->name, name, len);
    if (len == 0) {
        fmu_error(c, "Instantiate: the instance name must be a non-empty string");
        goto fail;
    }
    if (!token || strcmp(token, FMU_INSTANTIATION_TOKEN) != 0) {
        fmu_error(c, "Instantiate: %s \"%s\" does not match this binary of %s (%s)",
                  fmi_version == 2 ? "GUID" : "instantiationToken", token ? token : "(null)",
                  MODEL_IDENTIFIER, FMU_INSTANTIATION_TOKEN);
        goto fail;
    }
    c->magic = FMU_INSTANCE_MAGIC;
    fmu_reset(c);
    return c;
fail:
    free(c->name);
    free(c);
    return NULL;
}

void fmu_free(FMUInstance *c)
{
    if (!fmu_is_instance(c)) return;
    c->magic = 0;
    free(c->name);
    free(c);
}

FMUStatus fmu_reset(FMUInstance *c)
{
    memset(&c->d, 0, sizeof c->d);
    c->d.mode = MODE_INSTANTIATED;
    c->d.revision = 1;
    apply_start_values(c);
    model_reset(c);
    return FMU_OK;
}

FMUStatus fmu_setup_experiment(FMUInstance *c, int tol_defined, double tol, double start,
                               int stop_defined, double stop)
{
    if (!isfinite(start)) return fmu_error(c, "start time must be finite, got %g", start);
    if (stop_defined && !(stop >= start))
        return fmu_error(c, "stop time %g is before the start time %g", stop, start);
    if (tol_defined && !(tol > 0.0 && isfinite(tol)))
        return fmu_error(c, "tolerance must be positive and finite, got %g", tol);
    c->d.tolerance_defined = tol_defined != 0;
    c->d.tolerance = tol;
    c->d.start_time = start;
    c->d.stop_time_defined = stop_defined != 0;
    c->d.stop_time = stop;
    c->d.time = start;
    return FMU_OK;
}

FMUStatus fmu_enter_initialization(FMUInstance *c)
{
    c->d.mode = MODE_INIT;
    c->d.time = c->d.start_time;
    c->d.revision++;
    return FMU_OK;
}

FMUStatus fmu_exit_initialization(FMUInstance *c)
{
    FMUStatus s = model_exit_initialization(c);
    if (s > FMU_WARNING) {
        c->d.mode = MODE_ERROR;
        return s;
    }
    c->d.mode = c->iface == FMU_CS ? MODE_STEP : MODE_EVENT;
    return s;
}

FMUStatus fmu_terminate(FMUInstance *c)
{
    c->d.mode = MODE_TERMINATED;
    return FMU_OK;
}

/* ------------------------------------------------------------------ values */

const FMUVariable *fmu_var(const FMUInstance *c, unsigned vr)
{
    if (vr >= FMU_N_VR) return NULL;
    if (fmu_variables[vr].kind == FMU_KIND_INDEPENDENT && c->fmi_version < 3) return NULL;
    return &fmu_variables[vr];
}

static unsigned settable_modes(FMUVarKind kind)
{
    switch (kind) {
    case FMU_KIND_FIXED: return MODE_INSTANTIATED | MODE_INIT;
    case FMU_KIND_TUNABLE: return MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_STEP;
    case FMU_KIND_INPUT:
        return MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONT | MODE_STEP;
    case FMU_KIND_EXACT: return MODE_INSTANTIATED | MODE_INIT;
    case FMU_KIND_APPROX: return MODE_INSTANTIATED;
    default: return 0u;
    }
}

static const char *type_name(const FMUInstance *c, FMUVarType t)
{
    if (c->fmi_version == 2) return t == FMU_TYPE_REAL ? "Real" : "Integer";
    switch (t) {
    case FMU_TYPE_REAL: return "Float64";
    case FMU_TYPE_INT32: return "Int32";
    default: return "Enumeration (Int64)";
    }
}

/* Check that every vr exists, has one of `types`, and (for setters) may be set now. */
static FMUStatus check_refs(FMUInstance *c, const char *fn, unsigned types, const unsigned *vr,
                            size_t n, const void *values, int setting)
{
    size_t i;
    if (n > 0 && (!vr || !values))
        return fmu_error(c, "%s: NULL array for %u value references", fn, (unsigned)n);
    for (i = 0; i < n; ++i) {
        const FMUVariable *v = fmu_var(c, vr[i]);
        if (!v) return fmu_error(c, "%s: unknown value reference %u", fn, vr[i]);
        if (!(types & (1u << v->type)))
            return fmu_error(c, "%s: %s (value reference %u) is a %s variable", fn, v->name,
                             vr[i], type_name(c, v->type));
        if (setting && !(settable_modes(v->kind) & c->d.mode))
            return fmu_error(c, "%s: %s (value reference %u) cannot be set in %s", fn,
                             v->name, vr[i], fmu_mode_name(c->d.mode));
    }
    return FMU_OK;
}

static FMUStatus check_value(FMUInstance *c, const char *fn, const FMUVariable *v, double x)
{
    if (!isfinite(x)) return fmu_error(c, "%s: %s: value %g is not finite", fn, v->name, x);
    if (x < v->lo || x > v->hi || (v->positive && !(x > 0.0)))
        return fmu_error(c, "%s: %s = %.17g is outside its range [%g, %g]%s", fn, v->name, x,
                         v->lo, v->hi, v->positive ? " (must be > 0)" : "");
    return FMU_OK;
}

FMUStatus fmu_get_real(FMUInstance *c, const char *fn, const unsigned *vr, size_t n,
                       double *value)
{
    size_t i;
    FMUStatus s = check_refs(c, fn, 1u << FMU_TYPE_REAL, vr, n, value, 0);
    if (s != FMU_OK) return s;
    if (n == 0) return FMU_OK;
    if (c->d.mode != MODE_ERROR && c->d.mode != MODE_TERMINATED) {
        s = model_update(c, vr, n);
        if (s > FMU_WARNING) return s;
    }
    for (i = 0; i < n; ++i)
        value[i] = fmu_variables[vr[i]].kind == FMU_KIND_INDEPENDENT ? c->d.time : c->d.r[vr[i]];
    return s;
}

FMUStatus fmu_set_real(FMUInstance *c, const char *fn, const unsigned *vr, size_t n,
                       const double *value)
{
    size_t i;
    FMUStatus s = check_refs(c, fn, 1u << FMU_TYPE_REAL, vr, n, value, 1);
    if (s != FMU_OK) return s;
    for (i = 0; i < n; ++i) {
        s = check_value(c, fn, &fmu_variables[vr[i]], value[i]);
        if (s != FMU_OK) return s;
    }
    for (i = 0; i < n; ++i) c->d.r[vr[i]] = value[i];
    if (n > 0) c->d.revision++;
    return FMU_OK;
}

FMUStatus fmu_get_int(FMUInstance *c, const char *fn, unsigned types, const unsigned *vr,
                      size_t n, int64_t *value)
{
    size_t i;
    FMUStatus s = check_refs(c, fn, types, vr, n, value, 0);
    if (s != FMU_OK) return s;
    for (i = 0; i < n; ++i) value[i] = c->d.i[vr[i]];
    return FMU_OK;
}

FMUStatus fmu_set_int(FMUInstance *c, const char *fn, unsigned types, const unsigned *vr,
                      size_t n, const int64_t *value)
{
    size_t i;
    FMUStatus s = check_refs(c, fn, types, vr, n, value, 1);
    if (s != FMU_OK) return s;
    for (i = 0; i < n; ++i) {
        const FMUVariable *v = &fmu_variables[vr[i]];
        if ((double)value[i] < v->lo || (double)value[i] > v->hi)
            return fmu_error(c, "%s: %s = %lld is outside its range [%g, %g]", fn, v->name,
                             (long long)value[i], v->lo, v->hi);
    }
    for (i = 0; i < n; ++i) c->d.i[vr[i]] = (int32_t)value[i];
    if (n > 0) c->d.revision++;
    return FMU_OK;
}

FMUStatus fmu_no_such_type(FMUInstance *c, const char *fn, const unsigned *vr, size_t n)
{
    if (n == 0) return FMU_OK;
    if (!vr) return fmu_error(c, "%s: NULL value references", fn);
    if (!fmu_var(c, vr[0])) return fmu_error(c, "%s: unknown value reference %u", fn, vr[0]);
    return fmu_error(c, "%s: %s (value reference %u) is a %s variable", fn,
                     fmu_variables[vr[0]].name, vr[0],
                     type_name(c, fmu_variables[vr[0]].type));
}

/* ------------------------------------------------------------------ co-simulation */

int fmu_near(double a, double b, double scale)
{
    return fabs(a - b) <= 1e-9 * scale;
}

FMUStatus fmu_do_step(FMUInstance *c, const char *fn, double t, double h)
{
    double scale;
    if (!isfinite(t) || !isfinite(h))
        return fmu_error(c, "%s: currentCommunicationPoint %g and communicationStepSize %g "
                            "must be finite", fn, t, h);
    if (!(h > 0.0))
        return fmu_error(c, "%s: communicationStepSize must be > 0, got %g", fn, h);
    scale = fabs(t) > 1.0 ? fabs(t) : 1.0;
    if (!fmu_near(t, c->d.time, scale))
        return fmu_error(c, "%s: currentCommunicationPoint %.17g does not match the FMU's "
                            "time %.17g", fn, t, c->d.time);
    if (c->d.stop_time_defined && t + h > c->d.stop_time + 1e-9 * scale)
        return fmu_error(c, "%s: step to %.17g goes beyond the stop time %.17g", fn, t + h,
                         c->d.stop_time);
    return model_do_step(c, h);
}

/* ------------------------------------------------------------------ model exchange */

FMUStatus fmu_set_time(FMUInstance *c, double t)
{
    if (!isfinite(t)) return fmu_error(c, "SetTime: time %g is not finite", t);
    c->d.time = t;
    return FMU_OK;
}

static FMUStatus check_nx(FMUInstance *c, const char *fn, const void *x, size_t nx, size_t want)
{
    if (nx != want)
        return fmu_error(c, "%s: the FMU has %u continuous states, called with %u", fn,
                         (unsigned)want, (unsigned)nx);
    if (nx > 0 && !x) return fmu_error(c, "%s: NULL array", fn);
    return FMU_OK;
}

FMUStatus fmu_set_states(FMUInstance *c, const double *x, size_t nx)
{
    size_t i;
    FMUStatus s = check_nx(c, "SetContinuousStates", x, nx, FMU_NX);
    if (s != FMU_OK) return s;
    for (i = 0; i < nx; ++i)
        if (!isfinite(x[i]))
            return fmu_error(c, "SetContinuousStates: %s = %g is not finite",
                             fmu_variables[fmu_state_vr[i]].name, x[i]);
    for (i = 0; i < nx; ++i) c->d.r[fmu_state_vr[i]] = x[i];
    c->d.revision++;
    return FMU_OK;
}

FMUStatus fmu_get_states(FMUInstance *c, const char *fn, double *x, size_t nx)
{
    size_t i;
    FMUStatus s = check_nx(c, fn, x, nx, FMU_NX);
    if (s != FMU_OK) return s;
    if (nx > 0 && c->d.mode == MODE_INIT) {
        s = model_update(c, fmu_state_vr, nx);
        if (s > FMU_WARNING) return s;
    }
    for (i = 0; i < nx; ++i) x[i] = c->d.r[fmu_state_vr[i]];
    return FMU_OK;
}

FMUStatus fmu_get_derivatives(FMUInstance *c, const char *fn, double *dx, size_t nx)
{
    size_t i;
    FMUStatus s = check_nx(c, fn, dx, nx, FMU_NX);
    if (s != FMU_OK) return s;
    if (nx == 0) return FMU_OK;
    s = model_update(c, fmu_derivative_vr, nx);
    if (s > FMU_WARNING) return s;
    for (i = 0; i < nx; ++i) dx[i] = c->d.r[fmu_derivative_vr[i]];
    return s;
}

FMUStatus fmu_get_nominals(FMUInstance *c, const char *fn, double *x, size_t nx)
{
    size_t i;
    FMUStatus s = check_nx(c, fn, x, nx, FMU_NX);
    if (s != FMU_OK) return s;
    for (i = 0; i < nx; ++i) x[i] = 1.0;
    return FMU_OK;
}

FMUStatus fmu_get_event_indicators(FMUInstance *c, const char *fn, double *z, size_t nz)
{
    (void)z;
    if (nz != 0)
        return fmu_error(c, "%s: the FMU has no event indicators, called with %u", fn,
                         (unsigned)nz);
    return FMU_OK;
}

FMUStatus fmu_enter_event_mode(FMUInstance *c, const char *fn)
{
    (void)fn;
    c->d.mode = MODE_EVENT;
    return FMU_OK;
}

FMUStatus fmu_enter_continuous_mode(FMUInstance *c, const char *fn)
{
    (void)fn;
    c->d.mode = MODE_CONT;
    return FMU_OK;
}

FMUStatus fmu_completed_step(FMUInstance *c, const char *fn, int *enter_event, int *terminate)
{
    int e = 0;
    FMUStatus s;
    if (!enter_event || !terminate) return fmu_error(c, "%s: NULL output argument", fn);
    s = model_completed_step(c, &e);
    *enter_event = e;
    *terminate = 0;
    return s;
}

FMUStatus fmu_update_discrete(FMUInstance *c, const char *fn, int *need_update, int *terminate,
                              int *nominals_changed, int *values_changed, int *next_defined,
                              double *next_time)
{
    int changed = 0, defined = 0;
    double next = 0.0;
    FMUStatus s;
    if (!need_update || !terminate || !nominals_changed || !values_changed || !next_defined ||
        !next_time)
        return fmu_error(c, "%s: NULL output argument", fn);
    s = model_event_update(c, &changed, &defined, &next);
    *need_update = 0;
    *terminate = 0;
    *nominals_changed = 0;
    *values_changed = changed;
    *next_defined = defined;
    *next_time = defined ? next : 0.0;
    return s;
}

/* ------------------------------------------------------------------ partial derivatives */

FMUStatus fmu_directional(FMUInstance *c, const char *fn, const unsigned *unknowns, size_t nu,
                          const unsigned *knowns, size_t nk, const double *seed, double *sens)
{
    size_t i;
    if ((nu > 0 && (!unknowns || !sens)) || (nk > 0 && (!knowns || !seed)))
        return fmu_error(c, "%s: NULL array", fn);
    for (i = 0; i < nu; ++i) {
        const FMUVariable *v = fmu_var(c, unknowns[i]);
        if (!v || v->type != FMU_TYPE_REAL)
            return fmu_error(c, "%s: unknown %u is not a Float64 variable of the FMU", fn,
                             unknowns[i]);
    }
    for (i = 0; i < nk; ++i) {
        const FMUVariable *v = fmu_var(c, knowns[i]);
        if (!v || v->type != FMU_TYPE_REAL)
            return fmu_error(c, "%s: known %u is not a Float64 variable of the FMU", fn,
                             knowns[i]);
        if (!isfinite(seed[i]))
            return fmu_error(c, "%s: seed %u (%s) is not finite", fn, (unsigned)i, v->name);
    }
    if (nu == 0) return FMU_OK;
    return model_directional(c, unknowns, nu, knowns, nk, seed, sens);
}

/* ------------------------------------------------------------------ FMU state */

static FMUSnapshot *as_snapshot(FMUInstance *c, const char *fn, const void *state)
{
    FMUSnapshot *s = (FMUSnapshot *)state;
    if (!s) {
        fmu_error(c, "%s: FMU state is NULL", fn);
        return NULL;
    }
    if (s->magic != SNAPSHOT_MAGIC) {
        fmu_error(c, "%s: %p is not an FMU state of %s (freed or foreign)", fn, state,
                  MODEL_IDENTIFIER);
        return NULL;
    }
    return s;
}

FMUStatus fmu_get_state(FMUInstance *c, const char *fn, void **state)
{
    FMUSnapshot *s;
    if (!state) return fmu_error(c, "%s: FMUState pointer is NULL", fn);
    if (*state) {
        s = as_snapshot(c, fn, *state);
        if (!s) return FMU_ERROR;
    } else {
        s = (FMUSnapshot *)calloc(1, sizeof(FMUSnapshot));
        if (!s) return fmu_error(c, "%s: out of memory", fn);
        s->magic = SNAPSHOT_MAGIC;
        *state = s;
    }
    memcpy(&s->d, &c->d, sizeof c->d);
    return FMU_OK;
}

FMUStatus fmu_set_state(FMUInstance *c, const char *fn, const void *state)
{
    unsigned mode = c->d.mode;
    const FMUSnapshot *s = as_snapshot(c, fn, state);
    if (!s) return FMU_ERROR;
    memcpy(&c->d, &s->d, sizeof c->d);
    /* Keep the mode the importer has put the instance in, except when it is starting over
     * (Instantiated, Terminated, Error): then the snapshot's mode comes back with it. */
    if (!(mode & (MODE_INSTANTIATED | MODE_TERMINATED | MODE_ERROR))) c->d.mode = mode;
    return FMU_OK;
}

FMUStatus fmu_free_state(FMUInstance *c, const char *fn, void **state)
{
    FMUSnapshot *s;
    if (!state) return fmu_error(c, "%s: FMUState pointer is NULL", fn);
    if (!*state) return FMU_OK;
    s = as_snapshot(c, fn, *state);
    if (!s) return FMU_ERROR;
    s->magic = 0;
    free(s);
    *state = NULL;
    return FMU_OK;
}

size_t fmu_serialized_size(void)
{
    return SERIAL_HEADER_BYTES + sizeof(FMUData);
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    size_t i;
    for (i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

/* Layout (native byte order; docs/fmu.md): "UVMSFMUS", u32 format version, u32 FMI version,
 * u64 payload size, char[40] instantiation token, u64 FNV-1a of the payload, payload. */
FMUStatus fmu_serialize(FMUInstance *c, const char *fn, const void *state, unsigned char *buf,
                        size_t size)
{
    const FMUSnapshot *s = as_snapshot(c, fn, state);
    uint32_t u32;
    uint64_t u64;
    char token[SERIAL_TOKEN_BYTES];
    unsigned char *p = buf;
    if (!s) return FMU_ERROR;
    if (!buf) return fmu_error(c, "%s: buffer is NULL", fn);
    if (size != fmu_serialized_size())
        return fmu_error(c, "%s: buffer of %u bytes, the serialized state has %u", fn,
                         (unsigned)size, (unsigned)fmu_serialized_size());
    memcpy(p, SERIAL_MAGIC, 8);
    p += 8;
    u32 = FMU_STATE_FORMAT_VERSION;
    memcpy(p, &u32, 4);
    p += 4;
    u32 = (uint32_t)c->fmi_version;
    memcpy(p, &u32, 4);
    p += 4;
    u64 = (uint64_t)sizeof(FMUData);
    memcpy(p, &u64, 8);
    p += 8;
    memset(token, 0, sizeof token);
    strncpy(token, FMU_INSTANTIATION_TOKEN, sizeof token - 1);
    memcpy(p, token, sizeof token);
    p += sizeof token;
    u64 = fnv1a((const unsigned char *)&s->d, sizeof s->d);
    memcpy(p, &u64, 8);
    p += 8;
    memcpy(p, &s->d, sizeof s->d);
    return FMU_OK;
}

FMUStatus fmu_deserialize(FMUInstance *c, const char *fn, const unsigned char *buf, size_t size,
                          void **state)
{
    uint32_t version, fmi;
    uint64_t payload, sum;
    char token[SERIAL_TOKEN_BYTES + 1];
    const unsigned char *p = buf;
    FMUSnapshot *s;
    unsigned mode;
    if (!buf || !state) return fmu_error(c, "%s: NULL argument", fn);
    if (size < SERIAL_HEADER_BYTES)
        return fmu_error(c, "%s: %u bytes are too few for a serialized state of %s", fn,
                         (unsigned)size, MODEL_IDENTIFIER);
    if (memcmp(p, SERIAL_MAGIC, 8) != 0)
        return fmu_error(c, "%s: not a serialized state of a UVMS FMU (bad magic)", fn);
    p += 8;
    memcpy(&version, p, 4);
    p += 4;
    if (version != FMU_STATE_FORMAT_VERSION)
        return fmu_error(c, "%s: serialized state format version %u; this FMU reads version %u",
                         fn, version, FMU_STATE_FORMAT_VERSION);
    memcpy(&fmi, p, 4);
    p += 4;
    if ((int)fmi != c->fmi_version)
        return fmu_error(c, "%s: state of an FMI %u instance, this is FMI %d", fn, fmi,
                         c->fmi_version);
    memcpy(&payload, p, 8);
    p += 8;
    memcpy(token, p, SERIAL_TOKEN_BYTES);
    token[SERIAL_TOKEN_BYTES] = '\0';
    p += SERIAL_TOKEN_BYTES;
    if (strcmp(token, FMU_INSTANTIATION_TOKEN) != 0)
        return fmu_error(c, "%s: state of another FMU build (token %s, this is %s)", fn, token,
                         FMU_INSTANTIATION_TOKEN);
    if (payload != (uint64_t)sizeof(FMUData) || size != fmu_serialized_size())
        return fmu_error(c, "%s: size mismatch: %u bytes with a payload of %u, expected %u "
                            "with %u", fn, (unsigned)size, (unsigned)payload,
                         (unsigned)fmu_serialized_size(), (unsigned)sizeof(FMUData));
    memcpy(&sum, p, 8);
    p += 8;
    if (fnv1a(p, sizeof(FMUData)) != sum)
        return fmu_error(c, "%s: checksum mismatch: the serialized state is corrupted", fn);
    /* Every check before the copy: a rejected call leaves an existing state untouched. */
    memcpy(&mode, p + offsetof(FMUData, mode), sizeof mode);
    if (mode & ~MODE_ANY || mode == 0)
        return fmu_error(c, "%s: serialized state has an invalid mode", fn);
    if (*state) {
        s = as_snapshot(c, fn, *state);
        if (!s) return FMU_ERROR;
    } else {
        s = (FMUSnapshot *)calloc(1, sizeof(FMUSnapshot));
        if (!s) return fmu_error(c, "%s: out of memory", fn);
        s->magic = SNAPSHOT_MAGIC;
    }
    memcpy(&s->d, p, sizeof(FMUData));
    *state = s;
    return FMU_OK;
}

/* ------------------------------------------------------------------ numerics */

int fmu_lu_solve(int n, double *A, double *b)
{
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(A[k * n + k]);
        for (i = k + 1; i < n; ++i)
            if (fabs(A[i * n + k]) > best) {
                best = fabs(A[i * n + k]);
                p = i;
            }
        if (!(best > 0.0) || !isfinite(best)) return 0;
        if (p != k) {
            double t;
            for (j = 0; j < n; ++j) {
                t = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = t;
            }
            t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
        for (i = k + 1; i < n; ++i) {
            double f = A[i * n + k] / A[k * n + k];
            if (f == 0.0) continue;
            for (j = k + 1; j < n; ++j) A[i * n + j] -= f * A[k * n + j];
            b[i] -= f * b[k];
        }
    }
    for (i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (j = i + 1; j < n; ++j) s -= A[i * n + j] * b[j];
        b[i] = s / A[i * n + i];
    }
    return 1;
}
