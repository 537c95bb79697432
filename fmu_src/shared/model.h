/*
 * The interface between the shared FMI 2.0 layer (fmi2_layer.c) and one model (model.c).
 *
 * A model never sees the FMI API. It works on a ModelData record: the typed variable arrays
 * (indexed by the R_ / I_ / B_ constants of the generated variables.h), a work area for its
 * internal state, and the current time. ModelData holds no pointers, so the layer can copy,
 * serialize and restore it field by field.
 *
 * variables.h and variables.c are generated from the model's variables.toml by the Python
 * package cosim.fmu; they are never edited by hand.
 */
#ifndef COSIM_MODEL_H
#define COSIM_MODEL_H

#include <math.h>

#include "variables.h"

#define COSIM_ALLOC(n) ((n) > 0 ? (n) : 1)

typedef enum {
    MODEL_OK = 0,
    MODEL_WARNING = 1,
    MODEL_DISCARD = 2,
    MODEL_ERROR = 3
} ModelStatus;

typedef enum { VT_REAL = 0, VT_INTEGER = 1, VT_BOOLEAN = 2 } VarType;

typedef enum { CA_PARAMETER = 0, CA_INPUT = 1, CA_OUTPUT = 2, CA_LOCAL = 3 } VarCausality;

typedef enum { VA_FIXED = 0, VA_TUNABLE = 1, VA_DISCRETE = 2, VA_CONTINUOUS = 3 } VarVariability;

/* One row of the generated variable table. */
typedef struct {
    const char *name;
    unsigned int vr;
    int type;        /* VarType */
    int index;       /* index into the typed array of ModelData */
    int causality;   /* VarCausality */
    int variability; /* VarVariability */
    int has_start;
    double start;    /* start value (Integer/Boolean stored as double) */
    int saturate;    /* clamp into [min, max] on set, warning once */
    double min;
    double max;
} VarInfo;

/* Everything a model computes with. Pointer-free. */
typedef struct {
    double time;
    double r[COSIM_ALLOC(N_REAL)];
    int i[COSIM_ALLOC(N_INTEGER)];
    int b[COSIM_ALLOC(N_BOOLEAN)];
    double w[COSIM_ALLOC(N_WORK_REAL)];
    int iw[COSIM_ALLOC(N_WORK_INTEGER)];
} ModelData;

/* --- generated (variables.c) --- */
const VarInfo *model_variable(int k);           /* k in [0, N_VARS) else NULL */
int model_lookup(int type, unsigned int vr);    /* table index, -1 if unknown */

/* --- implemented by each model.c --- */
/* Check parameters. Log the reason and return MODEL_ERROR. The layer calls it before any
 * other model function computes on new parameters (fmi2ExitInitializationMode, outputs in
 * Initialization Mode, a changed tunable parameter) and on every restored FMU state past
 * initialization, so it must also bound everything a loop count or an index comes from,
 * including integer work values (iw) of a restored state; a zeroed work area (before
 * model_initialize) must pass. The declared [min, max] of parameters is checked first. */
ModelStatus model_validate(const ModelData *d, void *ctx);
/* Set the internal state from the parameters, at d->time (start time). Runs only on
 * parameters model_validate has passed. */
ModelStatus model_initialize(ModelData *d, void *ctx);
/* Advance the internal state from t to t + h, inputs held over the step. It must not read
 * the outputs (r[] of output variables): the layer does not compute them before a step (an
 * fmi2SetReal makes them stale, fmi2DoStep calls model_outputs only after model_step). */
ModelStatus model_step(ModelData *d, double t, double h, void *ctx);
/* Compute the outputs at d->time from the internal state and the current inputs. */
ModelStatus model_outputs(ModelData *d, void *ctx);
/* Defines model_step for a model without state to advance: its outputs are a pure function of
 * time, inputs and parameters (model_outputs does all the work). */
#define MODEL_STEP_NONE                                                    \
    ModelStatus model_step(ModelData *d, double t, double h, void *ctx)    \
    {                                                                      \
        (void)d; (void)t; (void)h; (void)ctx;                              \
        return MODEL_OK;                                                   \
    }

