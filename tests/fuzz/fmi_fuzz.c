/*
 * A seeded random FMI 2.0 call-sequence fuzzer for one FMU, compiled together with the FMU's
 * own sources (fmi2_layer.c, model.c, variables.c from its sources/ folder) and built with
 * -fsanitize=address,undefined by tests/test_fmu_fuzz.py.
 *
 *   fmi_fuzz CALLS SEED [SECONDS_PER_CALL]
 *
 * The variables are discovered from the generated variable table (model_variable), so the
 * harness knows nothing about the model. Each call is one FMI function on one of up to three
 * live instances, chosen at random, legal or not, with legal, extreme, non-finite and garbage
 * arguments: value references known and unknown, NULL pointers, tiny, huge and non-finite
 * times and steps, FMU states of this instance, of another instance and uninitialised
 * handles, serialized states bit-flipped or crafted (a field set to an extreme value and the
 * FNV-1a checksum recomputed, as an attacker would).
 *
 * It fails (exit 2, one line starting VIOLATION) when fmi2GetReal returns fmi2OK or
 * fmi2Warning with a non-finite value, when fmi2DoStep returns fmi2OK but the FMU's time is
 * not the step's end, or when one call takes longer than SECONDS_PER_CALL (default 2; an
 * endless call is stopped by an alarm, exit 3). The sanitizers abort on any report. At the
 * end it prints one summary line of counts.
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

#include "fmi2Functions.h"
#include "model.h"

#define MAX_INST 3
#define MAX_STATES 8
#define SER_HEADER 76 /* the layer's header: see fmu_src/shared/fmi2_layer.c */
#define OFF_STATE 44
#define OFF_TIME 68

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
    fmi2Component c;
    fmi2FMUstate states[MAX_STATES]; /* handles obtained from this instance (or junk) */
    double t;                        /* our idea of the FMU's time */
    fmi2ValueReference set_vr[4];    /* the last fmi2SetReal request, which a master repeats */
    int set_n;
} Inst;

