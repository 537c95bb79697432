/*
 * The shared FMI 2.0 co-simulation layer: every common and co-simulation entry point, the
 * state machine (allowed states as bit masks per function, one exit path that keeps the worst
 * status), logging through the host's callback with categories, value-reference dispatch,
 * FMU state copy and a pointer-free, versioned, checksummed serialization, variable
 * communication steps that land exactly on every communication point, and fmi2Reset from any
 * state. All state lives in the instance: many instances per process are independent.
 *
 * Hostile use is refused at this layer, for every model alike:
 * - no model function computes on parameters that model_validate (and the declared [min, max]
 *   of each parameter) has not passed: validation runs before any output is computed, also in
 *   Initialization Mode, and again when a parameter changes;
 * - an input outside its declared [min, max] (its plausibility limits) is fmi2Error, unless
 *   the variable is declared `saturate` (clamped, with a warning);
 * - every value fmi2GetReal returns is finite, whichever state the instance is in;
 * - an FMU state is known by its address: only states this instance allocated (fmi2GetFMUstate,
 *   fmi2DeSerializeFMUstate) are read, written, set or freed, and a serialized state is
 *   re-validated like a fresh initialization (time, finite values, limits, model_validate);
 * - a step the time variable cannot represent (below its resolution at t) is refused.
 *
 * A master's per-step calls stay cheap: fmi2DoStep computes the outputs once, after the step;
 * fmi2GetReal and fmi2SetReal keep their last request resolved and answer a repeat of it on
 * a quick path when there is nothing to log, refuse or saturate (quick_get, quick_set).
 *
 * The model (model.c) is reached only through model.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

/* ---------------------------------------------------------------- states and masks */

enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
    ST_FATAL = 1 << 6
};

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED \
                | ST_ERROR | ST_FATAL)
#define MASK_SetDebugLogging (ST_ANY & ~ST_FATAL)
#define MASK_SetupExperiment ST_INSTANTIATED
#define MASK_EnterInit ST_INSTANTIATED
#define MASK_ExitInit ST_INIT
#define MASK_Terminate (ST_STEP_COMPLETE | ST_STEP_FAILED)
#define MASK_Reset ST_ANY
#define MASK_Get (ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define MASK_Set (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
#define MASK_FMUstate (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED \
                       | ST_TERMINATED)
#define MASK_FreeFMUstate (ST_ANY & ~ST_FATAL)
#define MASK_DirDer (ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)
#define MASK_SetInputDer (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
#define MASK_GetOutputDer (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define MASK_DoStep ST_STEP_COMPLETE
#define MASK_CancelStep 0
#define MASK_GetStatus (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)

/* Log categories; the generator (cosim/fmu/generate.py LOG_CATEGORIES) lists the same. */
enum {
    LOG_EVENTS = 0,
    LOG_WARNING = 1,
    LOG_DISCARD = 2,
    LOG_ERROR = 3,
    LOG_FATAL = 4,
    LOG_CALLS = 5,
    LOG_N = 6
};
static const char *const LOG_NAMES[LOG_N] = {
    "logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
    "logCalls"};

/* What "all categories" means (loggingOn at instantiation, or no category named): everything
 * but logCalls. A trace of every FMI call costs a formatted message per call, so hosts that
 * simply switch logging on (libcosim does) would pay it on every step: name it to get it. */
#define LOG_DEFAULT_ON (((1u << LOG_N) - 1u) & ~(1u << LOG_CALLS))

#define MSG_LEN 1024

/* The variables of the last request of one kind (fmi2GetReal, fmi2SetReal), resolved. A
 * master asks for the same value references at every step: a request equal to the last one
 * (same count, every reference compared) reuses its table rows instead of looking each one
 * up, and may take the quick path (quick_get, quick_set). It holds only rows of the constant
 * variable table, nothing of the instance's state, so fmi2Reset and FMU states leave it
 * valid. n = 0: empty. */
typedef struct {
    size_t n;
    int inputs_only;                    /* every row a Real input */
    fmi2ValueReference vr[COSIM_ALLOC(N_VARS)];
    const VarInfo *var[COSIM_ALLOC(N_VARS)];
} Resolved;

typedef struct {
    ModelData d;
    fmi2CallbackFunctions cb;
    char *name;
    int state;
    unsigned int log_mask;
    int stop_defined;
    double start_time;
    double stop_time;
    int outputs_dirty;
    int params_ok;                      /* the parameters passed validate_params */
    void **states;                      /* FMU states allocated by this instance */
    size_t n_states, cap_states;
    int n_out;                          /* the Real outputs: count, table rows */
    const VarInfo *out[COSIM_ALLOC(N_VARS)];
    unsigned char warned[COSIM_ALLOC(N_VARS)];
    char msg[MSG_LEN];
    char fmt[MSG_LEN];
    ModelData cand;                     /* a state being checked before it replaces d */
    double *cache;                      /* N_CACHE_REAL doubles, no state (model_cache) */
    unsigned long param_version;        /* bumped when parameters may change (model.h) */
    Resolved get_real, set_real;        /* the last fmi2GetReal, fmi2SetReal requests */
} Instance;

/* ---------------------------------------------------------------- logging */

static const char *state_name(int s)
{
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP_COMPLETE: return "StepComplete";
    case ST_STEP_FAILED: return "StepFailed";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    case ST_FATAL: return "Fatal";
    default: return "unknown";
    }
}

static void vlog_msg(Instance *inst, fmi2Status status, int category, const char *fmt,
                     va_list ap)
{
    size_t i, j = 0;
    if (inst == NULL || inst->cb.logger == NULL) return;
    if (!(inst->log_mask & (1u << category))) return;
    vsnprintf(inst->fmt, MSG_LEN, fmt, ap);
    /* The logger treats the message as a format string: escape '%' (and '#', FMI 2.0 2.1.5). */
    for (i = 0; inst->fmt[i] != '\0' && j + 3 < MSG_LEN; i++) {
        char ch = inst->fmt[i];
        inst->msg[j++] = ch;
        if (ch == '%' || ch == '#') inst->msg[j++] = ch;
    }
    inst->msg[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->name ? inst->name : "",
                    status, LOG_NAMES[category], inst->msg);
}

static void log_msg(Instance *inst, fmi2Status status, int category, const char *fmt, ...)
    COSIM_PRINTF(4, 5);
static void log_msg(Instance *inst, fmi2Status status, int category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_msg(inst, status, category, fmt, ap);
    va_end(ap);
}

#define LOG_ERR(inst, ...) log_msg((inst), fmi2Error, LOG_ERROR, __VA_ARGS__)

double *model_cache(void *ctx)
{
    return ctx == NULL ? NULL : ((Instance *)ctx)->cache;
}

