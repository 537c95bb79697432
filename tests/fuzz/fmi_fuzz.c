/*
 * A seeded random FMI call-sequence fuzzer for one FMU, compiled together with the FMU's
 * own sources (from its sources/ folder) and built with -fsanitize=address,undefined by
 * tests/test_fmu_fuzz.py. One generator of call sequences serves both FMI versions: it calls
 * the FMU through the call table below (x_*), which is FMI 2.0 (fmi2_layer.c, model.c,
 * variables.c) by default and FMI 3.0 (fmi3_layer.c, model.c, variables.c) with -DFUZZ_FMI3.
 *
 *   fmi_fuzz CALLS SEED [SECONDS_PER_CALL]
 *
 * The variables are discovered from the generated variable table (model_variable), so the
 * harness knows nothing about the model. Each call is one FMI function on one of up to three
 * live instances, chosen at random, legal or not, with legal, extreme, non-finite and garbage
 * arguments: value references known and unknown, NULL pointers, tiny, huge and non-finite
 * times and steps, FMU states of this instance, of another instance and uninitialised
 * handles, serialized states bit-flipped or crafted (a field set to an extreme value and the
 * FNV-1a checksum recomputed, as an attacker would). With FMI 3.0 it also calls what FMI 2.0
 * lacks: the value references of time, Integers and Booleans (FMI 3.0's own), nValues other
 * than the number of value references, and the functions the layer refuses (event and
 * configuration modes, clocks, model exchange, the types without variables).
 *
 * It fails (exit 2, one line starting VIOLATION) when a Get of every Real returns OK or
 * Warning with a non-finite value, when DoStep returns OK but the FMU's time is not the step's
 * end, when a call answers OK with an FMU state this instance has not made (or has freed),
 * when a call the layer must refuse answers anything but Error, when the logger gets a NULL
 * message, or when one call takes longer than SECONDS_PER_CALL (default 2; an endless call is
 * stopped by an alarm, exit 3). The sanitizers abort on any report. At the end it prints one
 * summary line of counts.
 */
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#ifdef FUZZ_FMI3
#include "fmi3Functions.h"
#include "model.h"
#include "variables3.h" /* the FMU's arrays: var3_kind */
#else
#include "fmi2Functions.h"
#endif
#include "model.h"

#define MAX_INST 3
#define MAX_STATES 8
#define MAX_LIVE 1024 /* the states of one instance the harness keeps track of */
#define SER_HEADER 76 /* the layer's header: see fmu_src/shared/fmi2_layer.c */
#define OFF_STATE 44
#define OFF_TIME 68

/* What both versions share: value references are unsigned int, statuses 0 (OK) to 4
 * (Fatal), instances and FMU states are pointers. */
typedef unsigned int Vr;
typedef int Status;
enum { S_OK = 0, S_WARNING = 1, S_ERROR = 3 };

/* ---------------------------------------------------------------- random numbers */

typedef struct {
    uint64_t s;
} Rng;