/* --- provided by the layer to the model --- */
#if defined(__GNUC__)
#define COSIM_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define COSIM_PRINTF(a, b)
#endif
/* Log through the host's logger: MODEL_OK -> category logEvents, MODEL_WARNING ->
 * logStatusWarning, MODEL_DISCARD -> logStatusDiscard, MODEL_ERROR -> logStatusError. */
void model_log(void *ctx, ModelStatus status, const char *fmt, ...) COSIM_PRINTF(3, 4);

/* The model's cache: N_CACHE_REAL doubles (n_cache_real of variables.toml; NULL when 0),
 * zeroed at instantiation and then left to the model. It is no part of the FMU state (FMU
 * states, fmi2Reset and restores leave it as it is), so it may hold only what the model can
 * recompute from its parameters: the model keys each entry on what it was computed from and
 * recomputes on a mismatch. For work that outputs repeat, never for state. */
double *model_cache(void *ctx);
/* A number that changes whenever the parameters may have changed (a parameter set, fmi2Reset,
 * an FMU state restored) and is never 0: a cache entry computed from the parameters alone
 * may be keyed on it. 0 without an instance (ctx NULL). */
double model_parameters_version(void *ctx);

/* --- parameter checks for model_validate --- */
/* Unless ok: log "invalid parameter <name> = <value>: must be <rule>" and set *st to
 * MODEL_ERROR. */
static inline void model_require(void *ctx, ModelStatus *st, int ok, const char *name,
                                 double value, const char *rule)
{
    if (ok) return;
    model_log(ctx, MODEL_ERROR, "invalid parameter %s = %g: must be %s", name, value, rule);
    *st = MODEL_ERROR;
}
/* The Real parameter R_<name> of the array r must be > 0 (MODEL_POS) or >= 0 (MODEL_NONNEG). */
#define MODEL_POS(ctx, st, r, name) \
    model_require((ctx), &(st), (r)[R_##name] > 0.0, #name, (r)[R_##name], "> 0")
#define MODEL_NONNEG(ctx, st, r, name) \
    model_require((ctx), &(st), (r)[R_##name] >= 0.0, #name, (r)[R_##name], ">= 0")
/* The same for an Integer parameter: unless ok, log "invalid parameter <name> = <value>: must
 * be <rule>" and set *st to MODEL_ERROR. */
static inline void model_require_int(void *ctx, ModelStatus *st, int ok, const char *name,
                                     int value, const char *rule)
{
    if (ok) return;
    model_log(ctx, MODEL_ERROR, "invalid parameter %s = %d: must be %s", name, value, rule);
    *st = MODEL_ERROR;
}
/* Unless lo <= value <= hi: log "invalid parameter <name> = <value>: must be in [lo, hi]" and
 * set *st to MODEL_ERROR. */
static inline void model_require_in(void *ctx, ModelStatus *st, const char *name, int value,
                                    int lo, int hi)
{
    if (value >= lo && value <= hi) return;
    model_log(ctx, MODEL_ERROR, "invalid parameter %s = %d: must be in [%d, %d]", name, value,
              lo, hi);
    *st = MODEL_ERROR;
}
/* The Integer parameter I_<name> of the array i is a switch, 0 or 1; the rule says so, and
 * what each means where it helps ("0 (held) or 1 (linear between samples)"). */
#define MODEL_SWITCH(ctx, st, i, name, rule) \
    model_require_int((ctx), &(st), (i)[I_##name] == 0 || (i)[I_##name] == 1, #name, \
                      (i)[I_##name], rule)

/* --- a step's result --- */
/* MODEL_OK when the n values x are finite; else log "<what> diverged (non-finite) in the step
 * to t=<t_end>" and return MODEL_ERROR. */
static inline ModelStatus model_finite(void *ctx, const double *x, int n, const char *what,
                                       double t_end)
{
    int k;
    for (k = 0; k < n; k++) {
        if (!isfinite(x[k])) {
            model_log(ctx, MODEL_ERROR, "%s diverged (non-finite) in the step to t=%.17g", what,
                      t_end);
            return MODEL_ERROR;
        }
    }
    return MODEL_OK;
}

#endif