double model_parameters_version(void *ctx)
{
    return ctx == NULL ? 0.0 : (double)((Instance *)ctx)->param_version;
}

void model_log(void *ctx, ModelStatus status, const char *fmt, ...)
{
    va_list ap;
    fmi2Status st = fmi2OK;
    int cat = LOG_EVENTS;
    switch (status) {
    case MODEL_OK: break;
    case MODEL_WARNING: st = fmi2Warning; cat = LOG_WARNING; break;
    case MODEL_DISCARD: st = fmi2Discard; cat = LOG_DISCARD; break;
    default: st = fmi2Error; cat = LOG_ERROR; break;
    }
    va_start(ap, fmt);
    vlog_msg((Instance *)ctx, st, cat, fmt, ap);
    va_end(ap);
}

/* ---------------------------------------------------------------- entry / exit */

static fmi2Status worst(fmi2Status a, fmi2Status b) { return a > b ? a : b; }

static fmi2Status from_model(ModelStatus s)
{
    switch (s) {
    case MODEL_OK: return fmi2OK;
    case MODEL_WARNING: return fmi2Warning;
    case MODEL_DISCARD: return fmi2Discard;
    default: return fmi2Error;
    }
}

/* The rules both paths ask, each written once: a Real within an input's limits (neither
 * refused nor saturated), a value the layer hands out or takes as it is (finite), calls that
 * are being traced (each is logged, so the quick path steps aside), and outputs that can be
 * read without computing them again. */
static int within_limits(const VarInfo *v, double x) { return x >= v->min && x <= v->max; }
static int finite_value(double x) { return isfinite(x); }
static int tracing_calls(const Instance *inst)
{
    return (inst->log_mask & (1u << LOG_CALLS)) != 0;
}
static int outputs_current(const Instance *inst)
{
    return inst->state == ST_STEP_COMPLETE && !inst->outputs_dirty;
}

/* Returns 1 if the call may proceed. Logs and enters the Error state otherwise. */
static int begin(Instance *inst, int mask, const char *fn)
{
    if (inst == NULL) return 0;
    if (tracing_calls(inst)) /* skip the varargs call on every FMI call */
        log_msg(inst, fmi2OK, LOG_CALLS, "%s (state %s, t=%.17g)", fn, state_name(inst->state),
                inst->d.time);
    if (!(inst->state & mask)) {
        LOG_ERR(inst, "%s: illegal call in state %s", fn, state_name(inst->state));
        if (inst->state != ST_FATAL) inst->state = ST_ERROR;
        return 0;
    }
    return 1;
}

/* The single exit path: an error status moves the instance to the Error state. */
static fmi2Status finish(Instance *inst, fmi2Status status)
{
    if (inst != NULL) {
        if (status == fmi2Error && inst->state != ST_FATAL) inst->state = ST_ERROR;
        if (status == fmi2Fatal) inst->state = ST_FATAL;
    }
    return status;
}

/* ---------------------------------------------------------------- data handling */

static void set_start_values(Instance *inst)
{
    int k;
    memset(&inst->d, 0, sizeof(inst->d));
    for (k = 0; k < N_VARS; k++) {
        const VarInfo *v = model_variable(k);
        if (v == NULL || !v->has_start) continue;
        if (v->type == VT_REAL) inst->d.r[v->index] = v->start;
        else if (v->type == VT_INTEGER) inst->d.i[v->index] = (int)v->start;
        else inst->d.b[v->index] = v->start != 0.0;
    }
    memset(inst->warned, 0, sizeof(inst->warned));
    inst->d.time = 0.0;
    inst->start_time = 0.0;
    inst->stop_time = 0.0;
    inst->stop_defined = 0;
    inst->outputs_dirty = 1;
    inst->params_ok = 0;
    inst->param_version++;
}

/* The Real outputs of the table, found once (fmi2Instantiate) for check_outputs. */
static void find_outputs(Instance *inst)
{
    int k;
    inst->n_out = 0;
    for (k = 0; k < N_VARS; k++) {
        const VarInfo *v = model_variable(k);
        if (v != NULL && v->type == VT_REAL && v->causality == CA_OUTPUT)
            inst->out[inst->n_out++] = v;
    }
}

