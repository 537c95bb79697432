/*
 * The shared FMI 3.0 co-simulation layer, beside fmi2_layer.c, over the same model interface
 * (model.h): a model's model.c serves both versions unchanged.
 *
 * The rules are fmi2_layer.c's own: it is compiled into this translation unit, so the FMI 3.0
 * entry points below call the very functions the FMI 2.0 ones call for the state machine
 * (begin, finish and the masks), logging by category, value-reference dispatch, input
 * limits and saturation, finite values, parameter validation before use, the FMU state
 * copies and their checked serialization. Its header fmi2Functions.h is kept out (its guard
 * is defined below): the FMI 2.0 entry points are then undeclared, so -fvisibility=hidden
 * keeps them out of this library's exports (on Windows only the dllexport-marked fmi3
 * functions are exported), and fmi2_layer.c itself is not changed by FMI 3.0.
 *
 * What FMI 3.0 adds or changes here:
 * - fmi3InstantiateCoSimulation takes no memory callbacks (calloc and free are used) and a
 *   logger without the instance name: the layer's logger is a trampoline into it that
 *   undoes the FMI 2.0 escaping of '%' and '#' (FMI 3.0 messages are plain text);
 * - event mode and early return are not supported (hasEventMode="false",
 *   mightReturnEarlyFromDoStep="false" in modelDescription.xml): eventModeUsed is refused,
 *   earlyReturnAllowed is accepted and no step returns early;
 * - fmi3EnterInitializationMode takes the experiment (fmi2SetupExperiment's checks);
 * - value references are unique across types in FMI 3.0: a Real keeps its FMI 2.0 value
 *   reference, an Integer (Int32) or a Boolean gets VR3_INTEGER or VR3_BOOLEAN added to it,
 *   and the independent variable time, which FMI 3.0 requires, is VR3_TIME (read only)
 *   (cosim/fmu/fmi3.py FMI3_VR_OFFSET and FMI3_TIME_VR are the same numbers);
 * - arrays: a quantity declared as one ([[array]] in variables.toml) is one variable, its
 *   value reference its first element's; its elements are the FMI 2.0 variables, row-major
 *   (variables3.h), each under all the FMI 2.0 rules. nValues must be the number of elements
 *   of the references, else fmi3Error naming the variable and both sizes;
 * - every other function (model exchange, scheduled execution, clocks, configuration and
 *   event modes, derivatives, dependencies) is fmi3Error with a log message.
 */
#include <stdlib.h>

#include "fmi2TypesPlatform.h"
#include "fmi2FunctionTypes.h"
#define fmi2Functions_h /* the FMI 2.0 entry points stay undeclared: not exported */
#define fmi2Version "2.0"
#include "fmi2_layer.c"

#include "fmi3Functions.h"
#include "variables3.h"

#define VR3_TIME 0u /* the independent variable "time" (no declared variable has vr 0) */
#define VR3_INTEGER 1000000000u
#define VR3_BOOLEAN 2000000000u

/* The FMI 3.0 value references of the last request of one kind (fmi3GetFloat64,
 * fmi3SetFloat64), resolved into the FMI 2.0 ones of their elements (an array's, row-major):
 * a master asks for the same references at every step. Rows of constant tables only, so
 * fmi3Reset and FMU states leave it valid. n3 = 0: empty. */
typedef struct {
    size_t n3, n2;
    fmi3ValueReference vr3[COSIM_ALLOC(N_VARS)];
    fmi2ValueReference vr2[COSIM_ALLOC(N_VARS)];
} Request3;

/* One instance: the layer's Instance first (an Instance3 * is an Instance *), then the host's
 * logger and environment, which the trampoline log3 reaches through cb.componentEnvironment,
 * and the last Float64 requests. */
typedef struct {
    Instance core;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    Request3 get3, set3;
} Instance3;

typedef char vr_sizes_match[sizeof(fmi3ValueReference) == sizeof(fmi2ValueReference) ? 1 : -1];
typedef char int_sizes_match[sizeof(fmi3Int32) == sizeof(fmi2Integer) ? 1 : -1];
typedef char real_sizes_match[sizeof(fmi3Float64) == sizeof(fmi2Real) ? 1 : -1];

