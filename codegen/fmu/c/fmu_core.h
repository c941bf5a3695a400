/*
 * Shared FMI layer of the UVMS FMUs (hand-written, in the spirit of modelica/Reference-FMUs):
 * the instance, the state machine, value access, FMU state snapshots and their serialisation,
 * logging. fmi2_glue.c and fmi3_glue.c map the FMI 2.0 and 3.0 APIs onto these functions; each
 * model (models/<name>/model.c) implements the model_* hooks declared at the end.
 *
 * Policy (docs/fmu.md):
 *  - a rejected call (NULL or foreign instance, unknown value reference, wrong type, illegal
 *    call sequence, non-finite or out-of-range value, bad step size) returns an error status,
 *    logs why, and leaves the instance unchanged;
 *  - a failure inside the model (a generated kernel reports near-singular matrices or non-finite
 *    values, the loop assembly does not converge) returns an error and moves the instance to the
 *    Error state: only getters, Reset, SetFMUState, Terminate and FreeInstance remain allowed.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "config.h" /* per model: ModelState, ModelScratch, variables.h */

typedef enum {
    FMU_OK = 0,
    FMU_WARNING = 1,
    FMU_DISCARD = 2,
    FMU_ERROR = 3,
    FMU_FATAL = 4
} FMUStatus; /* same numbering as fmi2Status and fmi3Status */

typedef enum { FMU_ME = 0, FMU_CS = 1 } FMUInterface;

/* Modes of the FMI state machines (bit masks; FMI 2 "stepComplete" is MODE_STEP). */
#define MODE_INSTANTIATED 0x01u
#define MODE_INIT 0x02u
#define MODE_STEP 0x04u
#define MODE_EVENT 0x08u
#define MODE_CONT 0x10u
#define MODE_TERMINATED 0x20u
#define MODE_ERROR 0x40u
#define MODE_ANY 0xffu
#define MODE_GETTERS (MODE_INIT | MODE_STEP | MODE_EVENT | MODE_CONT | MODE_TERMINATED | MODE_ERROR)

/* Log categories (LogCategories in the modelDescription). Errors and warnings are always
 * reported; logEvents only when debug logging is on for it. */
#define LOG_EVENTS 0x01u
#define LOG_WARNING 0x02u
#define LOG_ERROR 0x04u
#define LOG_ALL (LOG_EVENTS | LOG_WARNING | LOG_ERROR)

/* Everything that makes up the FMU state (GetFMUState / SetFMUState / serialisation): plain
 * data, copied as a whole. */
typedef struct {
    unsigned mode;
    unsigned long revision;  /* incremented by every change of a value or of the state */
    double time;
    double start_time;
    double stop_time;
    int stop_time_defined;
    double tolerance;
    int tolerance_defined;
    double r[FMU_N_VR];      /* Float64 values by value reference */
    int32_t i[FMU_N_VR];     /* Int32 and enumeration values by value reference */
    ModelState m;            /* model-specific discrete state and caches */
} FMUData;

typedef struct FMUInstance FMUInstance;
typedef void (*FMULogFn)(FMUInstance *c, FMUStatus status, const char *category,
                         const char *message);
typedef void (*FMUAnyFn)(void);

struct FMUInstance {
    uint32_t magic;          /* FMU_INSTANCE_MAGIC while alive */
    int fmi_version;         /* 2 or 3 */
    FMUInterface iface;
    char *name;
    FMULogFn log_fn;         /* version-specific thunk (glue) */
    FMUAnyFn log_cb;         /* the importer's logger, cast back by the glue */
    void *env;               /* componentEnvironment / instanceEnvironment */
    int logging_on;
    unsigned categories;     /* enabled debug categories */
    FMUData d;
    ModelScratch s;          /* kernel work vectors: scratch, not part of the state */
};

#define FMU_INSTANCE_MAGIC 0x55564d53u /* "UVMS" */
#define FMU_STATE_FORMAT_VERSION 1u

/* ------------------------------------------------------------------ core (fmu_core.c) */

FMUInstance *fmu_instantiate(int fmi_version, FMUInterface iface, const char *name,
                             const char *token, int logging_on, FMULogFn log_fn,
                             FMUAnyFn log_cb, void *env);