/* Non-finite outputs after a model computation are an error naming the variable. */
static fmi2Status check_outputs(Instance *inst, const char *fn)
{
    int j;
    for (j = 0; j < inst->n_out; j++) {
        const VarInfo *v = inst->out[j];
        if (!isfinite(inst->d.r[v->index])) {
            LOG_ERR(inst, "%s: output %s is not finite (%g) at t=%.17g", fn, v->name,
                    inst->d.r[v->index], inst->d.time);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

/* Declared limits of a variable: [min, max] is narrower than the whole line. */
static int has_limits(const VarInfo *v)
{
    return v->min > -HUGE_VAL || v->max < HUGE_VAL;
}

static double value_of(const ModelData *d, const VarInfo *v)
{
    if (v->type == VT_REAL) return d->r[v->index];
    if (v->type == VT_INTEGER) return (double)d->i[v->index];
    return (double)d->b[v->index];
}

/* The parameters of d: inside their declared [min, max], then the model's own rules
 * (model_validate, which logs the reason). fmi2OK, fmi2Warning or fmi2Error. */
static fmi2Status validate_params(Instance *inst, const ModelData *d, const char *fn)
{
    fmi2Status st = fmi2OK;
    int k;
    for (k = 0; k < N_VARS; k++) {
        const VarInfo *v = model_variable(k);
        double x;
        if (v == NULL || v->causality != CA_PARAMETER || !has_limits(v)) continue;
        x = value_of(d, v);
        if (!(x >= v->min && x <= v->max)) {
            LOG_ERR(inst, "%s: invalid parameter %s = %g: outside its limits [%g, %g]", fn,
                    v->name, x, v->min, v->max);
            st = fmi2Error;
        }
    }
    st = worst(st, from_model(model_validate(d, inst)));
    return st > fmi2Warning ? fmi2Error : st;
}

/* The parameters validated before anything computes on them (once after they change):
 * fmi2Error and "FN: WHAT invalid parameters (see above)" when one is refused. */
static fmi2Status require_params(Instance *inst, const char *fn, const char *what)
{
    fmi2Status st = validate_params(inst, &inst->d, fn);
    if (st > fmi2Warning) {
        LOG_ERR(inst, "%s: %sinvalid parameters (see above)", fn, what);
        return fmi2Error;
    }
    inst->params_ok = 1;
    return st;
}

/* Bring outputs up to date after inputs or parameters changed. No model function runs on
 * parameters that have not been validated, and computed outputs must be finite. */
static fmi2Status refresh(Instance *inst, const char *fn)
{
    fmi2Status st = fmi2OK;
    if (!inst->outputs_dirty) return fmi2OK;
    if (!(inst->state & (ST_INIT | ST_STEP_COMPLETE))) return fmi2OK; /* as last computed */
    if (!inst->params_ok) {
        st = require_params(inst, fn, "outputs cannot be computed: ");
        if (st > fmi2Warning) return st;
    }
    if (inst->state == ST_INIT) st = worst(st, from_model(model_initialize(&inst->d, inst)));
    st = worst(st, from_model(model_outputs(&inst->d, inst)));
    if (st > fmi2Warning) return st;
    st = worst(st, check_outputs(inst, fn));
    if (st > fmi2Warning) return st;
    inst->outputs_dirty = 0;
    return st;
}

/* The request vr[0 .. nvr) of the cache c (NULL: no cache for this type): 1 when c holds it,
 * then c->var[n] is the row of vr[n]; else 0, and c is emptied for refill_row to fill. */
static int resolved(Resolved *c, const fmi2ValueReference vr[], size_t nvr)
{
    if (c == NULL) return 0;
    if (c->n == nvr && memcmp(c->vr, vr, nvr * sizeof vr[0]) == 0) return 1;
    c->n = 0;
    return 0;
}

/* Row n of a request being looked up: kept in c while the request fits; c holds the request
 * once its last row is kept (every reference known: a failing request is never kept). */
static void refill_row(Resolved *c, const fmi2ValueReference vr[], size_t nvr, size_t n,
                       const VarInfo *v)
{
    if (c == NULL || nvr > (size_t)COSIM_ALLOC(N_VARS)) return;
    if (n == 0) c->inputs_only = 1;
    if (v->type != VT_REAL || v->causality != CA_INPUT) c->inputs_only = 0;
    c->vr[n] = vr[n];
    c->var[n] = v;
    if (n + 1 == nvr) c->n = nvr;
}

/* The quick paths of a master's per-step calls. They answer only what the full path
 * (begin, get_values / set_values, finish) would answer with fmi2OK and nothing to log: the
 * kept request, every reference compared; a state that allows the call; no call trace asked
 * for; for fmi2GetReal, outputs up to date and every value finite; for fmi2SetReal, inputs
 * only, every value finite and inside its limits (nothing to refuse or saturate), checked
 * before any is stored. Otherwise they return 0 and the full path runs, which checks, logs
 * and refuses exactly as it always has. */
static int quick_get(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                     fmi2Real value[])
{
    const Resolved *c = &inst->get_real;
    size_t n;
    if (!outputs_current(inst) || nvr != c->n || nvr == 0 || vr == NULL || value == NULL
        || tracing_calls(inst))
        return 0;
    for (n = 0; n < nvr; n++) {
        double x;
        if (vr[n] != c->vr[n]) return 0;
        x = inst->d.r[c->var[n]->index];
        if (!finite_value(x)) return 0;
        value[n] = x;
    }
    return 1;
}

static int quick_set(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                     const fmi2Real value[])
{
    const Resolved *c = &inst->set_real;
    size_t n;
    if (!(inst->state & MASK_Set) || !c->inputs_only || nvr != c->n || nvr == 0 || vr == NULL
        || value == NULL || tracing_calls(inst))
        return 0;
    for (n = 0; n < nvr; n++) {
        const VarInfo *v = c->var[n];
        double x = value[n];
        if (vr[n] != c->vr[n] || !finite_value(x) || !within_limits(v, x)) return 0;
    }
    for (n = 0; n < nvr; n++) inst->d.r[c->var[n]->index] = value[n];
    inst->outputs_dirty = 1;
    return 1;
}

/* What every get or set request is answered before its rows: 1 with *st fmi2OK when there is
 * nothing to do (nvr 0), 1 with *st fmi2Error (logged) when an array is NULL; else 0. */
static int answered_at_once(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                            const void *value, const char *fn, fmi2Status *st)
{
    if (nvr == 0) {
        *st = fmi2OK;
        return 1;
    }
    if (vr != NULL && value != NULL) return 0;
    LOG_ERR(inst, "%s: NULL array with nvr=%lu", fn, (unsigned long)nvr);
    *st = fmi2Error;
    return 1;
}

/* The variable of row n of a get or set request: the kept request's row (hit), else looked
 * up and kept (refill_row); NULL, and the error logged, for an unknown reference. */
static const VarInfo *row_variable(Instance *inst, Resolved *c, int hit, int type,
                                   const fmi2ValueReference vr[], size_t nvr, size_t n,
                                   const char *fn)
{
    const VarInfo *v = hit ? c->var[n] : model_variable(model_lookup(type, vr[n]));
    if (v == NULL) {
        LOG_ERR(inst, "%s: unknown value reference %u", fn, (unsigned)vr[n]);
        return NULL;
    }
    if (!hit) refill_row(c, vr, nvr, n, v);
    return v;
}

/* The full get and set paths stay out of line where the compiler allows it (gcc, clang,
 * mingw): inlined into fmi2GetReal and fmi2SetReal, they cost the quick paths there register
 * saves on every call (10 instructions per fmi2SetReal on test1, counted by callgrind). */
#if defined(__GNUC__)
#define LAYER_OUT_OF_LINE __attribute__((noinline))
#else
#define LAYER_OUT_OF_LINE
#endif

LAYER_OUT_OF_LINE
static fmi2Status get_values(Instance *inst, int type, const fmi2ValueReference vr[], size_t nvr,
                             void *value, const char *fn)
{
    Resolved *c = type == VT_REAL ? &inst->get_real : NULL;
    int hit;
    size_t n;
    fmi2Status st = fmi2OK;
    if (answered_at_once(inst, vr, nvr, value, fn, &st)) return st;
    st = refresh(inst, fn);
    if (st > fmi2Warning) return st;
    hit = resolved(c, vr, nvr);
    for (n = 0; n < nvr; n++) {
        const VarInfo *v = row_variable(inst, c, hit, type, vr, nvr, n, fn);
        if (v == NULL) return fmi2Error;
        if (type == VT_REAL) {
            double x = inst->d.r[v->index];
            ((fmi2Real *)value)[n] = x;
            if (!finite_value(x)) { /* e.g. in the Error state after a failed step */
                LOG_ERR(inst, "%s: %s is not finite (%g) at t=%.17g", fn, v->name, x,
                        inst->d.time);
                st = fmi2Error;
            }
        } else if (type == VT_INTEGER) {
            ((fmi2Integer *)value)[n] = inst->d.i[v->index];
        } else {
            ((fmi2Boolean *)value)[n] = inst->d.b[v->index] ? fmi2True : fmi2False;
        }
    }
    return st;
}

LAYER_OUT_OF_LINE
static fmi2Status set_values(Instance *inst, int type, const fmi2ValueReference vr[], size_t nvr,
                             const void *value, const char *fn)
{
    Resolved *c = type == VT_REAL ? &inst->set_real : NULL;
    size_t n;
    int hit;
    fmi2Status st = fmi2OK;
    if (answered_at_once(inst, vr, nvr, value, fn, &st)) return st;
    hit = resolved(c, vr, nvr);
    for (n = 0; n < nvr; n++) {
        const VarInfo *v = row_variable(inst, c, hit, type, vr, nvr, n, fn);
        int ok_state;
        if (v == NULL) return fmi2Error;
        if (v->causality == CA_INPUT) {
            ok_state = 1;
        } else if (v->causality == CA_PARAMETER) {
            ok_state = (inst->state & (ST_INSTANTIATED | ST_INIT))
                       || (v->variability == VA_TUNABLE && inst->state == ST_STEP_COMPLETE);
        } else {
            LOG_ERR(inst, "%s: variable %s (vr %u) is not an input or parameter", fn, v->name,
                    (unsigned)vr[n]);
            return fmi2Error;
        }
        if (!ok_state) {
            LOG_ERR(inst, "%s: fixed parameter %s cannot be set in state %s", fn, v->name,
                    state_name(inst->state));
            return fmi2Error;
        }
        if (type == VT_REAL) {
            double x = ((const fmi2Real *)value)[n];
            if (!finite_value(x)) {
                LOG_ERR(inst, "%s: %s set to non-finite value %g at t=%.17g", fn, v->name, x,
                        inst->d.time);
                return fmi2Error;
            }
            if (v->causality == CA_INPUT && !within_limits(v, x)) {
                double y = x < v->min ? v->min : v->max;
                int k = (int)(v - model_variable(0)); /* its table row (one table) */
                if (!v->saturate) { /* beyond the plausibility limits: refused */
                    LOG_ERR(inst, "%s: %s = %g outside its plausible range [%g, %g] at "
                            "t=%.17g", fn, v->name, x, v->min, v->max, inst->d.time);
                    return fmi2Error;
                }
                if (!inst->warned[k]) {
                    inst->warned[k] = 1;
                    log_msg(inst, fmi2Warning, LOG_WARNING,
                            "%s: %s = %g outside [%g, %g] at t=%.17g, saturated to %g "
                            "(reported once)", fn, v->name, x, v->min, v->max, inst->d.time, y);
                    st = worst(st, fmi2Warning);
                }
                x = y;
            }
            inst->d.r[v->index] = x;
        } else if (type == VT_INTEGER) {
            int x = ((const fmi2Integer *)value)[n];
            if (v->causality == CA_INPUT && !within_limits(v, (double)x)) {
                LOG_ERR(inst, "%s: %s = %d outside its plausible range [%g, %g] at t=%.17g",
                        fn, v->name, x, v->min, v->max, inst->d.time);
                return fmi2Error;
            }
            inst->d.i[v->index] = x;
        } else {
            inst->d.b[v->index] = ((const fmi2Boolean *)value)[n] != fmi2False;
        }
        if (v->causality == CA_PARAMETER) { /* validated before use */
            inst->params_ok = 0;
            inst->param_version++;
        }
        inst->outputs_dirty = 1;
    }
    return st;
}

/* There are no String variables: every value reference is unknown. */
static fmi2Status no_strings(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                             const char *fn)
{
    if (nvr == 0) return fmi2OK;
    LOG_ERR(inst, "%s: unknown value reference %u (no String variables)", fn,
            vr ? (unsigned)vr[0] : 0u);
    return fmi2Error;
}

/* ---------------------------------------------------------------- serialization */

#define SER_MAGIC "COSIMFS"
#define SER_VERSION 1u

static uint64_t fnv1a(const unsigned char *p, size_t n, uint64_t h)
{
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= UINT64_C(0x100000001B3);
    }
    return h;
}
#define FNV_OFFSET UINT64_C(0xCBF29CE484222325)

static uint64_t guid_hash(void)
{
    return fnv1a((const unsigned char *)MODEL_GUID, strlen(MODEL_GUID), FNV_OFFSET);
}

/* header: magic 8, version 4, size 4, guid hash 8, counts 5*4, state 4, stop_defined 4,
 * start 8, stop 8, time 8 ; payload ; checksum 8 */
#define SER_HEADER (8 + 4 + 4 + 8 + 20 + 4 + 4 + 8 + 8 + 8)
#define SER_SIZE ((size_t)SER_HEADER + 8u * (N_REAL + N_WORK_REAL) \
                  + 4u * (N_INTEGER + N_BOOLEAN + N_WORK_INTEGER) + 8u)

typedef struct {
    unsigned char *p;
    size_t pos;
} Writer;

static void put(Writer *w, const void *src, size_t n)
{
    memcpy(w->p + w->pos, src, n);
    w->pos += n;
}
static void put_u32(Writer *w, uint32_t x) { put(w, &x, 4); }
static void put_i32(Writer *w, int32_t x) { put(w, &x, 4); }
static void put_f64(Writer *w, double x) { put(w, &x, 8); }

static void serialize(const Instance *inst, unsigned char *out)
{
    Writer w;
    int k;
    uint64_t h = guid_hash(), sum;
    w.p = out;
    w.pos = 0;
    put(&w, SER_MAGIC, 8);
    put_u32(&w, SER_VERSION);
    put_u32(&w, (uint32_t)SER_SIZE);
    put(&w, &h, 8);
    put_i32(&w, N_REAL);
    put_i32(&w, N_INTEGER);
    put_i32(&w, N_BOOLEAN);
    put_i32(&w, N_WORK_REAL);
    put_i32(&w, N_WORK_INTEGER);
    put_i32(&w, inst->state);
    put_i32(&w, inst->stop_defined);
    put_f64(&w, inst->start_time);
    put_f64(&w, inst->stop_time);
    put_f64(&w, inst->d.time);
    for (k = 0; k < N_REAL; k++) put_f64(&w, inst->d.r[k]);
    for (k = 0; k < N_INTEGER; k++) put_i32(&w, inst->d.i[k]);
    for (k = 0; k < N_BOOLEAN; k++) put_i32(&w, inst->d.b[k]);
    for (k = 0; k < N_WORK_REAL; k++) put_f64(&w, inst->d.w[k]);
    for (k = 0; k < N_WORK_INTEGER; k++) put_i32(&w, inst->d.iw[k]);
    sum = fnv1a(out, w.pos, FNV_OFFSET);
    put(&w, &sum, 8);
}

typedef struct {
    const unsigned char *p;
    size_t pos;
} Reader;

static void get(Reader *r, void *dst, size_t n)
{
    memcpy(dst, r->p + r->pos, n);
    r->pos += n;
}
static int32_t get_i32(Reader *r)
{
    int32_t x;
    get(r, &x, 4);
    return x;
}
static uint32_t get_u32(Reader *r)
{
    uint32_t x;
    get(r, &x, 4);
    return x;
}
static double get_f64(Reader *r)
{
    double x;
    get(r, &x, 8);
    return x;
}

/* Validate serialized bytes; returns NULL if fine, else the reason. */
static const char *check_bytes(const unsigned char *b, size_t size)
{
    Reader r;
    uint64_t h, sum, expect;
    int st;
    if (b == NULL) return "NULL state";
    if (size != SER_SIZE) return "size mismatch";
    r.p = b;
    r.pos = 0;
    if (memcmp(b, SER_MAGIC, 8) != 0) return "bad magic (not a state of this FMU)";
    r.pos = 8;
    if (get_u32(&r) != SER_VERSION) return "unsupported version";
    r.pos = 16;
    get(&r, &h, 8);
    if (h != guid_hash()) return "GUID hash mismatch (state of another FMU)";
    r.pos = 12;
    if (get_u32(&r) != (uint32_t)SER_SIZE) return "size field mismatch";
    r.pos = 24;
    if (get_i32(&r) != N_REAL || get_i32(&r) != N_INTEGER || get_i32(&r) != N_BOOLEAN
        || get_i32(&r) != N_WORK_REAL || get_i32(&r) != N_WORK_INTEGER)
        return "variable counts mismatch";
    st = get_i32(&r);
    if (!(st & (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED))
        || (st & (st - 1)))
        return "invalid saved state";
    memcpy(&sum, b + SER_SIZE - 8, 8);
    expect = fnv1a(b, SER_SIZE - 8, FNV_OFFSET);
    if (sum != expect) return "checksum mismatch (corrupt bytes)";
    return NULL;
}

/* The saved fields besides the model data. */
typedef struct {
    int state, stop_defined;
    double start_time, stop_time;
} Saved;

/* Decode checked bytes into d and *sv. */
static void decode(const unsigned char *b, ModelData *d, Saved *sv)
{
    Reader r;
    int k;
    r.p = b;
    r.pos = 8 + 4 + 4 + 8 + 20;
    sv->state = get_i32(&r);
    sv->stop_defined = get_i32(&r);
    sv->start_time = get_f64(&r);
    sv->stop_time = get_f64(&r);
    memset(d, 0, sizeof(*d));
    d->time = get_f64(&r);
    for (k = 0; k < N_REAL; k++) d->r[k] = get_f64(&r);
    for (k = 0; k < N_INTEGER; k++) d->i[k] = get_i32(&r);
    for (k = 0; k < N_BOOLEAN; k++) d->b[k] = get_i32(&r);
    for (k = 0; k < N_WORK_REAL; k++) d->w[k] = get_f64(&r);
    for (k = 0; k < N_WORK_INTEGER; k++) d->iw[k] = get_i32(&r);
}

/* The saved state of a model that has passed initialization. */
#define ST_INITIALIZED (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)

/* Serialized bytes (size checked by the caller) re-validated as if they were a fresh
 * initialization: format and checksum, the saved time, every Real value finite, Booleans,
 * inputs inside their declared limits, and, for a state past initialization, the parameters
 * (declared limits and model_validate). On success the state is decoded into inst->cand and
 * *sv; the instance itself is not touched. Logs the reason and returns 0 otherwise. */
static int check_state(Instance *inst, const unsigned char *b, size_t size, Saved *sv,
                       const char *fn)
{
    const char *why = check_bytes(b, size);
    ModelData *d = &inst->cand;
    int k;
    if (why != NULL) {
        LOG_ERR(inst, "%s: rejected: %s", fn, why);
        return 0;
    }
    decode(b, d, sv);
    if ((sv->stop_defined != 0 && sv->stop_defined != 1) || !isfinite(sv->start_time)
        || !isfinite(sv->stop_time) || !isfinite(d->time) || d->time < sv->start_time
        || (sv->stop_defined && (sv->stop_time < sv->start_time
                                 || d->time > sv->stop_time
                                    + 1e-9 * (fabs(sv->stop_time) + 1.0)))) {
        LOG_ERR(inst, "%s: rejected: invalid time %g (start %g, stop %g)", fn, d->time,
                sv->start_time, sv->stop_time);
        return 0;
    }
    for (k = 0; k < N_VARS; k++) {
        const VarInfo *v = model_variable(k);
        double x;
        if (v == NULL) continue;
        x = value_of(d, v);
        if ((v->type == VT_REAL && !isfinite(x)) || (v->type == VT_BOOLEAN && x != 0.0
                                                    && x != 1.0)
            || (v->causality == CA_INPUT && !(x >= v->min && x <= v->max))) {
            LOG_ERR(inst, "%s: rejected: %s = %g is not a valid value", fn, v->name, x);
            return 0;
        }
    }
    for (k = 0; k < N_WORK_REAL; k++) {
        if (!isfinite(d->w[k])) {
            LOG_ERR(inst, "%s: rejected: internal state %d is not finite (%g)", fn, k, d->w[k]);
            return 0;
        }
    }
    if ((sv->state & ST_INITIALIZED) && validate_params(inst, d, fn) > fmi2Warning) {
        LOG_ERR(inst, "%s: rejected: the state's parameters are invalid (see above)", fn);
        return 0;
    }
    return 1;
}

/* Replace the instance's state with the checked candidate. */
static void commit_state(Instance *inst, const Saved *sv)
{
    inst->d = inst->cand;
    inst->state = sv->state;
    inst->stop_defined = sv->stop_defined;
    inst->start_time = sv->start_time;
    inst->stop_time = sv->stop_time;
    inst->params_ok = (sv->state & ST_INITIALIZED) != 0;
    inst->outputs_dirty = 1;
    inst->param_version++;
}

/* ---------------------------------------------------------------- the instance's states */

/* An FMU state is known by its address only: a handle this instance did not allocate is
 * never dereferenced (it may be uninitialised, freed, or another FMU's). */
static int state_index(const Instance *inst, const void *s)
{
    size_t k;
    if (s == NULL) return -1;
    for (k = 0; k < inst->n_states; k++)
        if (inst->states[k] == s) return (int)k;
    return -1;
}

/* A new state buffer of SER_SIZE bytes, registered; NULL when out of memory. */
static unsigned char *state_new(Instance *inst)
{
    unsigned char *p;
    if (inst->n_states == inst->cap_states) {
        size_t cap = inst->cap_states ? 2 * inst->cap_states : 8;
        void **grown = (void **)inst->cb.allocateMemory(cap, sizeof(void *));
        if (grown == NULL) return NULL;
        if (inst->n_states) memcpy(grown, inst->states, inst->n_states * sizeof(void *));
        if (inst->states) inst->cb.freeMemory(inst->states);
        inst->states = grown;
        inst->cap_states = cap;
    }
    p = (unsigned char *)inst->cb.allocateMemory(SER_SIZE, 1);
    if (p != NULL) inst->states[inst->n_states++] = p;
    return p;
}

static void state_free(Instance *inst, int k)
{
    inst->cb.freeMemory(inst->states[k]);
    inst->states[k] = inst->states[--inst->n_states];
}

/* ================================================================ FMI 2.0 API */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

/* The body of fmi2SetDebugLogging (and of fmi3SetDebugLogging, fmi3_layer.c): fn names the
 * caller in the messages. */
static fmi2Status set_debug_logging(Instance *inst, int loggingOn, size_t nCategories,
                                    const char *const categories[], const char *fn)
{
    fmi2Status st = fmi2OK;
    size_t n;
    int k;
    unsigned int mask = 0;
    if (!begin(inst, MASK_SetDebugLogging, fn)) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        LOG_ERR(inst, "%s: NULL categories with nCategories=%lu", fn,
                (unsigned long)nCategories);
        st = fmi2Error;
        goto end;
    }
    for (n = 0; n < nCategories; n++) {
        int found = 0;
        for (k = 0; k < LOG_N; k++) {
            if (categories[n] != NULL && strcmp(categories[n], LOG_NAMES[k]) == 0) {
                mask |= 1u << k;
                found = 1;
            }
        }
        if (!found) {
            LOG_ERR(inst, "%s: unknown log category %s", fn,
                    categories[n] ? categories[n] : "(NULL)");
            st = fmi2Error;
            goto end;
        }
    }
    if (nCategories == 0) mask = LOG_DEFAULT_ON;
    if (loggingOn) inst->log_mask |= mask;
    else inst->log_mask &= ~mask;
    inst->log_mask |= (1u << LOG_ERROR) | (1u << LOG_FATAL); /* errors are always reported */
end:
    return finish(inst, st);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    return set_debug_logging((Instance *)c, loggingOn, nCategories, categories,
                             "fmi2SetDebugLogging");
}

