/* The co-simulation master's stepping loop: macro steps k0 ... k1 - 1 of a plan, in C.
 *
 * cosim.master builds the plan (instance order, value references, where every input is
 * read) in Python and hands it over as an array of cosim_instance records; one call of
 * cosim_steps then runs many macro steps with no Python in between. Per instance and step:
 * one fmi2SetReal (when it has inputs), one fmi2DoStep and one fmi2GetReal (when it has
 * outputs), exactly the calls, the arguments and the order of the Python loop it replaces,
 * so the results are bit for bit the same.
 *
 * The result buffer has one row per communication point (column 0 the time, then every
 * output the plan reads, instance by instance). During step k, row k holds the values at
 * t_k and row k + 1 receives those at t_k+1: an instance's outputs go straight into row
 * k + 1, and each input is read at an offset from the start of row k, within row k (the
 * Jacobi scheme, or a source stepped later) or row k + 1 (Gauss-Seidel, a source stepped
 * earlier in this macro step). The master knows nothing about what the FMUs model.
 *
 * A status of fmi2Discard or worse stops the loop: the outcome names the step, the instance
 * and the function, and the rows up to k stay complete. No globals: any number of plans,
 * instances and threads.
 *
 * An FMI 3.0 instance's record holds the trampolines at the end of this file instead of its
 * functions, and a cosim_fmi3 (its fmi3Instance and fmi3 functions) as its component: the
 * loop calls every instance alike, and an FMI 2.0 one with nothing in between.
 *
 * C99, -Wall -Wextra -Werror; built with -ffp-contract=off so that t = start + k * h is
 * rounded exactly as Python rounds it.
 */
#include <stdbool.h>
#include <stddef.h>

typedef int (*cosim_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*cosim_do_step)(void *, double, double, int);
typedef int (*cosim_get_real)(void *, const unsigned int *, size_t, double *);

typedef struct {
    void *component;             /* the fmi2Component */
    cosim_set_real set_real;     /* fmi2SetReal */
    cosim_do_step do_step;       /* fmi2DoStep */
    cosim_get_real get_real;     /* fmi2GetReal */
    size_t n_in;                 /* inputs set before the step */
    const unsigned int *in_vr;   /* their value references */
    const long *in_src;          /* per input: offset of its value from the start of row k */
    int in_direct;               /* the inputs' values are adjacent: set them in place */
    double *in_buf;              /* staging of n_in values otherwise */
    size_t n_out;                /* outputs read after the step */
    const unsigned int *out_vr;  /* their value references, in column order */
    size_t out_at;               /* offset of the first one from the start of row k:
                                    ncols + its column */
} cosim_instance;

enum { COSIM_SET_REAL = 0, COSIM_DO_STEP = 1, COSIM_GET_REAL = 2 };

typedef struct {
    long k;        /* rows 0 ... k are complete: the step that failed, or k1 */
    int instance;  /* the index of the failing instance, -1 when none failed */
    int function;  /* COSIM_SET_REAL, COSIM_DO_STEP or COSIM_GET_REAL */
    int status;    /* the fmi2Status it returned */
} cosim_outcome;

#if defined(_WIN32)
#define COSIM_EXPORT __declspec(dllexport)
#else
#define COSIM_EXPORT __attribute__((visibility("default")))
#endif

static int failed(cosim_outcome *out, long k, size_t i, int function, int status)
{
    out->k = k;
    out->instance = (int)i;
    out->function = function;
    out->status = status;
    return 1;
}

/* Inlined into both loops where the compiler allows forcing it: with two callers gcc calls
 * it instead, about 28 instructions per instance and macro step (callgrind, test1). */
#if defined(__GNUC__)
#define COSIM_INLINE_ALWAYS inline __attribute__((always_inline))
#else
#define COSIM_INLINE_ALWAYS inline
#endif

/* One instance's step from t over h, its inputs read at offsets in_src from `in`, its
 * outputs written to `out`; 0, or the failing function + 1 (status in *st). */
static COSIM_INLINE_ALWAYS int step_instance(const cosim_instance *s, const double *in,
                                             double *out, double t, double h, int *st)
{
    if (s->n_in) {
        const double *values = in + s->in_src[0];
        if (!s->in_direct) {
            for (size_t j = 0; j < s->n_in; j++)
                s->in_buf[j] = in[s->in_src[j]];
            values = s->in_buf;
        }
        *st = s->set_real(s->component, s->in_vr, s->n_in, values);
        if (*st >= 2)
            return COSIM_SET_REAL + 1;
    }
    *st = s->do_step(s->component, t, h, 1);
    if (*st >= 2)
        return COSIM_DO_STEP + 1;
    if (s->n_out) {
        *st = s->get_real(s->component, s->out_vr, s->n_out, out);
        if (*st >= 2)
            return COSIM_GET_REAL + 1;
    }
    return 0;
}