static uint64_t next(Rng *r)
{
    uint64_t z = (r->s += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}
static int below(Rng *r, int n) { return (int)(next(r) % (uint64_t)n); }
static double unit(Rng *r) { return (double)(next(r) >> 11) * (1.0 / 9007199254740992.0); }
static int chance(Rng *r, double p) { return unit(r) < p; }

/* A Real value: mostly plausible, often extreme or not a number at all. */
static double any_real(Rng *r, const VarInfo *v)
{
    double lo = v && v->min > -HUGE_VAL ? v->min : -1e3, hi = v && v->max < HUGE_VAL ? v->max : 1e3;
    switch (below(r, 14)) {
    case 0: return NAN;
    case 1: return below(r, 2) ? HUGE_VAL : -HUGE_VAL;
    case 2: return below(r, 2) ? 1.7976931348623157e308 : -1.7976931348623157e308;
    case 3: return below(r, 2) ? 4.9e-324 : -1e-300;
    case 4: return 0.0;
    case 5: return (below(r, 2) ? 1.0 : -1.0) * pow(10.0, -320.0 + 628.0 * unit(r));
    case 6: return lo;
    case 7: return hi;
    case 8: return hi + (fabs(hi) + 1.0) * 1e-9;
    case 9: return lo - (fabs(lo) + 1.0) * 1e-9;
    default:
        if (v && v->has_start && chance(r, 0.5)) return v->start * (1.0 + 0.2 * (unit(r) - 0.5));
        return lo + (hi - lo) * unit(r);
    }
}

static int any_int(Rng *r, const VarInfo *v)
{
    switch (below(r, 10)) {
    case 0: return 2147483647;
    case 1: return -2147483647 - 1;
    case 2: return -1;
    case 3: return 0;
    case 4: return 1;
    case 5: return (int)(next(r) & 0x7fffffff);
    case 6: return below(r, 2000000) - 1000000;
    default:
        if (v && v->has_start) return (int)v->start + below(r, 5) - 2;
        return below(r, 10);
    }
}

/* A step size: mostly ordinary, sometimes tiny, huge, zero, negative or not a number. */
static double any_step(Rng *r)
{
    switch (below(r, 16)) {
    case 0: return 0.0;
    case 1: return -1e-3;
    case 2: return NAN;
    case 3: return HUGE_VAL;
    case 4: return 1e-300;
    case 5: return 4.9e-324 * (double)(1 + below(r, 4)); /* the smallest subnormals */
    case 6: return 1e308;
    case 7: return pow(10.0, -18.0 + 22.0 * unit(r));
    case 8: return 1e-4;
    case 9: return 5e-3;
    default: return 1e-3;
    }
}

/* ---------------------------------------------------------------- host side */

typedef struct {
    void *c;
    void *states[MAX_STATES];        /* handles obtained from this instance (or junk) */
    double t;                        /* our idea of the FMU's time */
    Vr set_vr[4];                    /* the last SetReal request, which a master repeats */
    int set_n;
    void *live[MAX_LIVE];            /* the states this instance has made and not freed */
    int n_live, untracked;           /* untracked: more than MAX_LIVE, no more checks */
} Inst;

typedef struct {
    Rng rng;
    Inst inst[MAX_INST];
    int n_inst;
#ifndef FUZZ_FMI3
    fmi2CallbackFunctions cb;
#endif
    unsigned char junk[4096];        /* "uninitialised" handles point in here */
    char log[1024];
    int bad_log;                     /* the logger got a NULL message or category */
    long calls, ok, errors, steps, sets, crafted, refused_crafted, instances, refusals;
    double worst_call;
    double call_limit;
} Fuzz;

static const char *volatile g_current = "start"; /* for the alarm message only */

static void on_alarm(int sig)
{
    static const char msg[] = "HANG: a call did not return within the alarm: ";
    (void)sig;
    if (write(2, msg, sizeof msg - 1) < 0) _exit(3);
    if (write(2, g_current, strlen(g_current)) < 0) _exit(3);
    if (write(2, "\n", 1) < 0) _exit(3);
    _exit(3);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void violation(Fuzz *f, long call, const char *what)
{
    printf("VIOLATION at call %ld: %s (last log: %s)\n", call, what, f->log);
    fflush(stdout);
    exit(2);
}

/* ================================================================ the call table */

#ifdef FUZZ_FMI3

#define FMI "fmi3"
#define VR_INTEGER 1000000000u /* fmu_src/shared/fmi3_layer.c VR3_*, cosim/fmu/fmi3.py */
#define VR_BOOLEAN 2000000000u
#define VR_TIME 0u

/* A logger as an FMI 3.0 host writes it: the message is plain text. */
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    Fuzz *f = (Fuzz *)env;
    (void)status;
    if (f == NULL) return;
    if (message == NULL || category == NULL) {
        f->bad_log = 1;
        return;
    }
    snprintf(f->log, sizeof f->log, "%s", message);
}

/* kind 0: a wrong token; 1: what this FMU refuses (model exchange, scheduled execution,
 * event mode, intermediate variables); 2: NULL name and resource path, logging on; else
 * name. A NULL logger now and then. */
static void *x_instantiate(Fuzz *f, const char *name, int kind, int loggingOn)
{
    fmi3LogMessageCallback log = chance(&f->rng, 0.05) ? NULL : logger;
    fmi3ValueReference req[1] = {1};
    if (kind == 0)
        return fmi3InstantiateCoSimulation("x", "{not-the-guid}", "", 0, 0, 0, 0, NULL, 0, f,
                                           log, NULL);
    if (kind == 1) {
        switch (below(&f->rng, 4)) {
        case 0: return fmi3InstantiateModelExchange("x", MODEL_GUID, "", 0, 0, f, log);
        case 1:
            return fmi3InstantiateScheduledExecution("x", MODEL_GUID, "", 0, 0, f, log, NULL,
                                                     NULL, NULL);
        case 2:
            return fmi3InstantiateCoSimulation("x", MODEL_GUID, "", 0, 0, 1, 0, NULL, 0, f,
                                               log, NULL);
        default:
            return fmi3InstantiateCoSimulation("x", MODEL_GUID, "", 0, 0, 0, 1, req, 1, f, log,
                                               NULL);
        }
    }
    if (kind == 2)
        return fmi3InstantiateCoSimulation(NULL, MODEL_GUID, NULL, 0, 1, 0, 0, NULL, 0, f, log,
                                           NULL);
    return fmi3InstantiateCoSimulation(name, MODEL_GUID, "", 0, loggingOn != 0, 0,
                                       below(&f->rng, 2), NULL, 0, f, log, NULL);
}
/* SetupExperiment's arguments go to EnterInitializationMode in FMI 3.0. */
static Status x_setup(void *c, int tol_defined, double tol, double start, int stop_defined,
                      double stop)
{
    return fmi3EnterInitializationMode(c, tol_defined != 0, tol, start, stop_defined != 0,
                                       stop);
}
static Status x_enter_init(void *c) { return fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0); }
static void x_legal_init(void *c, double t0) { fmi3EnterInitializationMode(c, 0, 0.0, t0, 0, 0.0); }
static Status x_get_bool(void *c, const Vr vr[], size_t n, int v[])
{
    fmi3Boolean b[4] = {0};
    Status st = fmi3GetBoolean(c, vr, n, n <= 4 ? b : NULL, n);
    size_t k;
    for (k = 0; k < n && k < 4; k++) v[k] = b[k];
    return st;
}
static Status x_set_bool(void *c, const Vr vr[], size_t n, const int v[])
{
    fmi3Boolean b[4];
    size_t k;
    for (k = 0; k < n && k < 4; k++) b[k] = v[k] != 0;
    return fmi3SetBoolean(c, vr, n, n <= 4 ? b : NULL, n);
}
/* *last: the lastSuccessfulTime DoStep answers; the other outputs must all be false. */
static Status x_do_step(Fuzz *f, void *c, double t, double h, int no_set, double *last,
                        int *flags)
{
    fmi3Boolean ev = 1, term = 1, early = 1;
    int null_outputs = chance(&f->rng, 0.05);
    Status st = fmi3DoStep(c, t, h, no_set != 0, null_outputs ? NULL : &ev,
                           null_outputs ? NULL : &term, null_outputs ? NULL : &early,
                           null_outputs ? NULL : last);
    *flags = null_outputs ? 0 : ev || term || early;
    return st;
}
/* The FMU's time: the independent variable. */
static Status x_time(void *c, double *t)
{
    fmi3ValueReference vr = VR_TIME;
    return fmi3GetFloat64(c, &vr, 1, t, 1);
}
#else /* FMI 2.0 */

#define FMI "fmi2"
#define VR_INTEGER 0u
#define VR_BOOLEAN 0u

/* A logger as a real host writes it: the message is a format string. */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    Fuzz *f = (Fuzz *)env;
    va_list ap;
    (void)name;
    (void)status;
    if (f == NULL) return;
    if (message == NULL || category == NULL) {
        f->bad_log = 1;
        return;
    }
    va_start(ap, message);
    vsnprintf(f->log, sizeof f->log, message, ap);
    va_end(ap);
}