static fmi3Status st3(fmi2Status s) { return (fmi3Status)s; }

/* The FMI 2.0 logger the layer calls, into the FMI 3.0 host's: '%%' and '##' (escaped for an
 * FMI 2.0 logger, which takes the message as a format) become '%' and '#' again. */
static void log3(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                 fmi2String category, fmi2String message, ...)
{
    const Instance3 *in3 = (const Instance3 *)env;
    char msg[MSG_LEN];
    size_t i, j = 0;
    (void)name;
    for (i = 0; message[i] != '\0' && j + 1 < MSG_LEN; i++) {
        msg[j++] = message[i];
        if ((message[i] == '%' || message[i] == '#') && message[i + 1] == message[i]) i++;
    }
    msg[j] = '\0';
    in3->log(in3->env, (fmi3Status)status, category, msg);
}

/* ================================================================ FMI 3.0 API */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return st3(set_debug_logging((Instance *)c, loggingOn, nCategories, categories,
                                 "fmi3SetDebugLogging"));
}

/* Instantiation fails before an instance exists: msg straight to the host's logger. */
static fmi3Instance refuse3(fmi3LogMessageCallback log, fmi3InstanceEnvironment env,
                            const char *msg)
{
    if (log) log(env, fmi3Error, "logStatusError", msg);
    return NULL;
}

/* A new instance named name with the host's logger, in the Instantiated state; NULL when
 * out of memory. */
static Instance3 *new_instance(const char *name, fmi3Boolean loggingOn,
                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    Instance3 *in3 = (Instance3 *)calloc(1, sizeof(Instance3));
    Instance *inst;
    size_t len = strlen(name);
    if (in3 == NULL) return NULL;
    inst = &in3->core;
    in3->env = env;
    in3->log = log;
    inst->cb.logger = log ? log3 : NULL;
    inst->cb.allocateMemory = calloc;
    inst->cb.freeMemory = free;
    inst->cb.componentEnvironment = in3;
    inst->name = (char *)calloc(len + 1, 1);
    inst->cache = N_CACHE_REAL > 0
                  ? (double *)calloc(COSIM_ALLOC(N_CACHE_REAL), sizeof(double)) : NULL;
    if (inst->name == NULL || (N_CACHE_REAL > 0 && inst->cache == NULL)) {
        free(inst->name);
        free(inst->cache);
        free(in3);
        return NULL;
    }
    memcpy(inst->name, name, len + 1);
    find_outputs(inst);
    inst->log_mask = (1u << LOG_ERROR) | (1u << LOG_FATAL);
    if (loggingOn) inst->log_mask = LOG_DEFAULT_ON;
    set_start_values(inst);
    inst->state = ST_INSTANTIATED;
    return in3;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance3 *in3;
    const char *name = instanceName ? instanceName : "";
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* allowed, never done: mightReturnEarlyFromDoStep="false" */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate="false": never called */
    if (eventModeUsed)
        return refuse3(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: "
                       MODEL_IDENTIFIER " has no event mode (hasEventMode=false)");
    if (nRequiredIntermediateVariables > 0)
        return refuse3(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: "
                       "intermediate variables are not supported "
                       "(providesIntermediateUpdate=false)");
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0)
        return refuse3(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: "
                       "instantiationToken does not match " MODEL_GUID);
    in3 = new_instance(name, loggingOn, instanceEnvironment, logMessage);
    if (in3 == NULL) return NULL;
    log_msg(&in3->core, fmi2OK, LOG_EVENTS, "fmi3InstantiateCoSimulation: %s instance %s",
            MODEL_IDENTIFIER, in3->core.name);
    return (fmi3Instance)in3;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    return refuse3(logMessage, instanceEnvironment, "fmi3InstantiateModelExchange: "
                   MODEL_IDENTIFIER " supports co-simulation only");
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return refuse3(logMessage, instanceEnvironment, "fmi3InstantiateScheduledExecution: "
                   MODEL_IDENTIFIER " supports co-simulation only");
}