void fmu_free(FMUInstance *c);
/* 1 if c is a live instance in one of `modes` (logs and returns 0 otherwise). */
int fmu_allowed(FMUInstance *c, const char *fn, unsigned modes);
int fmu_is_instance(const FMUInstance *c);
const char *fmu_mode_name(unsigned mode);
void fmu_log(FMUInstance *c, FMUStatus status, unsigned category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
FMUStatus fmu_error(FMUInstance *c, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* A model failure: log, move to the Error state, return FMU_ERROR. */
FMUStatus fmu_fail(FMUInstance *c, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
FMUStatus fmu_set_debug_logging(FMUInstance *c, int on, size_t n, const char *const cats[]);

FMUStatus fmu_reset(FMUInstance *c);
FMUStatus fmu_setup_experiment(FMUInstance *c, int tol_defined, double tol, double start,
                               int stop_defined, double stop);
FMUStatus fmu_enter_initialization(FMUInstance *c);
FMUStatus fmu_exit_initialization(FMUInstance *c);
FMUStatus fmu_terminate(FMUInstance *c);

/* Typed access. `types` is a mask of (1 << FMUVarType) the calling API may address. */
FMUStatus fmu_get_real(FMUInstance *c, const char *fn, const unsigned *vr, size_t n,
                       double *value);
FMUStatus fmu_set_real(FMUInstance *c, const char *fn, const unsigned *vr, size_t n,
                       const double *value);
FMUStatus fmu_get_int(FMUInstance *c, const char *fn, unsigned types, const unsigned *vr,
                      size_t n, int64_t *value);
FMUStatus fmu_set_int(FMUInstance *c, const char *fn, unsigned types, const unsigned *vr,
                      size_t n, const int64_t *value);
/* Unsupported variable types (strings, booleans, binaries, other widths): only n = 0 is OK. */
FMUStatus fmu_no_such_type(FMUInstance *c, const char *fn, const unsigned *vr, size_t n);

/* Co-simulation */
FMUStatus fmu_do_step(FMUInstance *c, const char *fn, double t, double h);

/* Model exchange */
FMUStatus fmu_set_time(FMUInstance *c, double t);
FMUStatus fmu_set_states(FMUInstance *c, const double *x, size_t nx);
FMUStatus fmu_get_states(FMUInstance *c, const char *fn, double *x, size_t nx);
FMUStatus fmu_get_derivatives(FMUInstance *c, const char *fn, double *dx, size_t nx);
FMUStatus fmu_get_nominals(FMUInstance *c, const char *fn, double *x, size_t nx);
FMUStatus fmu_get_event_indicators(FMUInstance *c, const char *fn, double *z, size_t nz);
FMUStatus fmu_enter_event_mode(FMUInstance *c, const char *fn);
FMUStatus fmu_enter_continuous_mode(FMUInstance *c, const char *fn);
FMUStatus fmu_completed_step(FMUInstance *c, const char *fn, int *enter_event, int *terminate);
FMUStatus fmu_update_discrete(FMUInstance *c, const char *fn, int *need_update, int *terminate,
                              int *nominals_changed, int *values_changed, int *next_defined,
                              double *next_time);

/* Partial derivatives: sensitivity = d(unknowns)/d(knowns) . seed */
FMUStatus fmu_directional(FMUInstance *c, const char *fn, const unsigned *unknowns, size_t nu,
                          const unsigned *knowns, size_t nk, const double *seed, double *sens);

/* FMU state */
FMUStatus fmu_get_state(FMUInstance *c, const char *fn, void **state);
FMUStatus fmu_set_state(FMUInstance *c, const char *fn, const void *state);
FMUStatus fmu_free_state(FMUInstance *c, const char *fn, void **state);
size_t fmu_serialized_size(void);
FMUStatus fmu_serialize(FMUInstance *c, const char *fn, const void *state, unsigned char *buf,
                        size_t size);
FMUStatus fmu_deserialize(FMUInstance *c, const char *fn, const unsigned char *buf, size_t size,
                          void **state);

/* Helpers for the models */
int fmu_lu_solve(int n, double *A, double *b); /* A (row-major n x n) overwritten; 0 if singular */
int fmu_near(double a, double b, double scale); /* |a - b| <= 1e-9 * scale */
const FMUVariable *fmu_var(const FMUInstance *c, unsigned vr); /* NULL if unknown */

/* ------------------------------------------------------------------ model hooks (model.c) */

/* Start values are in c->d.r / c->d.i; initialise the model state. */
void model_reset(FMUInstance *c);
/* Make the calculated values among vr[0..n) current (lazy evaluation). */
FMUStatus model_update(FMUInstance *c, const unsigned *vr, size_t n);
/* Initialization Mode ends (c->d.time = start time). */
FMUStatus model_exit_initialization(FMUInstance *c);
/* Co-simulation: advance from c->d.time by h > 0 (the core has checked h and the time). */
FMUStatus model_do_step(FMUInstance *c, double h);
/* Model exchange: the integrator completed a step; request an event? */
FMUStatus model_completed_step(FMUInstance *c, int *enter_event);
/* Model exchange: event iteration at c->d.time. */
FMUStatus model_event_update(FMUInstance *c, int *values_changed, int *next_defined,
                             double *next_time);
/* Partial derivatives of value references: sens[i] = sum_j d unknown_i / d known_j seed_j. */
FMUStatus model_directional(FMUInstance *c, const unsigned *unknowns, size_t nu,
                            const unsigned *knowns, size_t nk, const double *seed,
                            double *sens);

#endif /* FMU_CORE_H */