/* kind 0: a wrong GUID; 1: model exchange; 2: NULL name and resource location, logging on;
 * else name. */
static void *x_instantiate(Fuzz *f, const char *name, int kind, int loggingOn)
{
    if (kind == 0) return fmi2Instantiate("x", fmi2CoSimulation, "{not-the-guid}", "", &f->cb, 0, 0);
    if (kind == 1) return fmi2Instantiate("x", fmi2ModelExchange, MODEL_GUID, "", &f->cb, 0, 0);
    if (kind == 2) return fmi2Instantiate(NULL, fmi2CoSimulation, MODEL_GUID, NULL, &f->cb, 0, 1);
    return fmi2Instantiate(name, fmi2CoSimulation, MODEL_GUID, "", &f->cb, 0, loggingOn);
}
static Status x_setup(void *c, int tol_defined, double tol, double start, int stop_defined,
                      double stop)
{
    return fmi2SetupExperiment(c, tol_defined, tol, start, stop_defined, stop);
}
static Status x_enter_init(void *c) { return fmi2EnterInitializationMode(c); }
static void x_legal_init(void *c, double t0)
{
    fmi2SetupExperiment(c, 0, 0.0, t0, 0, 0.0);
    fmi2EnterInitializationMode(c);
}
static Status x_get_bool(void *c, const Vr vr[], size_t n, int v[])
{
    return fmi2GetBoolean(c, vr, n, v);
}
static Status x_set_bool(void *c, const Vr vr[], size_t n, const int v[])
{
    return fmi2SetBoolean(c, vr, n, v);
}
static Status x_do_step(Fuzz *f, void *c, double t, double h, int no_set, double *last,
                        int *flags)
{
    (void)f;
    (void)last; /* fmi2DoStep answers no time: x_time asks for it */
    *flags = 0;
    return fmi2DoStep(c, t, h, no_set);
}
static Status x_time(void *c, double *t)
{
    return fmi2GetRealStatus(c, fmi2LastSuccessfulTime, t);
}
#endif

/* The calls whose arguments are the same in both versions, CALL(fmi2 name, fmi3 name), but
 * for FMI 3.0's count of values (NVALUES: as many as value references). */
#ifdef FUZZ_FMI3
#define CALL(name2, name3) fmi3##name3
#define NVALUES(n) , n
typedef fmi3Byte Byte;
#else
#define CALL(name2, name3) fmi2##name2
#define NVALUES(n)
typedef fmi2Byte Byte;
#endif

static void x_free_instance(void *c) { CALL(FreeInstance, FreeInstance)(c); }
static Status x_set_debug_logging(void *c, int on, size_t n, const char *const cats[])
{
    return CALL(SetDebugLogging, SetDebugLogging)(c, on, n, cats);
}
static Status x_exit_init(void *c)
{
    return CALL(ExitInitializationMode, ExitInitializationMode)(c);
}
#ifdef FUZZ_FMI3
/* The number of values of FMI 3.0 Real reference vr: an array's elements, else 1 (a scalar,
 * the time, or an unknown reference, which the layer refuses whatever the count). */
static size_t size3(Vr vr)
{
    const Var3 *a = NULL;
    return var3_kind(VT_REAL, vr, &a) > 0 ? a->size : 1u;
}

static size_t values3(const Vr vr[], size_t n)
{
    size_t k, total = 0;
    for (k = 0; vr != NULL && k < n; k++) total += size3(vr[k]);
    return total;
}

/* One value per reference for the harness, as many as its elements for the FMU: an array
 * gets its reference's value in every element, and reads back as its first non-finite
 * element, else its first (so that check_get sees any non-finite one). */
static Status x_get_real(void *c, const Vr vr[], size_t n, double v[])
{
    size_t total = values3(vr, n), k, j, at = 0;
    double *buf = (double *)calloc(total + 1, sizeof(double));
    Status st;
    if (buf == NULL) return S_ERROR;
    st = fmi3GetFloat64(c, vr, n, v == NULL ? NULL : buf, total);
    for (k = 0; v != NULL && vr != NULL && k < n; k++) {
        size_t m = size3(vr[k]);
        v[k] = buf[at];
        for (j = 0; j < m; j++)
            if (!isfinite(buf[at + j])) v[k] = buf[at + j];
        at += m;
    }
    free(buf);
    return st;
}
static Status x_set_real(void *c, const Vr vr[], size_t n, const double v[])
{
    size_t total = values3(vr, n), k, j, at = 0;
    double *buf = (double *)calloc(total + 1, sizeof(double));
    Status st;
    if (buf == NULL) return S_ERROR;
    for (k = 0; v != NULL && vr != NULL && k < n; k++)
        for (j = size3(vr[k]); j > 0; j--) buf[at++] = v[k];
    st = fmi3SetFloat64(c, vr, n, v == NULL ? NULL : buf, total);
    free(buf);
    return st;
}
#else
static Status x_get_real(void *c, const Vr vr[], size_t n, double v[])
{
    return fmi2GetReal(c, vr, n, v);
}
static Status x_set_real(void *c, const Vr vr[], size_t n, const double v[])
{
    return fmi2SetReal(c, vr, n, v);
}
#endif
static Status x_get_int(void *c, const Vr vr[], size_t n, int v[])
{
    return CALL(GetInteger, GetInt32)(c, vr, n, v NVALUES(n));
}
static Status x_set_int(void *c, const Vr vr[], size_t n, const int v[])
{
    return CALL(SetInteger, SetInt32)(c, vr, n, v NVALUES(n));
}
static Status x_get_string(void *c, const Vr vr[], size_t n, const char *v[])
{
    return CALL(GetString, GetString)(c, vr, n, v NVALUES(n));
}
static Status x_set_string(void *c, const Vr vr[], size_t n, const char *const v[])
{
    return CALL(SetString, SetString)(c, vr, n, v NVALUES(n));
}
static Status x_terminate(void *c) { return CALL(Terminate, Terminate)(c); }
static Status x_reset(void *c) { return CALL(Reset, Reset)(c); }
static Status x_get_state(void *c, void **s) { return CALL(GetFMUstate, GetFMUState)(c, s); }
static Status x_set_state(void *c, void *s) { return CALL(SetFMUstate, SetFMUState)(c, s); }
static Status x_free_state(void *c, void **s) { return CALL(FreeFMUstate, FreeFMUState)(c, s); }
static Status x_state_size(void *c, void *s, size_t *n)
{
    return CALL(SerializedFMUstateSize, SerializedFMUStateSize)(c, s, n);
}
static Status x_serialize(void *c, void *s, unsigned char *b, size_t n)
{
    return CALL(SerializeFMUstate, SerializeFMUState)(c, s, (Byte *)b, n);
}
static Status x_deserialize(void *c, const unsigned char *b, size_t n, void **s)
{
    return CALL(DeSerializeFMUstate, DeserializeFMUState)(c, (const Byte *)b, n, s);
}