/* fmi2Instantiate fails before an instance exists: log msg (no '%' in it) straight to the
 * host's logger and return NULL. */
static fmi2Component refuse(const fmi2CallbackFunctions *f, const char *name, const char *msg)
{
    if (f->logger) f->logger(f->componentEnvironment, name, fmi2Error, "logStatusError", msg);
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance *inst;
    size_t len;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return refuse(functions, name,
                      "fmi2Instantiate: allocateMemory and freeMemory are required");
    if (fmuType != fmi2CoSimulation)
        return refuse(functions, name,
                      "fmi2Instantiate: " MODEL_IDENTIFIER " supports co-simulation only");
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0)
        return refuse(functions, name, "fmi2Instantiate: GUID does not match " MODEL_GUID);
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    memset(inst, 0, sizeof(*inst));
    inst->cb = *functions;
    len = strlen(name);
    inst->name = (char *)functions->allocateMemory(len + 1, 1);
    if (inst->name == NULL) {
        functions->freeMemory(inst);
        return NULL;
    }
    memcpy(inst->name, name, len + 1);
    if (N_CACHE_REAL > 0) {
        inst->cache = (double *)functions->allocateMemory(COSIM_ALLOC(N_CACHE_REAL),
                                                          sizeof(double));
        if (inst->cache == NULL) {
            functions->freeMemory(inst->name);
            functions->freeMemory(inst);
            return NULL;
        }
        memset(inst->cache, 0, COSIM_ALLOC(N_CACHE_REAL) * sizeof(double)); /* empty */
    }
    find_outputs(inst);
    inst->log_mask = (1u << LOG_ERROR) | (1u << LOG_FATAL);
    if (loggingOn) inst->log_mask = LOG_DEFAULT_ON;
    set_start_values(inst);
    inst->state = ST_INSTANTIATED;
    log_msg(inst, fmi2OK, LOG_EVENTS, "fmi2Instantiate: %s instance %s", MODEL_IDENTIFIER,
            inst->name);
    return (fmi2Component)inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2CallbackFreeMemory freeMemory;
    if (inst == NULL) return;
    log_msg(inst, fmi2OK, LOG_CALLS, "fmi2FreeInstance");
    freeMemory = inst->cb.freeMemory;
    if (freeMemory == NULL) return;
    while (inst->n_states > 0) state_free(inst, (int)inst->n_states - 1);
    if (inst->states) freeMemory(inst->states);
    if (inst->name) freeMemory(inst->name);
    if (inst->cache) freeMemory(inst->cache);
    freeMemory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = fmi2OK;
    (void)toleranceDefined;
    (void)tolerance;
    if (!begin(inst, MASK_SetupExperiment, "fmi2SetupExperiment")) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && (!isfinite(stopTime)
                                                     || stopTime < startTime))) {
        LOG_ERR(inst, "fmi2SetupExperiment: invalid time interval [%g, %g]", startTime,
                stopTime);
        st = fmi2Error;
        goto end;
    }
    inst->start_time = startTime;
    inst->d.time = startTime;
    inst->stop_defined = stopTimeDefined != fmi2False;
    inst->stop_time = stopTime;