void fmi3FreeInstance(fmi3Instance c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return;
    log_msg(inst, fmi2OK, LOG_CALLS, "fmi3FreeInstance");
    while (inst->n_states > 0) state_free(inst, (int)inst->n_states - 1);
    free(inst->states);
    free(inst->name);
    free(inst->cache);
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = fmi2OK;
    (void)toleranceDefined;
    (void)tolerance;
    if (!begin(inst, MASK_EnterInit, "fmi3EnterInitializationMode")) return fmi3Error;
    if (!isfinite(startTime) || (stopTimeDefined && (!isfinite(stopTime)
                                                     || stopTime < startTime))) {
        LOG_ERR(inst, "fmi3EnterInitializationMode: invalid time interval [%g, %g]",
                startTime, stopTime);
        st = fmi2Error;
        goto end;
    }
    inst->start_time = startTime;
    inst->d.time = startTime;
    inst->stop_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTime;
    inst->state = ST_INIT;
    inst->outputs_dirty = 1;
end:
    return st3(finish(inst, st));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = fmi2OK;
    if (!begin(inst, MASK_ExitInit, "fmi3ExitInitializationMode")) return fmi3Error;
    st = worst(st, require_params(inst, "fmi3ExitInitializationMode", ""));
    if (st > fmi2Warning) goto end;
    st = worst(st, from_model(model_initialize(&inst->d, inst)));
    st = worst(st, from_model(model_outputs(&inst->d, inst)));
    if (st > fmi2Warning) goto end;
    st = worst(st, check_outputs(inst, "fmi3ExitInitializationMode"));
    if (st > fmi2Warning) goto end;
    inst->outputs_dirty = 0;
    inst->state = ST_STEP_COMPLETE; /* Step Mode: no event mode */
    log_msg(inst, fmi2OK, LOG_EVENTS, "initialized at t=%.17g", inst->d.time);
end:
    return st3(finish(inst, st));
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_Terminate, "fmi3Terminate")) return fmi3Error;
    inst->state = ST_TERMINATED;
    return st3(finish(inst, fmi2OK));
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, MASK_Reset, "fmi3Reset")) return fmi3Error;
    set_start_values(inst);
    inst->state = ST_INSTANTIATED;
    return st3(finish(inst, fmi2OK));
}

/* A function this FMU does not provide: fmi3Error with why, the instance in the Error state. */
static fmi3Status unsupported(fmi3Instance c, const char *fn, const char *why)
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, ST_ANY & ~ST_FATAL, fn)) return fmi3Error;
    LOG_ERR(inst, "%s: not supported (%s)", fn, why);
    return st3(finish(inst, fmi2Error));
}

/* ---------------------------------------------------------------- getting and setting */

/* The elements of the FMI 3.0 value reference vr3 of type type: *n FMI 2.0 value references
 * at *vr2 (an array's, row-major; a scalar's in *one), *name its FMI 3.0 name. 0 when vr3 is
 * none of that type's variables (an array's elements but the first have no FMI 3.0 one). */
static int elements(int type, fmi3ValueReference vr3, fmi2ValueReference *one,
                    const fmi2ValueReference **vr2, size_t *n, const char **name)
{
    fmi3ValueReference off = type == VT_INTEGER ? VR3_INTEGER
                             : type == VT_BOOLEAN ? VR3_BOOLEAN : 0u;
    const Var3 *a = NULL;
    int kind, k;
    if (vr3 < off || (off > 0u && vr3 - off >= VR3_INTEGER)) return 0;
    kind = var3_kind(type, vr3 - off, &a);
    if (kind > 0) {
        *vr2 = a->vr2;
        *n = a->size;
        *name = a->name;
        return 1;
    }
    k = kind < 0 ? -1 : model_lookup(type, vr3 - off);
    if (k < 0) return 0;
    *one = vr3 - off;
    *vr2 = one;
    *n = 1;
    *name = model_variable(k)->name;
    return 1;
}

/* Request vr[0 .. nvr) of type type with nValues values (with_time: the independent variable
 * may be among them): every reference known, and as many values as their elements, else it
 * is refused (0) with a message naming the variable and both sizes. When r is given and the
 * elements fit in it (time not among them), r keeps the request and its elements: 2; else 1,
 * the request to be taken a reference at a time. */