/* The value reference of a variable in this FMI version. */
static Vr vr_of(const VarInfo *v)
{
    return v->vr + (v->type == VT_INTEGER ? VR_INTEGER : v->type == VT_BOOLEAN ? VR_BOOLEAN : 0u);
}

/* ================================================================ the FMU states made */

static int live_index(const Inst *in, const void *s)
{
    int k;
    for (k = 0; s != NULL && k < in->n_live; k++)
        if (in->live[k] == s) return k;
    return -1;
}

static void live_add(Inst *in, void *s)
{
    if (s == NULL || live_index(in, s) >= 0) return;
    if (in->n_live == MAX_LIVE) in->untracked = 1;
    else in->live[in->n_live++] = s;
}

static void live_drop(Inst *in, const void *s)
{
    int k = live_index(in, s);
    if (k >= 0) in->live[k] = in->live[--in->n_live];
}

/* An OK answer that used the handle s must mean that this instance made s. */
static void must_be_live(Fuzz *f, const Inst *in, const void *s, long call, const char *fn)
{
    char what[200];
    if (in->untracked || live_index(in, s) >= 0) return;
    snprintf(what, sizeof what, "%s answered OK with an FMU state this instance has not made "
             "or has freed (%p)", fn, s);
    violation(f, call, what);
}

/* The state calls, with the handles they make and free kept track of. */
static Status get_state(Fuzz *f, Inst *in, void **s, long call)
{
    void *before = *s;
    Status st = x_get_state(in->c, s);
    if (st != S_OK) return st;
    if (before != NULL) {
        must_be_live(f, in, before, call, FMI "GetFMUState (reused)");
        if (*s != before) violation(f, call, "GetFMUState replaced the handle it was given");
    }
    live_add(in, *s);
    return st;
}

static Status set_state(Fuzz *f, Inst *in, void *s, long call)
{
    Status st = x_set_state(in->c, s);
    if (st == S_OK) must_be_live(f, in, s, call, FMI "SetFMUState");
    return st;
}

static Status free_state(Fuzz *f, Inst *in, void **s, long call)
{
    void *before = *s;
    Status st = x_free_state(in->c, s);
    if (st == S_OK && before != NULL) {
        must_be_live(f, in, before, call, FMI "FreeFMUState");
        live_drop(in, before);
        if (*s != NULL) violation(f, call, "FreeFMUState answered OK but left the handle");
    }
    return st;
}

static Status deserialize(Fuzz *f, Inst *in, const unsigned char *b, size_t n, void **s,
                          long call)
{
    void *before = *s;
    int was_live = !in->untracked && live_index(in, before) >= 0, k;
    Status st = x_deserialize(in->c, b, n, s);
    if (st != S_OK) return st;
    if (was_live && *s != before)
        violation(f, call, "DeserializeFMUState made a new state for a handle of its own");
    for (k = 0; k < MAX_INST; k++) {
        if (&f->inst[k] != in && k < f->n_inst && live_index(&f->inst[k], *s) >= 0)
            violation(f, call, "DeserializeFMUState answered another instance's state");
    }
    live_add(in, *s);
    return st;
}

/* ================================================================ the generator */

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = UINT64_C(0xCBF29CE484222325);
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= UINT64_C(0x100000001B3);
    }
    return h;
}

/* v has a value reference of its own in this FMI version (in FMI 3.0 an array's elements
 * but the first have none: the array is reached by the first's). */
static int addressable(const VarInfo *v)
{
#ifdef FUZZ_FMI3
    const Var3 *a = NULL;
    return var3_kind(v->type, v->vr, &a) >= 0;
#else
    (void)v;
    return 1;
#endif
}

static const VarInfo *pick_var(Rng *r, int type)
{
    int k, tries;
    for (tries = 0; tries < 8; tries++) {
        k = below(r, N_VARS);
        if (model_variable(k)->type == type && addressable(model_variable(k)))
            return model_variable(k);
    }
    return NULL;
}

/* A value reference: mostly a variable of the type, sometimes one that does not exist (in
 * FMI 3.0 a small number is also another type's FMI 2.0 reference: unknown there too). */
static Vr pick_vr(Rng *r, int type, const VarInfo **v)
{
    *v = chance(r, 0.9) ? pick_var(r, type) : NULL;
    if (*v != NULL) return vr_of(*v);
    return chance(r, 0.5) ? 4000000000u : (Vr)below(r, 200);
}

/* Every Real variable (and in FMI 3.0 the time, vars[k] NULL). */
static int all_reals(Vr *vr, const VarInfo **vars)
{
    int k, n = 0;
    for (k = 0; k < N_VARS; k++) {
        if (model_variable(k)->type == VT_REAL && addressable(model_variable(k))) {
            vars[n] = model_variable(k);
            vr[n++] = model_variable(k)->vr;
        }
    }
#ifdef FUZZ_FMI3
    vars[n] = NULL;
    vr[n++] = VR_TIME;
#endif
    return n;
}