end:
    return finish(inst, st);
}

/* The mode changes that only move the state machine: fmi2Error on an illegal call in the
 * instance's state (begin), else the instance enters the state `to` and fmi2OK. */
static fmi2Status enter_state(Instance *inst, int mask, const char *fn, int to)
{
    if (!begin(inst, mask, fn)) return fmi2Error;
    inst->state = to;
    return finish(inst, fmi2OK);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = enter_state(inst, MASK_EnterInit, "fmi2EnterInitializationMode", ST_INIT);
    if (st == fmi2OK) inst->outputs_dirty = 1;
    return st;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = fmi2OK;
    if (!begin(inst, MASK_ExitInit, "fmi2ExitInitializationMode")) return fmi2Error;
    st = worst(st, require_params(inst, "fmi2ExitInitializationMode", ""));
    if (st > fmi2Warning) goto end;
    st = worst(st, from_model(model_initialize(&inst->d, inst)));
    st = worst(st, from_model(model_outputs(&inst->d, inst)));
    if (st > fmi2Warning) goto end;
    st = worst(st, check_outputs(inst, "fmi2ExitInitializationMode"));
    if (st > fmi2Warning) goto end;
    inst->outputs_dirty = 0;
    inst->state = ST_STEP_COMPLETE;
    log_msg(inst, fmi2OK, LOG_EVENTS, "initialized at t=%.17g", inst->d.time);
end:
    return finish(inst, st);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return enter_state((Instance *)c, MASK_Terminate, "fmi2Terminate", ST_TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = enter_state(inst, MASK_Reset, "fmi2Reset", ST_INSTANTIATED);
    if (st == fmi2OK) set_start_values(inst); /* values only: the state is left as entered */
    return st;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    if (inst != NULL && quick_get(inst, vr, nvr, value)) return fmi2OK;
    if (!begin(inst, MASK_Get, "fmi2GetReal")) return fmi2Error;
    return finish(inst, get_values(inst, VT_REAL, vr, nvr, value, "fmi2GetReal"));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_Get, "fmi2GetInteger")) return fmi2Error;
    return finish(inst, get_values(inst, VT_INTEGER, vr, nvr, value, "fmi2GetInteger"));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_Get, "fmi2GetBoolean")) return fmi2Error;
    return finish(inst, get_values(inst, VT_BOOLEAN, vr, nvr, value, "fmi2GetBoolean"));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (!begin(inst, MASK_Get, "fmi2GetString")) return fmi2Error;
    return finish(inst, no_strings(inst, vr, nvr, "fmi2GetString"));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    if (inst != NULL && quick_set(inst, vr, nvr, value)) return fmi2OK;
    if (!begin(inst, MASK_Set, "fmi2SetReal")) return fmi2Error;
    return finish(inst, set_values(inst, VT_REAL, vr, nvr, value, "fmi2SetReal"));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_Set, "fmi2SetInteger")) return fmi2Error;
    return finish(inst, set_values(inst, VT_INTEGER, vr, nvr, value, "fmi2SetInteger"));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_Set, "fmi2SetBoolean")) return fmi2Error;
    return finish(inst, set_values(inst, VT_BOOLEAN, vr, nvr, value, "fmi2SetBoolean"));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (!begin(inst, MASK_Set, "fmi2SetString")) return fmi2Error;
    return finish(inst, no_strings(inst, vr, nvr, "fmi2SetString"));
}