static int resolve(Instance *inst, int type, const fmi3ValueReference vr[], size_t nvr,
                   size_t nValues, int with_time, Request3 *r, const char *fn)
{
    size_t i, total = 0, big_n = 0;
    const char *big = NULL;
    int fits = r != NULL && nvr <= (size_t)COSIM_ALLOC(N_VARS);
    if (r != NULL) r->n3 = r->n2 = 0;
    if (nvr > 0 && vr == NULL) {
        LOG_ERR(inst, "%s: NULL array with nvr=%lu", fn, (unsigned long)nvr);
        return 0;
    }
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference one;
        const fmi2ValueReference *e = NULL;
        size_t n = 1;
        const char *name = "time";
        if (with_time && vr[i] == VR3_TIME) {
            fits = 0;
        } else if (!elements(type, vr[i], &one, &e, &n, &name)) {
            LOG_ERR(inst, "%s: unknown value reference %u", fn, (unsigned)vr[i]);
            return 0;
        }
        if (big == NULL || n > big_n) {
            big = name;
            big_n = n;
        }
        if (fits && total + n <= (size_t)COSIM_ALLOC(N_VARS))
            memcpy(r->vr2 + total, e, n * sizeof *e);
        else
            fits = 0;
        total += n;
    }
    if (total != nValues) {
        if (big == NULL)
            LOG_ERR(inst, "%s: %lu values given for no value references", fn,
                    (unsigned long)nValues);
        else if (nvr == 1)
            LOG_ERR(inst, "%s: %s has %lu element%s, %lu value%s given", fn, big,
                    (unsigned long)total, total == 1 ? "" : "s", (unsigned long)nValues,
                    nValues == 1 ? "" : "s");
        else
            LOG_ERR(inst, "%s: %lu values given for %lu variables of %lu elements (%s has "
                    "%lu)", fn, (unsigned long)nValues, (unsigned long)nvr,
                    (unsigned long)total, big, (unsigned long)big_n);
        return 0;
    }
    if (!fits) return 1;
    if (nvr > 0) memcpy(r->vr3, vr, nvr * sizeof vr[0]);
    r->n3 = nvr;
    r->n2 = total;
    return 2;
}

/* r holds this request (every reference compared) with nValues elements. */
static int cached(const Request3 *r, const fmi3ValueReference vr[], size_t nvr, size_t nValues)
{
    size_t i;
    if (r->n3 != nvr || r->n2 != nValues || nvr == 0 || vr == NULL) return 0;
    for (i = 0; i < nvr; i++)
        if (r->vr3[i] != vr[i]) return 0;
    return 1;
}

/* A resolved request taken a reference at a time: each one's elements through get_values or
 * set_values (Real), the time read from the instance. */
static fmi2Status by_reference(Instance *inst, const fmi3ValueReference vr[], size_t nvr,
                               double *values, int set, const char *fn)
{
    fmi2Status st = fmi2OK;
    size_t i, at = 0;
    for (i = 0; i < nvr && st <= fmi2Warning; i++) {
        fmi2ValueReference one;
        const fmi2ValueReference *e = NULL;
        size_t n = 1;
        const char *name;
        if (!set && vr[i] == VR3_TIME) {
            if (values != NULL) values[at] = inst->d.time;
        } else {
            (void)elements(VT_REAL, vr[i], &one, &e, &n, &name); /* known: resolved */
            st = worst(st, set ? set_values(inst, VT_REAL, e, n, values + at, fn)
                               : get_values(inst, VT_REAL, e, n, values + at, fn));
        }
        at += n;
    }
    return st;
}

/* fmi3GetFloat64 (set = 0) and fmi3SetFloat64: a request equal to the last one of its kind
 * reuses its elements and may take fmi2GetReal's / fmi2SetReal's quick path; any other is
 * resolved, its size checked, and its elements go the full FMI 2.0 way, every rule applied to
 * each element, with fmi2_layer.c's messages. */