/* A Get of every Real variable: OK or Warning must mean finite values. */
static void check_get(Fuzz *f, Inst *in, long call)
{
    Vr vr[COSIM_ALLOC(N_REAL) + 1];
    const VarInfo *vars[COSIM_ALLOC(N_REAL) + 1];
    double val[COSIM_ALLOC(N_REAL) + 1];
    int n = all_reals(vr, vars), k;
    Status st;
    g_current = FMI "GetReal (all)";
    st = x_get_real(in->c, vr, (size_t)n, val);
    if (st <= S_WARNING) {
        for (k = 0; k < n; k++) {
            if (!isfinite(val[k])) {
                char what[256];
                snprintf(what, sizeof what, "%s returned status %d with %s = %g", g_current,
                         (int)st, vars[k] ? vars[k]->name : "time", val[k]);
                violation(f, call, what);
            }
        }
    }
}

/* A serialized state of in, changed: as is, bit-flipped, or one field crafted with the
 * checksum recomputed. Returns its size (0: none), the bytes in buf. */
static size_t make_blob(Fuzz *f, Inst *in, unsigned char *buf, size_t cap, int *crafted,
                        long call)
{
    void *s = NULL;
    size_t size = 0, at;
    uint64_t sum;
    *crafted = 0;
    if (get_state(f, in, &s, call) != S_OK) return 0;
    if (x_state_size(in->c, s, &size) != S_OK || size > cap
        || x_serialize(in->c, s, buf, size) != S_OK) {
        free_state(f, in, &s, call);
        return 0;
    }
    free_state(f, in, &s, call);
    switch (below(&f->rng, 4)) {
    case 0: break;
    case 1: buf[below(&f->rng, (int)size)] ^= (unsigned char)(1u << below(&f->rng, 8)); break;
    default: {
        /* one field: the header's state, time, or a value of r, i, b, w or iw */
        int region = below(&f->rng, 8), k;
        size_t r0 = SER_HEADER, i0 = r0 + 8u * N_REAL, b0 = i0 + 4u * N_INTEGER;
        size_t w0 = b0 + 4u * N_BOOLEAN, iw0 = w0 + 8u * N_WORK_REAL;
        if (region == 0) {
            int32_t st = (int32_t)(1 << below(&f->rng, 7));
            memcpy(buf + OFF_STATE, &st, 4);
        } else if (region == 1 || (region == 2 && N_REAL == 0)) {
            double t = any_real(&f->rng, NULL);
            memcpy(buf + OFF_TIME, &t, 8);
        } else if (region == 2 || region == 3) {
            k = below(&f->rng, COSIM_ALLOC(N_REAL));
            if (N_REAL > 0) {
                const VarInfo *v = pick_var(&f->rng, VT_REAL);
                double x = any_real(&f->rng, v);
                if (v != NULL && chance(&f->rng, 0.7)) k = v->index;
                memcpy(buf + r0 + 8u * (size_t)k, &x, 8);
            }
        } else if (region == 4 && N_INTEGER > 0) {
            int32_t x = any_int(&f->rng, NULL);
            k = below(&f->rng, COSIM_ALLOC(N_INTEGER));
            memcpy(buf + i0 + 4u * (size_t)k, &x, 4);
        } else if (region == 5 && N_BOOLEAN > 0) {
            int32_t x = any_int(&f->rng, NULL);
            k = below(&f->rng, COSIM_ALLOC(N_BOOLEAN));
            memcpy(buf + b0 + 4u * (size_t)k, &x, 4);
        } else if (region == 6 && N_WORK_REAL > 0) {
            double x = chance(&f->rng, 0.5) ? any_real(&f->rng, NULL)
                                            : 1e300 * (unit(&f->rng) - 0.5);
            k = below(&f->rng, COSIM_ALLOC(N_WORK_REAL));
            memcpy(buf + w0 + 8u * (size_t)k, &x, 8);
        } else if (N_WORK_INTEGER > 0) {
            int32_t x = any_int(&f->rng, NULL);
            k = below(&f->rng, COSIM_ALLOC(N_WORK_INTEGER));
            memcpy(buf + iw0 + 4u * (size_t)k, &x, 4);
        }
        sum = fnv1a(buf, size - 8);
        at = size - 8;
        memcpy(buf + at, &sum, 8);
        *crafted = 1;
    }
    }
    return size;
}

static void new_instance(Fuzz *f)
{
    Inst *in;
    const char *names[] = {"fuzz", "%s%n%p#r1#", "", "a-very-long-instance-name-"
                           "0123456789012345678901234567890123456789012345678901234567890"};
    int kind = below(&f->rng, 10), logging = 0;
    const char *name = NULL;
    void *c;
    if (f->n_inst >= MAX_INST) return;
    g_current = FMI "Instantiate";
    if (kind > 2) { /* drawn last argument first, as in stop_defined below */
        logging = below(&f->rng, 2);
        name = names[below(&f->rng, 4)];
    }
    c = x_instantiate(f, name, kind, logging);
    if (c == NULL) return;
    in = &f->inst[f->n_inst++];
    memset(in, 0, sizeof(*in));
    in->c = c;
    f->instances++;
    if (chance(&f->rng, 0.3)) {
        const char *cats[] = {"logEvents", "logCalls", "logStatusError", "nonsense", NULL};
        x_set_debug_logging(c, 1, (size_t)below(&f->rng, 5), cats);
    }
}

static void free_instance(Fuzz *f, int k)
{
    g_current = FMI "FreeInstance";
    x_free_instance(f->inst[k].c); /* frees the states it still holds */
    f->inst[k] = f->inst[--f->n_inst];
}