/* ---------------------------------------------------------------- FMU state */

/* The bodies of the six FMU-state entry points, of FMI 2.0 here and of FMI 3.0 in
 * fmi3_layer.c: api names the caller's functions and how it spells the state in the
 * messages, which are otherwise the same words. */
typedef struct {
    const char *get, *set, *free, *size, *serialize, *deserialize;
    const char *state; /* FMUstate (FMI 2.0), FMUState (FMI 3.0) */
} StateApi;

static const StateApi STATE_API2 = {
    "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "FMUstate"};

/* "<fn>: <prefix><state> is not a state made by this instance (<get> or <deserialize>)" */
static void not_ours(Instance *inst, const StateApi *api, const char *fn, const char *prefix,
                     const char *suffix)
{
    LOG_ERR(inst, "%s: %s%s is not a state made by this instance (%s or %s)%s", fn, prefix,
            api->state, api->get, api->deserialize, suffix);
}

static fmi2Status get_fmu_state(Instance *inst, void **state, const StateApi *api)
{
    fmi2Status st = fmi2OK;
    unsigned char *p;
    if (!begin(inst, MASK_FMUstate, api->get)) return fmi2Error;
    if (state == NULL) {
        LOG_ERR(inst, "%s: NULL %s pointer", api->get, api->state);
        st = fmi2Error;
        goto end;
    }
    if (*state != NULL && state_index(inst, *state) < 0) {
        not_ours(inst, api, api->get, "*", "");
        st = fmi2Error;
        goto end;
    }
    p = *state != NULL ? (unsigned char *)*state : state_new(inst);
    if (p == NULL) {
        LOG_ERR(inst, "%s: out of memory", api->get);
        st = fmi2Error;
        goto end;
    }
    serialize(inst, p);
    *state = p;
end:
    return finish(inst, st);
}

static fmi2Status set_fmu_state(Instance *inst, void *state, const StateApi *api)
{
    fmi2Status st = fmi2OK;
    Saved sv;
    if (!begin(inst, MASK_FMUstate, api->set)) return fmi2Error;
    if (state_index(inst, state) < 0) {
        if (state == NULL) LOG_ERR(inst, "%s: %s is NULL", api->set, api->state);
        else not_ours(inst, api, api->set, "", "");
        st = fmi2Error;
        goto end;
    }
    if (!check_state(inst, (const unsigned char *)state, SER_SIZE, &sv, api->set)) {
        st = fmi2Error;
        goto end;
    }
    commit_state(inst, &sv);
end:
    return finish(inst, st);
}

static fmi2Status free_fmu_state(Instance *inst, void **state, const StateApi *api)
{
    fmi2Status st = fmi2OK;
    int k;
    if (!begin(inst, MASK_FreeFMUstate, api->free)) return fmi2Error;
    if (state != NULL && *state != NULL) {
        k = state_index(inst, *state);
        if (k < 0) {
            not_ours(inst, api, api->free, "*", ": not freed");
            st = fmi2Error;
        } else {
            state_free(inst, k);
            *state = NULL;
        }
    }
    return finish(inst, st);
}

static fmi2Status serialized_size(Instance *inst, void *state, size_t *size,
                                  const StateApi *api)
{
    fmi2Status st = fmi2OK;
    if (!begin(inst, MASK_FMUstate, api->size)) return fmi2Error;
    if (size == NULL) {
        LOG_ERR(inst, "%s: NULL size pointer", api->size);
        st = fmi2Error;
    } else if (state_index(inst, state) < 0) {
        not_ours(inst, api, api->size, "", "");
        st = fmi2Error;
    } else {
        *size = SER_SIZE;
    }
    return finish(inst, st);
}

static fmi2Status serialize_state(Instance *inst, void *state, unsigned char *out,
                                  size_t size, const StateApi *api)
{
    fmi2Status st = fmi2OK;
    const char *why;
    if (!begin(inst, MASK_FMUstate, api->serialize)) return fmi2Error;
    if (state_index(inst, state) < 0) {
        not_ours(inst, api, api->serialize, "", "");
        st = fmi2Error;
        goto end;
    }
    why = check_bytes((const unsigned char *)state, SER_SIZE);
    if (why != NULL || out == NULL || size < SER_SIZE) {
        LOG_ERR(inst, "%s: %s", api->serialize, why ? why : "buffer NULL or too small");
        st = fmi2Error;
        goto end;
    }
    memcpy(out, state, SER_SIZE);
end:
    return finish(inst, st);
}

/* *state is an output: a handle this instance made is reused, anything else (NULL, an
 * uninitialised variable, another FMU's state) is replaced by a new state, never written to. */
static fmi2Status deserialize_state(Instance *inst, const unsigned char *bytes, size_t size,
                                    void **state, const StateApi *api)
{
    fmi2Status st = fmi2OK;
    unsigned char *p;
    Saved sv;
    if (!begin(inst, MASK_FMUstate, api->deserialize)) return fmi2Error;
    if (state == NULL) {
        LOG_ERR(inst, "%s: rejected: NULL %s", api->deserialize, api->state);
        st = fmi2Error;
        goto end;
    }
    if (!check_state(inst, bytes, size, &sv, api->deserialize)) {
        st = fmi2Error;
        goto end;
    }
    p = state_index(inst, *state) >= 0 ? (unsigned char *)*state : state_new(inst);
    if (p == NULL) {
        LOG_ERR(inst, "%s: out of memory", api->deserialize);
        st = fmi2Error;
        goto end;
    }
    memcpy(p, bytes, SER_SIZE);
    *state = p;
end:
    return finish(inst, st);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return get_fmu_state((Instance *)c, FMUstate, &STATE_API2);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    return set_fmu_state((Instance *)c, FMUstate, &STATE_API2);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return free_fmu_state((Instance *)c, FMUstate, &STATE_API2);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    return serialized_size((Instance *)c, FMUstate, size, &STATE_API2);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    return serialize_state((Instance *)c, FMUstate, (unsigned char *)serializedState, size,
                           &STATE_API2);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    return deserialize_state((Instance *)c, (const unsigned char *)serializedState, size,
                             FMUstate, &STATE_API2);
}

/* A call of a feature the FMUs do not have: fmi2Error for an illegal call in the instance's
 * state (begin); fmi2OK when the request is empty (a call of nothing); else fmi2Error,
 * logged as "<fn>: not supported (<why>)". */
static fmi2Status unsupported_call(Instance *inst, int mask, const char *fn, int empty,
                                   const char *why)
{
    if (!begin(inst, mask, fn)) return fmi2Error;
    if (empty) return finish(inst, fmi2OK);
    LOG_ERR(inst, "%s: not supported (%s)", fn, why);
    return finish(inst, fmi2Error);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return unsupported_call((Instance *)c, MASK_DirDer, "fmi2GetDirectionalDerivative", 0,
                            "providesDirectionalDerivative=false");
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    return unsupported_call((Instance *)c, MASK_SetInputDer, "fmi2SetRealInputDerivatives",
                            nvr == 0, "canInterpolateInputs=false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    return unsupported_call((Instance *)c, MASK_GetOutputDer, "fmi2GetRealOutputDerivatives",
                            nvr == 0, "maxOutputDerivativeOrder=0");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = fmi2OK;
    double t = currentCommunicationPoint, h = communicationStepSize, tol;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!begin(inst, MASK_DoStep, "fmi2DoStep")) return fmi2Error;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0) || !isfinite(t + h)) {
        LOG_ERR(inst, "fmi2DoStep: invalid communication point %g or step size %g", t, h);
        st = fmi2Error;
        goto end;
    }
    /* t + h would not be t advanced by h: equal to t (a subnormal h, or any h below half an
     * ulp of t; 0.5 * h rounds to 0 for the smallest subnormal), or rounded far from it */
    if (!(t + h > t) || !((t + h) - t >= 0.5 * h)) {
        LOG_ERR(inst, "fmi2DoStep: step size %g is below the time resolution at t=%.17g",
                h, t);
        st = fmi2Error;
        goto end;
    }
    tol = 1e-9 * (fabs(inst->d.time) > 1.0 ? fabs(inst->d.time) : 1.0);
    if (fabs(t - inst->d.time) > tol) {
        LOG_ERR(inst, "fmi2DoStep: currentCommunicationPoint %.17g does not match the "
                      "FMU time %.17g", t, inst->d.time);
        st = fmi2Error;
        goto end;
    }
    if (inst->stop_defined && t + h > inst->stop_time + 1e-9 * (fabs(inst->stop_time) + 1.0)) {
        LOG_ERR(inst, "fmi2DoStep: step to %.17g passes the stop time %.17g", t + h,
                inst->stop_time);
        st = fmi2Error;
        goto end;
    }
    /* Parameters set since the last validation (tunable ones, in Step Mode) are validated
     * before the model steps on them. The outputs at t are not computed first: no model_step
     * reads an output (model.h), and the outputs at t + h are computed and checked below. */
    if (!inst->params_ok) {
        st = worst(st, require_params(inst, "fmi2DoStep", "cannot step: "));
        if (st > fmi2Warning) goto end;
    }
    st = worst(st, from_model(model_step(&inst->d, t, h, inst)));
    inst->d.time = t + h; /* land exactly on the next communication point */
    if (st == fmi2Discard) {
        inst->state = ST_STEP_FAILED;
        goto end;
    }
    if (st > fmi2Warning) goto end;
    st = worst(st, from_model(model_outputs(&inst->d, inst)));
    if (st > fmi2Warning) goto end;
    st = worst(st, check_outputs(inst, "fmi2DoStep"));
    inst->outputs_dirty = 0;