/* Macro steps k0 ... k1 - 1; returns 0 (out->k = k1), or 1 with the failure in *out. Out of
 * line so that callgrind sees it entered (benchmarks/instructions.py counts its instructions):
 * it does not see cosim_steps, which libffi calls, entered. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int run_steps(const cosim_instance *inst, size_t n_inst, double *buf, size_t ncols,
                     double start, double h, long k0, long k1, cosim_outcome *out)
{
    out->k = k0;
    out->instance = -1;
    out->function = 0;
    out->status = 0;
    for (long k = k0; k < k1; k++) {
        double *rowk = buf + (size_t)k * ncols;
        double t = start + (double)k * h;
        for (size_t i = 0; i < n_inst; i++) {
            int st = 0;
            int fn = step_instance(&inst[i], rowk, rowk + inst[i].out_at, t, h, &st);
            if (fn)
                return failed(out, k, i, fn - 1, st);
        }
        rowk[ncols] = start + (double)(k + 1) * h;
    }
    out->k = k1;
    return 0;
}

COSIM_EXPORT int cosim_steps(const cosim_instance *inst, size_t n_inst, double *buf,
                             size_t ncols, double start, double h, long k0, long k1,
                             cosim_outcome *out)
{
    return run_steps(inst, n_inst, buf, ncols, start, h, k0, k1, out);
}

/* One instance over explicit communication points: step i goes from times[i] to times[i + 1]
 * with its inputs read from row i of `inputs` (n_in values a row, at the offsets in_src) and
 * its n_out outputs written into row i of `outputs`. Returns 0 (out->k = n), or 1 with the
 * failing step in *out. For a plant driven along a given timeline (cosim.identify.plant),
 * not a co-simulation. */
COSIM_EXPORT int cosim_steps_at(const cosim_instance *s, const double *times, long n,
                                const double *inputs, double *outputs, cosim_outcome *out)
{
    out->k = 0;
    out->instance = -1;
    out->function = 0;
    out->status = 0;
    for (long i = 0; i < n; i++) {
        int st = 0;
        int fn = step_instance(s, inputs + (size_t)i * s->n_in, outputs + (size_t)i * s->n_out,
                               times[i], times[i + 1] - times[i], &st);
        if (fn)
            return failed(out, i, 0, fn - 1, st);
    }
    out->k = n;
    return 0;
}

/* FMI 3.0: fmi3SetFloat64, fmi3DoStep and fmi3GetFloat64 behind the FMI 2.0 signatures the
 * loop calls. With scalars only, nValues = nvr. When the record's inputs (outputs) are
 * elements of FMI 3.0 arrays, the context maps them: the call sets (gets) the whole arrays
 * (n3 value references, nv values) from (into) a staging array, each of the record's values
 * at its position there (pos); the elements not connected keep their values in it.
 * fmi3DoStep's four out flags are not read: the master runs FMUs without event mode and early
 * return, and a status of fmi3Discard or worse is what stops a run, as in FMI 2.0. */
typedef int (*cosim_fmi3_set_float64)(void *, const unsigned int *, size_t, const double *,
                                      size_t);
typedef int (*cosim_fmi3_do_step_fn)(void *, double, double, bool, bool *, bool *, bool *,
                                     double *);
typedef int (*cosim_fmi3_get_float64)(void *, const unsigned int *, size_t, double *, size_t);

typedef struct {
    size_t n3, nv;               /* the arrays' value references, their values */
    const unsigned int *vr3;
    const long *pos;             /* per value of the record: its position in buf; NULL: none */
    double *buf;                 /* nv values */
} cosim_fmi3_map;

typedef struct {
    void *instance;                      /* the fmi3Instance */
    cosim_fmi3_set_float64 set_float64;  /* fmi3SetFloat64 */
    cosim_fmi3_do_step_fn do_step;       /* fmi3DoStep */
    cosim_fmi3_get_float64 get_float64;  /* fmi3GetFloat64 */
    cosim_fmi3_map set_map, get_map;     /* the record's inputs, outputs in arrays */
} cosim_fmi3;

COSIM_EXPORT int cosim_fmi3_set_real(void *context, const unsigned int *vr, size_t n,
                                     const double *values)
{
    const cosim_fmi3 *c = context;
    const cosim_fmi3_map *m = &c->set_map;
    if (m->pos == NULL)
        return c->set_float64(c->instance, vr, n, values, n);
    for (size_t j = 0; j < n; j++)
        m->buf[m->pos[j]] = values[j];
    return c->set_float64(c->instance, m->vr3, m->n3, m->buf, m->nv);
}

COSIM_EXPORT int cosim_fmi3_do_step(void *context, double t, double h, int no_set_prior)
{
    const cosim_fmi3 *c = context;
    bool event = false, terminate = false, early = false;
    double last = t;
    return c->do_step(c->instance, t, h, no_set_prior != 0, &event, &terminate, &early, &last);
}

COSIM_EXPORT int cosim_fmi3_get_real(void *context, const unsigned int *vr, size_t n,
                                     double *values)
{
    const cosim_fmi3 *c = context;
    const cosim_fmi3_map *m = &c->get_map;
    int st;
    if (m->pos == NULL)
        return c->get_float64(c->instance, vr, n, values, n);
    st = c->get_float64(c->instance, m->vr3, m->n3, m->buf, m->nv);
    for (size_t j = 0; j < n; j++)
        values[j] = m->buf[m->pos[j]];
    return st;
}