/* A handle: one of this instance's, another instance's, junk, or NULL. */
static void *any_handle(Fuzz *f, Inst *in)
{
    int k = below(&f->rng, 10);
    if (k < 5) return in->states[below(&f->rng, MAX_STATES)];
    if (k < 7 && f->n_inst > 1) return f->inst[below(&f->rng, f->n_inst)].states[0];
    if (k < 9) return (void *)(f->junk + 16 * below(&f->rng, 200));
    return NULL;
}

/* Bring an instance to StepComplete with legal calls (most sequences should go deep). */
static void legal_start(Fuzz *f, Inst *in)
{
    double t0 = chance(&f->rng, 0.8) ? 0.0 : 1e3 * unit(&f->rng);
    x_reset(in->c);
    x_legal_init(in->c, t0);
    if (x_exit_init(in->c) == S_OK) in->t = t0;
}

#ifdef FUZZ_FMI3

/* A call the layer must refuse: anything but fmi3Error is a violation. */
static void refused(Fuzz *f, long call, Status st, const char *fn)
{
    char what[160];
    f->refusals++;
    if (st == S_ERROR) return;
    snprintf(what, sizeof what, "%s answered %d, not fmi3Error", fn, (int)st);
    violation(f, call, what);
}

/* What FMI 3.0 has and FMI 2.0 lacks, all of which this layer refuses: counts of values
 * that do not match the value references, writing the time, the functions it does not
 * provide, and the types without variables (asked for at least one value). */
static Status extras(Fuzz *f, Inst *in, long call)
{
    Rng *r = &f->rng;
    void *c = in->c;
    fmi3ValueReference vr[3] = {VR_TIME, 1, VR_INTEGER + 1};
    fmi3Float64 x[4] = {0.0, 1.0, 2.0, 3.0};
    fmi3Int32 iv[4] = {0, 1, 2, 3};
    fmi3Boolean bv[4] = {0, 1, 0, 1};
    fmi3UInt64 u[4] = {0, 1, 2, 3};
    fmi3IntervalQualifier q[4];
    size_t nvr = 1 + (size_t)below(r, 3), sizes[4] = {1, 1, 1, 1}, nd, nv, na;
    double *big;
    fmi3String sv[4] = {"x", "y", "z", "w"};
    fmi3Binary bin[4] = {NULL, NULL, NULL, NULL};
    fmi3Boolean b1, b2, b3, b4, b5;
    Status st = S_ERROR;
    int n = 1 + below(r, 3), k;
    const VarInfo *v;
    vr[1] = pick_vr(r, VT_REAL, &v);
    nv = values3(vr, nvr);
    nv = chance(r, 0.5) ? nv + 1 : nv - 1; /* never the number of elements */
    na = size3(vr[1]); /* vr[1] alone: an array's elements, or 1 */
    big = (double *)calloc((nv > na ? nv : na) + 2, sizeof(double));
    if (big == NULL) return S_ERROR;
    g_current = "fmi3 extras";
    for (k = 0; k < n; k++) {
        switch (below(r, 24)) {
        case 0: refused(f, call, st = fmi3GetFloat64(c, vr, nvr, big, nv), "fmi3GetFloat64 (nValues)"); break;
        case 1:
            refused(f, call, st = fmi3SetFloat64(c, &vr[1], 1, big, chance(r, 0.5) ? na + 1
                                                 : na - 1), "fmi3SetFloat64 (nValues)");
            break;
        case 2: refused(f, call, st = fmi3GetInt32(c, &vr[2], 1, iv, 0), "fmi3GetInt32 (nValues)"); break;
        case 3: refused(f, call, st = fmi3SetBoolean(c, &vr[2], 1, bv, 3), "fmi3SetBoolean (nValues)"); break;
        case 4: refused(f, call, st = fmi3SetFloat64(c, vr, 1, x, 1), "fmi3SetFloat64 (time)"); break;
        case 5: refused(f, call, st = fmi3EnterEventMode(c), "fmi3EnterEventMode"); break;
        case 6: refused(f, call, st = fmi3EnterStepMode(c), "fmi3EnterStepMode"); break;
        case 7: refused(f, call, st = fmi3EnterConfigurationMode(c), "fmi3EnterConfigurationMode"); break;
        case 8: refused(f, call, st = fmi3ExitConfigurationMode(c), "fmi3ExitConfigurationMode"); break;
        case 9:
            refused(f, call, st = fmi3UpdateDiscreteStates(c, &b1, &b2, &b3, &b4, &b5, x),
                    "fmi3UpdateDiscreteStates");
            break;
        case 10: refused(f, call, st = fmi3EvaluateDiscreteStates(c), "fmi3EvaluateDiscreteStates"); break;
        case 11:
            refused(f, call, st = fmi3GetDirectionalDerivative(c, vr, 1, vr, 1, x, 1, x, 1),
                    "fmi3GetDirectionalDerivative");
            break;
        case 12:
            refused(f, call, st = fmi3GetAdjointDerivative(c, vr, 1, vr, 1, x, 1, x, 1),
                    "fmi3GetAdjointDerivative");
            break;
        case 13:
            refused(f, call, st = fmi3GetNumberOfVariableDependencies(c, vr[1], &nd),
                    "fmi3GetNumberOfVariableDependencies");
            break;
        case 14:
            refused(f, call, st = fmi3GetOutputDerivatives(c, vr, nvr, iv, x, nvr),
                    "fmi3GetOutputDerivatives");
            break;
        case 15:
            refused(f, call, st = fmi3GetIntervalDecimal(c, vr, 1, x, q), "fmi3GetIntervalDecimal");
            break;
        case 16:
            refused(f, call, st = fmi3SetIntervalFraction(c, vr, 1, u, u), "fmi3SetIntervalFraction");
            break;
        case 17:
            refused(f, call, st = fmi3GetShiftFraction(c, vr, 1, u, u), "fmi3GetShiftFraction");
            break;
        case 18: refused(f, call, st = fmi3SetTime(c, x[1]), "fmi3SetTime"); break;
        case 19:
            refused(f, call, st = fmi3GetContinuousStates(c, x, 1), "fmi3GetContinuousStates");
            break;
        case 20: refused(f, call, st = fmi3GetFloat32(c, vr, nvr, NULL, nvr), "fmi3GetFloat32"); break;
        case 21:
            refused(f, call, st = fmi3SetBinary(c, vr, nvr, sizes, bin, nvr), "fmi3SetBinary");
            break;
        case 22: refused(f, call, st = fmi3GetString(c, &vr[1], 1, sv, 1), "fmi3GetString"); break;
        default:
            refused(f, call, fmi3GetFloat64(NULL, vr, 1, x, 1), "fmi3GetFloat64 (NULL instance)");
            refused(f, call, fmi3DoStep(NULL, 0.0, 1e-3, 1, NULL, NULL, NULL, NULL),
                    "fmi3DoStep (NULL instance)");
            fmi3FreeInstance(NULL);
            break;
        }
    }
    free(big);
    return st;
}