end:
    return finish(inst, st);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_CancelStep, "fmi2CancelStep")) return fmi2Error;
    return finish(inst, fmi2Error);
}

/* The common part of the fmi2Get*Status functions: fmi2Error for an illegal call, else
 * fmi2Discard (doStep never returns fmi2Pending: no asynchronous status exists). The Real and
 * Boolean variants answer one status kind each with fmi2OK. */
static fmi2Status status_query(Instance *inst, const char *fn)
{
    return begin(inst, MASK_GetStatus, fn) ? fmi2Discard : fmi2Error;
}

/* The queries that answer no status kind: status_query's answer alone. */
#define STATUS_QUERY_ONLY(name, type)                                          \
    fmi2Status name(fmi2Component c, const fmi2StatusKind s, type *value)     \
    {                                                                          \
        (void)s;                                                               \
        (void)value;                                                           \
        return status_query((Instance *)c, #name);                             \
    }

STATUS_QUERY_ONLY(fmi2GetStatus, fmi2Status)
STATUS_QUERY_ONLY(fmi2GetIntegerStatus, fmi2Integer)
STATUS_QUERY_ONLY(fmi2GetStringStatus, fmi2String)

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = status_query(inst, "fmi2GetRealStatus");
    if (st != fmi2Discard || s != fmi2LastSuccessfulTime || value == NULL) return st;
    *value = inst->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    fmi2Status st = status_query((Instance *)c, "fmi2GetBooleanStatus");
    if (st != fmi2Discard || s != fmi2Terminated || value == NULL) return st;
    *value = fmi2False;
    return fmi2OK;
}