typedef struct {
    Rng rng;
    Inst inst[MAX_INST];
    int n_inst;
    fmi2CallbackFunctions cb;
    unsigned char junk[4096];        /* "uninitialised" handles point in here */
    char log[1024];
    long calls, ok, errors, steps, sets, crafted, refused_crafted, instances;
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

/* A logger as a real host writes it: the message is a format string. */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    Fuzz *f = (Fuzz *)env;
    va_list ap;
    (void)name;
    (void)status;
    (void)category;
    if (f == NULL || message == NULL) return;
    va_start(ap, message);
    vsnprintf(f->log, sizeof f->log, message, ap);
    va_end(ap);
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

static const VarInfo *pick_var(Rng *r, int type)
{
    int k, tries;
    for (tries = 0; tries < 8; tries++) {
        k = below(r, N_VARS);
        if (model_variable(k)->type == type) return model_variable(k);
    }
    return NULL;
}

/* A value reference: mostly a variable of the type, sometimes one that does not exist. */
static fmi2ValueReference pick_vr(Rng *r, int type, const VarInfo **v)
{
    *v = chance(r, 0.9) ? pick_var(r, type) : NULL;
    if (*v != NULL) return (*v)->vr;
    return chance(r, 0.5) ? 4000000000u : (fmi2ValueReference)below(r, 200);
}

static int all_reals(fmi2ValueReference *vr, const VarInfo **vars)
{
    int k, n = 0;
    for (k = 0; k < N_VARS; k++) {
        if (model_variable(k)->type == VT_REAL) {
            vars[n] = model_variable(k);
            vr[n++] = model_variable(k)->vr;
        }
    }
    return n;
}

/* fmi2GetReal of every Real variable: fmi2OK or fmi2Warning must mean finite values. */
static void check_get(Fuzz *f, Inst *in, long call)
{
    fmi2ValueReference vr[COSIM_ALLOC(N_REAL)];
    const VarInfo *vars[COSIM_ALLOC(N_REAL)];
    fmi2Real val[COSIM_ALLOC(N_REAL)];
    int n = all_reals(vr, vars), k;
    fmi2Status st;
    g_current = "fmi2GetReal (all)";
    st = fmi2GetReal(in->c, vr, (size_t)n, val);
    if (st <= fmi2Warning) {
        for (k = 0; k < n; k++) {
            if (!isfinite(val[k])) {
                char what[256];
                snprintf(what, sizeof what, "fmi2GetReal returned status %d with %s = %g",
                         (int)st, vars[k]->name, val[k]);
                violation(f, call, what);
            }
        }
    }
}

/* A serialized state of in, changed: as is, bit-flipped, or one field crafted with the
 * checksum recomputed. Returns its size (0: none), the bytes in buf. */
static size_t make_blob(Fuzz *f, Inst *in, unsigned char *buf, size_t cap, int *crafted)
{
    fmi2FMUstate s = NULL;
    size_t size = 0, at;
    uint64_t sum;
    *crafted = 0;
    if (fmi2GetFMUstate(in->c, &s) != fmi2OK) return 0;
    if (fmi2SerializedFMUstateSize(in->c, s, &size) != fmi2OK || size > cap
        || fmi2SerializeFMUstate(in->c, s, (fmi2Byte *)buf, size) != fmi2OK) {
        fmi2FreeFMUstate(in->c, &s);
        return 0;
    }
    fmi2FreeFMUstate(in->c, &s);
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
    int kind = below(&f->rng, 10);
    fmi2Component c;
    if (f->n_inst >= MAX_INST) return;
    g_current = "fmi2Instantiate";
    if (kind == 0) {
        c = fmi2Instantiate("x", fmi2CoSimulation, "{not-the-guid}", "", &f->cb, 0, 0);
    } else if (kind == 1) {
        c = fmi2Instantiate("x", fmi2ModelExchange, MODEL_GUID, "", &f->cb, 0, 0);
    } else if (kind == 2) {
        c = fmi2Instantiate(NULL, fmi2CoSimulation, MODEL_GUID, NULL, &f->cb, 0, 1);
    } else {
        c = fmi2Instantiate(names[below(&f->rng, 4)], fmi2CoSimulation, MODEL_GUID, "",
                            &f->cb, 0, (fmi2Boolean)below(&f->rng, 2));
    }
    if (c == NULL) return;
    in = &f->inst[f->n_inst++];
    memset(in, 0, sizeof(*in));
    in->c = c;
    f->instances++;
    if (chance(&f->rng, 0.3)) {
        fmi2String cats[] = {"logEvents", "logCalls", "logStatusError", "nonsense", NULL};
        fmi2SetDebugLogging(c, 1, (size_t)below(&f->rng, 5), cats);
    }
}

static void free_instance(Fuzz *f, int k)
{
    g_current = "fmi2FreeInstance";
    fmi2FreeInstance(f->inst[k].c); /* frees the states it still holds */
    f->inst[k] = f->inst[--f->n_inst];
}

/* A handle: one of this instance's, another instance's, junk, or NULL. */
static fmi2FMUstate any_handle(Fuzz *f, Inst *in)
{
    int k = below(&f->rng, 10);
    if (k < 5) return in->states[below(&f->rng, MAX_STATES)];
    if (k < 7 && f->n_inst > 1) return f->inst[below(&f->rng, f->n_inst)].states[0];
    if (k < 9) return (fmi2FMUstate)(f->junk + 16 * below(&f->rng, 200));
    return NULL;
}

/* Bring an instance to StepComplete with legal calls (most sequences should go deep). */
static void legal_start(Fuzz *f, Inst *in)
{
    double t0 = chance(&f->rng, 0.8) ? 0.0 : 1e3 * unit(&f->rng);
    fmi2Reset(in->c);
    fmi2SetupExperiment(in->c, 0, 0.0, t0, 0, 0.0);
    fmi2EnterInitializationMode(in->c);
    if (fmi2ExitInitializationMode(in->c) == fmi2OK) in->t = t0;
}

static void one_call(Fuzz *f, long call)
{
    Rng *r = &f->rng;
    Inst *in;
    int action, k;
    fmi2Status st = fmi2OK;
    double t0 = now(), dt;
    if (f->n_inst == 0 || chance(r, 0.01)) new_instance(f);
    if (f->n_inst == 0) return;
    in = &f->inst[below(r, f->n_inst)];
    action = below(r, 26);
    alarm((unsigned)(f->call_limit * 5.0 + 1.0));
    switch (action) {
    case 0:
        g_current = "fmi2SetupExperiment";
        st = fmi2SetupExperiment(in->c, (fmi2Boolean)below(r, 2), any_real(r, NULL),
                                 chance(r, 0.7) ? 0.0 : any_real(r, NULL),
                                 (fmi2Boolean)below(r, 2), any_real(r, NULL));
        break;
    case 1: g_current = "fmi2EnterInitializationMode"; st = fmi2EnterInitializationMode(in->c); break;
    case 2: g_current = "fmi2ExitInitializationMode"; st = fmi2ExitInitializationMode(in->c); break;
    case 3: g_current = "fmi2Terminate"; st = fmi2Terminate(in->c); break;
    case 4: g_current = "fmi2Reset"; st = fmi2Reset(in->c); in->t = 0.0; break;
    case 5: g_current = "legal start"; legal_start(f, in); break;
    case 6: case 7: {
        fmi2ValueReference vr[4];
        fmi2Real val[4];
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
        g_current = "fmi2SetReal";
        st = fmi2SetReal(in->c, chance(r, 0.02) ? NULL : vr, (size_t)n, val);
        break;
    }
    case 8: {
        fmi2ValueReference vr[2];
        fmi2Integer val[2];
        const VarInfo *v;
        int n = 1 + below(r, 2);
        for (k = 0; k < n; k++) {
            vr[k] = pick_vr(r, VT_INTEGER, &v);
            val[k] = any_int(r, v);
        }
        g_current = "fmi2SetInteger";
        st = fmi2SetInteger(in->c, vr, (size_t)n, val);
        break;
    }
    case 9: {
        fmi2ValueReference vr = (fmi2ValueReference)below(r, 50);
        fmi2Boolean val = (fmi2Boolean)(below(r, 3) - 1);
        fmi2Integer iv[2];
        fmi2String sv[1] = {"x"};
        g_current = "fmi2SetBoolean/GetInteger/String";
        if (below(r, 2)) st = fmi2SetBoolean(in->c, &vr, 1, &val);
        else st = fmi2GetBoolean(in->c, &vr, 1, &val);
        fmi2GetInteger(in->c, &vr, 1, iv);
        fmi2SetString(in->c, &vr, 1, sv);
        fmi2GetString(in->c, &vr, 1, sv);
        break;
    }
    case 10: case 11: case 12:
        check_get(f, in, call);
        break;
    case 13: case 14: case 15: case 16: {
        double h = any_step(r), tc = chance(r, 0.9) ? in->t : any_real(r, NULL), t1 = -1.0;
        if (chance(r, 0.05)) h = fabs(tc) * 1e-17; /* below half an ulp of t: t + h == t */
        g_current = "fmi2DoStep";
        if (N_REAL > 0 && chance(r, 0.5)) { /* inputs first, as a master does */
            const VarInfo *v = pick_var(r, VT_REAL);
            if (v != NULL && v->causality == CA_INPUT) {
                fmi2Real x = chance(r, 0.9) ? v->start + (unit(r) - 0.5) * 0.1 : any_real(r, v);
                if (v->min > -HUGE_VAL && x < v->min) x = v->min;
                if (v->max < HUGE_VAL && x > v->max) x = v->max;
                fmi2SetReal(in->c, &v->vr, 1, &x);
            }
        }
        st = fmi2DoStep(in->c, tc, h, (fmi2Boolean)below(r, 2));
        f->steps++;
        if (st == fmi2OK) {
            if (fmi2GetRealStatus(in->c, fmi2LastSuccessfulTime, &t1) != fmi2OK || t1 != tc + h)
                violation(f, call, "fmi2DoStep returned fmi2OK but the FMU's time is not t + h");
            else if (!(t1 > tc))
                violation(f, call, "fmi2DoStep returned fmi2OK without advancing the time");
            in->t = t1;
            check_get(f, in, call);
        }
        break;
    }
    case 17: {
        k = below(r, MAX_STATES);
        g_current = "fmi2GetFMUstate";
        st = fmi2GetFMUstate(in->c, &in->states[k]);
        if (st != fmi2OK && in->states[k] != NULL && chance(r, 0.5)) in->states[k] = NULL;
        break;
    }
    case 18: {
        g_current = "fmi2SetFMUstate";
        st = fmi2SetFMUstate(in->c, any_handle(f, in));
        f->sets++;
        if (st == fmi2OK) fmi2GetRealStatus(in->c, fmi2LastSuccessfulTime, &in->t);
        break;
    }
    case 19: {
        fmi2FMUstate h = any_handle(f, in);
        k = below(r, MAX_STATES);
        g_current = "fmi2FreeFMUstate";
        if (chance(r, 0.7)) {
            st = fmi2FreeFMUstate(in->c, &in->states[k]);
        } else {
            st = fmi2FreeFMUstate(in->c, &h);
        }
        break;
    }
    case 20: case 21: case 24: case 25: {
        static unsigned char buf[1 << 17];
        int crafted;
        size_t size = make_blob(f, in, buf, sizeof buf, &crafted);
        Inst *dest = &f->inst[below(r, f->n_inst)];
        fmi2FMUstate h;
        if (size == 0) break;
        k = below(r, MAX_STATES);
        /* the output handle: empty, ours, uninitialised junk, or another instance's */
        switch (below(r, 4)) {
        case 0: h = NULL; break;
        case 1: h = dest->states[k]; break;
        case 2: h = (fmi2FMUstate)(f->junk + 16 * below(r, 200)); break;
        default: h = in->states[k]; break;
        }
        g_current = "fmi2DeSerializeFMUstate";
        st = fmi2DeSerializeFMUstate(dest->c, (fmi2Byte *)buf,
                                     chance(r, 0.05) ? size - 1 : size, &h);
        f->crafted += crafted;
        if (crafted && st != fmi2OK) f->refused_crafted++;
        if (st == fmi2OK) {
            /* keep it (freeing the handle it replaces), and often make it current */
            if (dest->states[k] != NULL && dest->states[k] != h)
                fmi2FreeFMUstate(dest->c, &dest->states[k]);
            dest->states[k] = h;
            if (chance(r, 0.7)) {
                g_current = "fmi2SetFMUstate (deserialized)";
                if (fmi2SetFMUstate(dest->c, h) == fmi2OK) {
                    fmi2GetRealStatus(dest->c, fmi2LastSuccessfulTime, &dest->t);
                    check_get(f, dest, call);
                }
            }
        }
        break;
    }
    case 22: {
        fmi2ValueReference vr[2] = {1, 2};
        fmi2Real dv[2] = {1.0, 1.0}, out[2];
        fmi2Integer order[2] = {1, 1};
        fmi2Status s2;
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
        break;
    }
    default:
        if (chance(r, 0.2)) {
            free_instance(f, (int)(in - f->inst));
        } else {
            fmi2String cats[] = {"logStatusWarning", NULL, "logCalls"};
            g_current = "fmi2SetDebugLogging";
            st = fmi2SetDebugLogging(in->c, (fmi2Boolean)below(r, 2), (size_t)below(r, 4),
                                     chance(r, 0.1) ? NULL : cats);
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
    f->calls++;
    if (st == fmi2OK) f->ok++;
    else if (st >= fmi2Error) f->errors++;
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
    f.cb.logger = logger;
    f.cb.allocateMemory = calloc;
    f.cb.freeMemory = free;
    f.cb.componentEnvironment = &f;
    memset(f.junk, 0xA5, sizeof f.junk);
    signal(SIGALRM, on_alarm);
    for (k = 0; k < n; k++) one_call(&f, k);
    while (f.n_inst > 0) free_instance(&f, f.n_inst - 1);
    printf("%s: %ld calls, %ld fmi2OK, %ld fmi2Error, %ld steps, %ld states set, %ld crafted "
           "states (%ld refused), %ld instances, slowest call %.1f ms, 0 violations\n",
           MODEL_IDENTIFIER, f.calls, f.ok, f.errors, f.steps, f.sets, f.crafted,
           f.refused_crafted, f.instances, 1e3 * f.worst_call);
    return 0;
}
