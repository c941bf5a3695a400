/*
 * Shared FMI layer of the UVMS FMUs: types shared by the variable table (variables.h, rendered
 * by codegen.fmu.build from codegen.fmu.spec) and the core (fmu_core.h). Hand-written; no
 * dependency on the FMI headers, so the model parts stay independent of the FMI version.
 */
#ifndef FMU_TYPES_H
#define FMU_TYPES_H

/* Variable types as seen through the FMI API: FMI 2 Real / Integer / Integer (enumeration),
 * FMI 3 Float64 / Int32 / Int64 (enumeration). */
typedef enum {
    FMU_TYPE_REAL = 0,
    FMU_TYPE_INT32 = 1,
    FMU_TYPE_ENUM = 2
} FMUVarType;

/* What may be set when (fmu_core.c, fmu_settable_modes): causality, variability and initial
 * of the modelDescription reduced to the FMI setter rules. */
typedef enum {
    FMU_KIND_INDEPENDENT = 0, /* time: never set through the setters */
    FMU_KIND_FIXED,           /* parameter, fixed: Instantiated and Initialization Mode */
    FMU_KIND_TUNABLE,         /* parameter, tunable: also in Event and Step Mode */
    FMU_KIND_INPUT,           /* input: any mode but Terminated */
    FMU_KIND_EXACT,           /* state with initial="exact": Instantiated and Initialization */
    FMU_KIND_APPROX,          /* initial="approx": Instantiated only (an iteration guess) */
    FMU_KIND_CALCULATED       /* computed by the FMU: never */
} FMUVarKind;

typedef struct {
    const char *name;
    FMUVarType type;
    FMUVarKind kind;
    double start;    /* start value (0 when none) */
    double lo, hi;   /* admissible range, inclusive (-INFINITY / INFINITY: none) */
    int positive;    /* values <= 0 rejected as well */
} FMUVariable;

#endif /* FMU_TYPES_H */