static fmi3Status float64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          double *values, size_t nValues, int set)
{
    Instance3 *in3 = (Instance3 *)c;
    Instance *inst = (Instance *)c;
    const char *fn = set ? "fmi3SetFloat64" : "fmi3GetFloat64";
    Request3 *r;
    int how;
    if (in3 != NULL) {
        /* The quick path. A kept request of scalars only (as many elements as references:
         * its FMI 2.0 references are its FMI 3.0 ones) is the one fmi2_layer.c keeps too,
         * and quick_get / quick_set compare every reference with it; one with arrays is
         * compared here, and its elements go there. */
        const fmi2ValueReference *v2;
        r = set ? &in3->set3 : &in3->get3;
        v2 = r->n2 == r->n3 ? (const fmi2ValueReference *)vr : r->vr2;
        if (nValues == r->n2 && (r->n2 == r->n3 ? nvr == r->n3 : cached(r, vr, nvr, nValues))
            && (set ? quick_set(inst, v2, nValues, values) : quick_get(inst, v2, nValues, values)))
            return fmi3OK;
    }
    if (!begin(inst, set ? MASK_Set : MASK_Get, fn)) return fmi3Error;
    r = set ? &in3->set3 : &in3->get3;
    how = cached(r, vr, nvr, nValues) ? 2 : resolve(inst, VT_REAL, vr, nvr, nValues, !set, r, fn);
    if (how == 0) return st3(finish(inst, fmi2Error));
    if (how == 1) return st3(finish(inst, by_reference(inst, vr, nvr, values, set, fn)));
    return st3(finish(inst, set ? set_values(inst, VT_REAL, r->vr2, r->n2, values, fn)
                                : get_values(inst, VT_REAL, r->vr2, r->n2, values, fn)));
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    return float64(c, vr, nvr, values, nValues, 0);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    return float64(c, vr, nvr, (double *)values, nValues, 1);
}

/* Int32 or Boolean values of fmi3Get/SetInt32, fmi3Get/SetBoolean: resolved and their size
 * checked, then an element at a time through get_values / set_values (the FMI 2.0 path). */
static fmi3Status typed(fmi3Instance c, int type, const fmi3ValueReference vr[], size_t nvr,
                        void *values, size_t nValues, int set, const char *fn)
{
    Instance *inst = (Instance *)c;
    size_t i, j, at = 0;
    fmi2Status st = fmi2OK;
    if (!begin(inst, set ? MASK_Set : MASK_Get, fn)) return fmi3Error;
    if (!resolve(inst, type, vr, nvr, nValues, 0, NULL, fn)) return st3(finish(inst, fmi2Error));
    if (nValues > 0 && values == NULL) {
        LOG_ERR(inst, "%s: NULL array with nvr=%lu", fn, (unsigned long)nvr);
        return st3(finish(inst, fmi2Error));
    }
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference one;
        const fmi2ValueReference *e = NULL;
        size_t n = 0;
        const char *name;
        (void)elements(type, vr[i], &one, &e, &n, &name); /* known: resolved */
        for (j = 0; j < n; j++, at++) {
            fmi2Integer x = 0;
            if (set)
                x = type == VT_INTEGER ? (fmi2Integer)((const fmi3Int32 *)values)[at]
                    : (((const fmi3Boolean *)values)[at] ? fmi2True : fmi2False);
            st = worst(st, set ? set_values(inst, type, &e[j], 1, &x, fn)
                               : get_values(inst, type, &e[j], 1, &x, fn));
            if (st > fmi2Warning) return st3(finish(inst, st));
            if (set) continue;
            if (type == VT_INTEGER) ((fmi3Int32 *)values)[at] = (fmi3Int32)x;
            else ((fmi3Boolean *)values)[at] = x != fmi2False;
        }
    }
    return st3(finish(inst, st));
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    return typed(c, VT_INTEGER, vr, nvr, values, nValues, 0, "fmi3GetInt32");
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    return typed(c, VT_INTEGER, vr, nvr, (void *)values, nValues, 1, "fmi3SetInt32");
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues)
{
    return typed(c, VT_BOOLEAN, vr, nvr, values, nValues, 0, "fmi3GetBoolean");
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    return typed(c, VT_BOOLEAN, vr, nvr, (void *)values, nValues, 1,
                 "fmi3SetBoolean");
}