#else

/* What the FMI 2.0 layer does not provide, and calls without an instance. */
static Status extras(Fuzz *f, Inst *in, long call)
{
    Rng *r = &f->rng;
    fmi2ValueReference vr[2] = {1, 2};
    fmi2Real dv[2] = {1.0, 1.0}, out[2];
    fmi2Integer order[2] = {1, 1};
    fmi2Status s2;
    (void)call;
    g_current = "derivatives and status";
    fmi2GetDirectionalDerivative(in->c, vr, 2, vr, 2, dv, out);
    fmi2SetRealInputDerivatives(in->c, vr, (size_t)below(r, 3), order, dv);
    fmi2GetRealOutputDerivatives(in->c, vr, (size_t)below(r, 3), order, out);
    fmi2GetStatus(in->c, fmi2DoStepStatus, &s2);
    fmi2GetRealStatus(in->c, fmi2LastSuccessfulTime, out);
    fmi2GetBooleanStatus(in->c, fmi2Terminated, &order[0]);
    if (chance(r, 0.1)) fmi2CancelStep(in->c);
    fmi2GetReal(NULL, vr, 1, out);
    fmi2DoStep(NULL, 0.0, 1e-3, 1);
    return S_OK;
}

#endif

static void one_call(Fuzz *f, long call)
{
    Rng *r = &f->rng;
    Inst *in;
    int action, k;
    Status st = S_OK;
    double t0 = now(), dt;
    if (f->n_inst == 0 || chance(r, 0.01)) new_instance(f);
    if (f->n_inst == 0) return;
    in = &f->inst[below(r, f->n_inst)];
    action = below(r, 26);
    alarm((unsigned)(f->call_limit * 5.0 + 1.0));
    switch (action) {
    case 0: { /* drawn last argument first (as gcc evaluated the first version's call) */
        double stop = any_real(r, NULL), start, tol;
        int stop_defined = below(r, 2), tol_defined;
        start = chance(r, 0.7) ? 0.0 : any_real(r, NULL);
        tol = any_real(r, NULL);
        tol_defined = below(r, 2);
        g_current = FMI "SetupExperiment";
        st = x_setup(in->c, tol_defined, tol, start, stop_defined, stop);
        break;
    }
    case 1: g_current = FMI "EnterInitializationMode"; st = x_enter_init(in->c); break;
    case 2: g_current = FMI "ExitInitializationMode"; st = x_exit_init(in->c); break;
    case 3: g_current = FMI "Terminate"; st = x_terminate(in->c); break;
    case 4: g_current = FMI "Reset"; st = x_reset(in->c); in->t = 0.0; break;
    case 5: g_current = "legal start"; legal_start(f, in); break;
    case 6: case 7: {
        Vr vr[4];
        double val[4];
        const VarInfo *v;
        /* the last request again (the layer keeps it: its quick path), with new values */
        int again = in->set_n > 0 && chance(r, 0.3), n = again ? in->set_n : 1 + below(r, 4);
        for (k = 0; k < n; k++) {
            if (again) {
                vr[k] = in->set_vr[k];
                v = model_variable(model_lookup(VT_REAL, vr[k]));
            } else {
                vr[k] = pick_vr(r, VT_REAL, &v);
            }
            val[k] = any_real(r, v);
            in->set_vr[k] = vr[k];
        }
        in->set_n = n;
        g_current = FMI "SetReal";
        st = x_set_real(in->c, chance(r, 0.02) ? NULL : vr, (size_t)n, val);
        break;
    }
    case 8: {
        Vr vr[2];
        int val[2];
        const VarInfo *v;
        int n = 1 + below(r, 2);
        for (k = 0; k < n; k++) {
            vr[k] = pick_vr(r, VT_INTEGER, &v);
            val[k] = any_int(r, v);
        }
        g_current = FMI "SetInteger";
        st = x_set_int(in->c, vr, (size_t)n, val);
        break;
    }
    case 9: {
        Vr vr = (Vr)below(r, 50), vb = vr + VR_BOOLEAN, vi = vr + VR_INTEGER;
        int val = below(r, 3) - 1, setting = below(r, 2);
        int iv[2];
        const char *sv[1] = {"x"};
        g_current = FMI "SetBoolean/GetInteger/String";
        if (setting) st = x_set_bool(in->c, &vb, 1, &val);
        else st = x_get_bool(in->c, &vb, 1, &val);
        x_get_int(in->c, &vi, 1, iv);
        x_set_string(in->c, &vr, 1, sv);
        x_get_string(in->c, &vr, 1, sv);
        break;
    }
    case 10: case 11: case 12:
        check_get(f, in, call);
        break;
    case 13: case 14: case 15: case 16: {
        double h = any_step(r), tc = chance(r, 0.9) ? in->t : any_real(r, NULL), t1 = -1.0;
        double last = -1.0;
        int flags = 0;
        if (chance(r, 0.05)) h = fabs(tc) * 1e-17; /* below half an ulp of t: t + h == t */
        g_current = FMI "DoStep";
        if (N_REAL > 0 && chance(r, 0.5)) { /* inputs first, as a master does */
            const VarInfo *v = pick_var(r, VT_REAL);
            if (v != NULL && v->causality == CA_INPUT) {
                double x = chance(r, 0.9) ? v->start + (unit(r) - 0.5) * 0.1 : any_real(r, v);
                if (v->min > -HUGE_VAL && x < v->min) x = v->min;
                if (v->max < HUGE_VAL && x > v->max) x = v->max;
                x_set_real(in->c, &v->vr, 1, &x);
            }
        }
        k = below(r, 2);
        st = x_do_step(f, in->c, tc, h, k, &last, &flags);
        f->steps++;
        if (st == S_OK) {
            if (x_time(in->c, &t1) != S_OK || t1 != tc + h)
                violation(f, call, "DoStep returned OK but the FMU's time is not t + h");
            else if (!(t1 > tc))
                violation(f, call, "DoStep returned OK without advancing the time");
#ifdef FUZZ_FMI3
            if (last != -1.0 && last != tc + h)
                violation(f, call, "fmi3DoStep returned OK but lastSuccessfulTime is not t + h");
            if (flags)
                violation(f, call, "fmi3DoStep asked for an event, termination or early return");
#endif
            in->t = t1;
            check_get(f, in, call);
        }
        break;
    }
    case 17: {
        k = below(r, MAX_STATES);
        g_current = FMI "GetFMUState";
        st = get_state(f, in, &in->states[k], call);
        if (st != S_OK && in->states[k] != NULL && chance(r, 0.5)) in->states[k] = NULL;
        break;
    }
    case 18: {
        g_current = FMI "SetFMUState";
        st = set_state(f, in, any_handle(f, in), call);
        f->sets++;
        if (st == S_OK) x_time(in->c, &in->t);
        break;
    }
    case 19: {
        void *h = any_handle(f, in);
        k = below(r, MAX_STATES);
        g_current = FMI "FreeFMUState";
        if (chance(r, 0.7)) {
            st = free_state(f, in, &in->states[k], call);
        } else {
            st = free_state(f, in, &h, call);
        }
        break;
    }
    case 20: case 21: case 24: case 25: {
        static unsigned char buf[1 << 17];
        int crafted;
        size_t size = make_blob(f, in, buf, sizeof buf, &crafted, call);
        Inst *dest = &f->inst[below(r, f->n_inst)];
        void *h;
        if (size == 0) break;
        k = below(r, MAX_STATES);
        /* the output handle: empty, ours, uninitialised junk, or another instance's */
        switch (below(r, 4)) {
        case 0: h = NULL; break;
        case 1: h = dest->states[k]; break;
        case 2: h = (void *)(f->junk + 16 * below(r, 200)); break;
        default: h = in->states[k]; break;
        }
        g_current = FMI "DeserializeFMUState";
        st = deserialize(f, dest, buf, chance(r, 0.05) ? size - 1 : size, &h, call);
        f->crafted += crafted;
        if (crafted && st != S_OK) f->refused_crafted++;
        if (st == S_OK) {
            /* keep it (freeing the handle it replaces), and often make it current */
            if (dest->states[k] != NULL && dest->states[k] != h)
                free_state(f, dest, &dest->states[k], call);
            dest->states[k] = h;
            if (chance(r, 0.7)) {
                g_current = FMI "SetFMUState (deserialized)";
                if (set_state(f, dest, h, call) == S_OK) {
                    x_time(dest->c, &dest->t);
                    check_get(f, dest, call);
                }
            }
        }
        break;
    }
    case 22:
        st = extras(f, in, call);
        break;
    default:
        if (chance(r, 0.2)) {
            free_instance(f, (int)(in - f->inst));
        } else {
            const char *cats[] = {"logStatusWarning", NULL, "logCalls"};
            const char *const *given = chance(r, 0.1) ? NULL : cats;
            size_t n = (size_t)below(r, 4);
            int on = below(r, 2);
            g_current = FMI "SetDebugLogging";
            st = x_set_debug_logging(in->c, on, n, given);
        }
        break;
    }
    alarm(0);
    dt = now() - t0;
    if (dt > f->worst_call) f->worst_call = dt;
    if (dt > f->call_limit) {
        char what[160];
        snprintf(what, sizeof what, "%s took %.3f s (limit %.3f s)", g_current, dt,
                 f->call_limit);
        violation(f, call, what);
    }
    if (f->bad_log) violation(f, call, "the logger was called with a NULL message or category");
    f->calls++;
    if (st == S_OK) f->ok++;
    else if (st >= S_ERROR) f->errors++;
}