/* A type without variables: every value reference is unknown. */
static fmi3Status absent(fmi3Instance c, int mask, const fmi3ValueReference vr[], size_t nvr,
                         const char *fn, const char *type)
{
    Instance *inst = (Instance *)c;
    if (!begin(inst, mask, fn)) return fmi3Error;
    if (nvr == 0) return st3(finish(inst, fmi2OK));
    LOG_ERR(inst, "%s: unknown value reference %u (no %s variables)", fn,
            vr ? (unsigned)vr[0] : 0u, type);
    return st3(finish(inst, fmi2Error));
}

/* The types without variables. */
#define ABSENT_GET(Name, T)                                                                  \
    fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,     \
                             T values[], size_t nValues)                                     \
    {                                                                                        \
        (void)values; (void)nValues;                                                         \
        return absent(c, MASK_Get, vr, nvr, "fmi3Get" #Name, #Name);                         \
    }
#define ABSENT_SET(Name, T)                                                                  \
    fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,     \
                             const T values[], size_t nValues)                               \
    {                                                                                        \
        (void)values; (void)nValues;                                                         \
        return absent(c, MASK_Set, vr, nvr, "fmi3Set" #Name, #Name);                         \
    }
#define ABSENT(Name, T) ABSENT_GET(Name, T) ABSENT_SET(Name, T)

ABSENT(Float32, fmi3Float32)
ABSENT(Int8, fmi3Int8)
ABSENT(UInt8, fmi3UInt8)
ABSENT(Int16, fmi3Int16)
ABSENT(UInt16, fmi3UInt16)
ABSENT(UInt32, fmi3UInt32)
ABSENT(Int64, fmi3Int64)
ABSENT(UInt64, fmi3UInt64)
ABSENT(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return absent(c, MASK_Get, vr, nvr, "fmi3GetBinary", "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return absent(c, MASK_Set, vr, nvr, "fmi3SetBinary", "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)values;
    return absent(c, MASK_Get, vr, nvr, "fmi3GetClock", "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)values;
    return absent(c, MASK_Set, vr, nvr, "fmi3SetClock", "Clock");
}

/* ---------------------------------------------------------------- FMU state */

/* The bodies are the FMI 2.0 layer's (get_fmu_state ...), with these names in the messages. */
static const StateApi STATE_API3 = {
    "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState", "fmi3DeserializeFMUState", "FMUState"};

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    return st3(get_fmu_state((Instance *)c, FMUState, &STATE_API3));
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    return st3(set_fmu_state((Instance *)c, FMUState, &STATE_API3));
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    return st3(free_fmu_state((Instance *)c, FMUState, &STATE_API3));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    return st3(serialized_size((Instance *)c, FMUState, size, &STATE_API3));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    return st3(serialize_state((Instance *)c, FMUState, serializedState, size, &STATE_API3));
}

/* FMUState is an output: a handle this instance made is reused, anything else is replaced
 * by a new state, never written to (as fmi2DeSerializeFMUstate). */
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    return st3(deserialize_state((Instance *)c, serializedState, size, FMUState,
                                 &STATE_API3));
}

/* ---------------------------------------------------------------- co-simulation */

/* fmi2DoStep's checks of a step from t by h at the instance's time (and stop time). */
static int step_ok(Instance *inst, double t, double h, const char *fn)
{
    double tol = 1e-9 * (fabs(inst->d.time) > 1.0 ? fabs(inst->d.time) : 1.0);
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0) || !isfinite(t + h)) {
        LOG_ERR(inst, "%s: invalid communication point %g or step size %g", fn, t, h);
        return 0;
    }
    if (!(t + h > t) || !((t + h) - t >= 0.5 * h)) {
        LOG_ERR(inst, "%s: step size %g is below the time resolution at t=%.17g", fn, h, t);
        return 0;
    }
    if (fabs(t - inst->d.time) > tol) {
        LOG_ERR(inst, "%s: currentCommunicationPoint %.17g does not match the FMU time %.17g",
                fn, t, inst->d.time);
        return 0;
    }
    if (inst->stop_defined && t + h > inst->stop_time + 1e-9 * (fabs(inst->stop_time) + 1.0)) {
        LOG_ERR(inst, "%s: step to %.17g passes the stop time %.17g", fn, t + h,
                inst->stop_time);
        return 0;
    }
    return 1;
}

/* One step from t by h, as fmi2DoStep takes it (the checks done by the caller). */
static fmi2Status step(Instance *inst, double t, double h, const char *fn)
{
    fmi2Status st = fmi2OK;
    if (!inst->params_ok) {
        st = worst(st, require_params(inst, fn, "cannot step: "));
        if (st > fmi2Warning) return st;
    }
    st = worst(st, from_model(model_step(&inst->d, t, h, inst)));
    inst->d.time = t + h; /* land exactly on the next communication point */
    if (st == fmi2Discard) {
        inst->state = ST_STEP_FAILED;
        return st;
    }
    if (st > fmi2Warning) return st;
    st = worst(st, from_model(model_outputs(&inst->d, inst)));
    if (st > fmi2Warning) return st;
    st = worst(st, check_outputs(inst, fn));
    inst->outputs_dirty = 0;
    return st;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Instance *inst = (Instance *)c;
    fmi2Status st = fmi2Error;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!begin(inst, MASK_DoStep, "fmi3DoStep")) return fmi3Error;
    if (step_ok(inst, currentCommunicationPoint, communicationStepSize, "fmi3DoStep"))
        st = step(inst, currentCommunicationPoint, communicationStepSize, "fmi3DoStep");
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->d.time;
    return st3(finish(inst, st));
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    Instance *inst = (Instance *)c;
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (!begin(inst, MASK_GetOutputDer, "fmi3GetOutputDerivatives")) return fmi3Error;
    if (nvr == 0) return st3(finish(inst, fmi2OK));
    LOG_ERR(inst, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return st3(finish(inst, fmi2Error));
}

/* ---------------------------------------------------------------- not provided */

#define NO_EVENTS "hasEventMode=false"
#define CS_ONLY "co-simulation only"
#define NO_CLOCKS "no clocks"

/* Marks its arguments used (the stubs below ignore all but the instance). */
static void ignored(int n, ...) { (void)n; }

/* fmi3<Name><params>: fmi3Error with why, the instance in the Error state; `...` are the
 * parameters besides the instance. */
#define NOT_PROVIDED(Name, params, why, ...)                                                 \
    fmi3Status fmi3##Name params                                                             \
    {                                                                                        \
        ignored(0, __VA_ARGS__);                                                             \
        return unsupported(c, "fmi3" #Name, why);                                            \
    }

NOT_PROVIDED(EnterEventMode, (fmi3Instance c), NO_EVENTS, 0)
NOT_PROVIDED(EnterStepMode, (fmi3Instance c), NO_EVENTS, 0)
NOT_PROVIDED(EnterConfigurationMode, (fmi3Instance c), "no structural parameters", 0)
NOT_PROVIDED(ExitConfigurationMode, (fmi3Instance c), "no structural parameters", 0)
NOT_PROVIDED(GetNumberOfVariableDependencies, (fmi3Instance c, fmi3ValueReference
             valueReference, size_t *nDependencies), "providesPerElementDependencies=false",
             valueReference, nDependencies)
NOT_PROVIDED(GetVariableDependencies, (fmi3Instance c, fmi3ValueReference dependent, size_t
             elementIndicesOfDependent[], fmi3ValueReference independents[], size_t
             elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t
             nDependencies), "providesPerElementDependencies=false", dependent,
             elementIndicesOfDependent, independents, elementIndicesOfIndependents,
             dependencyKinds, nDependencies)
NOT_PROVIDED(GetDirectionalDerivative, (fmi3Instance c, const fmi3ValueReference unknowns[],
             size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const
             fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),
             "providesDirectionalDerivatives=false", unknowns, nUnknowns, knowns, nKnowns, seed,
             nSeed, sensitivity, nSensitivity)
NOT_PROVIDED(GetAdjointDerivative, (fmi3Instance c, const fmi3ValueReference unknowns[], size_t
             nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64
             seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),
             "providesAdjointDerivatives=false", unknowns, nUnknowns, knowns, nKnowns, seed,
             nSeed, sensitivity, nSensitivity)
NOT_PROVIDED(GetIntervalDecimal, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
             fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]), NO_CLOCKS, vr, nvr,
             intervals, qualifiers)