int main(int argc, char **argv)
{
    static Fuzz f; /* large: not on the stack */
    long n, k;
    if (argc < 3) {
        fprintf(stderr, "usage: %s CALLS SEED [SECONDS_PER_CALL]\n", argv[0]);
        return 1;
    }
    n = atol(argv[1]);
    memset(&f, 0, sizeof f);
    f.rng.s = (uint64_t)strtoull(argv[2], NULL, 10);
    f.call_limit = argc > 3 ? atof(argv[3]) : 2.0;
#ifndef FUZZ_FMI3
    f.cb.logger = logger;
    f.cb.allocateMemory = calloc;
    f.cb.freeMemory = free;
    f.cb.componentEnvironment = &f;
#endif
    memset(f.junk, 0xA5, sizeof f.junk);
    signal(SIGALRM, on_alarm);
    for (k = 0; k < n; k++) one_call(&f, k);
    while (f.n_inst > 0) free_instance(&f, f.n_inst - 1);
    printf("%s: %ld calls, %ld " FMI "OK, %ld " FMI "Error, %ld steps, %ld states set, "
           "%ld crafted states (%ld refused), %ld instances, ", MODEL_IDENTIFIER, f.calls,
           f.ok, f.errors, f.steps, f.sets, f.crafted, f.refused_crafted, f.instances);
#ifdef FUZZ_FMI3
    printf("%ld refusals checked, ", f.refusals);
#endif
    printf("slowest call %.1f ms, 0 violations\n", 1e3 * f.worst_call);
    return 0;
}