NOT_PROVIDED(GetIntervalFraction, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
             fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier
             qualifiers[]), NO_CLOCKS, vr, nvr, counters, resolutions, qualifiers)
NOT_PROVIDED(GetShiftDecimal, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
             fmi3Float64 shifts[]), NO_CLOCKS, vr, nvr, shifts)
NOT_PROVIDED(GetShiftFraction, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
             fmi3UInt64 counters[], fmi3UInt64 resolutions[]), NO_CLOCKS, vr, nvr, counters,
             resolutions)
NOT_PROVIDED(SetIntervalDecimal, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
             const fmi3Float64 intervals[]), NO_CLOCKS, vr, nvr, intervals)
NOT_PROVIDED(SetIntervalFraction, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
             const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), NO_CLOCKS, vr, nvr,
             counters, resolutions)
NOT_PROVIDED(SetShiftDecimal, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const
             fmi3Float64 shifts[]), NO_CLOCKS, vr, nvr, shifts)
NOT_PROVIDED(SetShiftFraction, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const
             fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), NO_CLOCKS, vr, nvr,
             counters, resolutions)
NOT_PROVIDED(EvaluateDiscreteStates, (fmi3Instance c), "providesEvaluateDiscreteStates=false",
             0)
NOT_PROVIDED(UpdateDiscreteStates, (fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
             fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
             fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
             fmi3Float64 *nextEventTime), NO_EVENTS, discreteStatesNeedUpdate,
             terminateSimulation, nominalsOfContinuousStatesChanged,
             valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime)
NOT_PROVIDED(EnterContinuousTimeMode, (fmi3Instance c), CS_ONLY, 0)
NOT_PROVIDED(CompletedIntegratorStep, (fmi3Instance c, fmi3Boolean
             noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode, fmi3Boolean
             *terminateSimulation), CS_ONLY, noSetFMUStatePriorToCurrentPoint, enterEventMode,
             terminateSimulation)
NOT_PROVIDED(SetTime, (fmi3Instance c, fmi3Float64 time), CS_ONLY, time)
NOT_PROVIDED(SetContinuousStates, (fmi3Instance c, const fmi3Float64 continuousStates[], size_t
             nContinuousStates), CS_ONLY, continuousStates, nContinuousStates)
NOT_PROVIDED(GetContinuousStateDerivatives, (fmi3Instance c, fmi3Float64 derivatives[], size_t
             nContinuousStates), CS_ONLY, derivatives, nContinuousStates)
NOT_PROVIDED(GetEventIndicators, (fmi3Instance c, fmi3Float64 eventIndicators[], size_t
             nEventIndicators), CS_ONLY, eventIndicators, nEventIndicators)
NOT_PROVIDED(GetContinuousStates, (fmi3Instance c, fmi3Float64 continuousStates[], size_t
             nContinuousStates), CS_ONLY, continuousStates, nContinuousStates)
NOT_PROVIDED(GetNominalsOfContinuousStates, (fmi3Instance c, fmi3Float64 nominals[], size_t
             nContinuousStates), CS_ONLY, nominals, nContinuousStates)
NOT_PROVIDED(GetNumberOfEventIndicators, (fmi3Instance c, size_t *nEventIndicators), CS_ONLY,
             nEventIndicators)
NOT_PROVIDED(GetNumberOfContinuousStates, (fmi3Instance c, size_t *nContinuousStates), CS_ONLY,
             nContinuousStates)
NOT_PROVIDED(ActivateModelPartition, (fmi3Instance c, fmi3ValueReference clockReference,
             fmi3Float64 activationTime), CS_ONLY, clockReference, activationTime)
