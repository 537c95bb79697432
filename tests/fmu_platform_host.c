/* A small FMI co-simulation host that runs the same plan on a linux64 .so or a win64 .dll, of
 * an FMI 2.0 FMU or, compiled with -DHOST_FMI3, of an FMI 3.0 one.
 *
 * Built by tests/test_fmu_platforms.py with gcc (dlopen) and with mingw-w64 (LoadLibrary, run
 * under wine), for each version. One process runs every case of the plan, so wine starts once.
 *
 * The plan (argv[1]) is a text file, one directive a line (value references are the FMU's
 * own: FMI 3.0 offsets its Integers):
 *   fmu PATH GUID        load PATH, instantiate it (the cases below use it until the next fmu)
 *   real VR VALUE        set a Real parameter before initialization
 *   int VR VALUE         set an Integer parameter before initialization
 *   in VR OFFSET AMP F   an input, OFFSET + AMP tri(F t + k/4) for the k-th input at t, with
 *                        tri a triangle wave of period 1 in [-1, 1] (exact arithmetic, no
 *                        libm: both hosts feed bit for bit the same inputs)
 *   out VR               an output to print
 *   run STEPS H          initialize, step STEPS times by H, print the outputs after each step
 *                        (%.17g, one line a step), reset, and forget the parameters, inputs
 *                        and outputs of the case
 * Every status worse than Warning ends the host with a message naming the call.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef HOST_FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library lib, const char *name)
{
    return (void *)(size_t)GetProcAddress(lib, name);
}
static void close_library(Library lib) { FreeLibrary(lib); }
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void close_library(Library lib) { dlclose(lib); }
#endif

#define MAX_PORTS 64
#define WARNING 1 /* fmi2Warning, fmi3Warning */

typedef unsigned int Vr; /* fmi2ValueReference, fmi3ValueReference */

/* The call table: the functions of one FMU, X(field, FMI 2.0 name, FMI 3.0 name). FMI 3.0
 * has no SetupExperiment (its EnterInitializationMode takes the experiment). */
#ifdef HOST_FMI3
#define PICK(v2, v3) v3
#define NVALUES(n) , n /* as many values as value references */
#define FMI "fmi3"
#define SETUP(X)
#else
#define PICK(v2, v3) v2
#define NVALUES(n)
#define FMI "fmi2"
#define SETUP(X) X(SetupExperiment, SetupExperiment, SetupExperiment)
#endif
#define FUNCTIONS(X)                                                                        \
    X(Instantiate, Instantiate, InstantiateCoSimulation)                                    \
    X(FreeInstance, FreeInstance, FreeInstance)                                             \
    X(EnterInitializationMode, EnterInitializationMode, EnterInitializationMode)            \
    X(ExitInitializationMode, ExitInitializationMode, ExitInitializationMode)               \
    X(DoStep, DoStep, DoStep)                                                               \
    X(SetReal, SetReal, SetFloat64)                                                         \
    X(SetInteger, SetInteger, SetInt32)                                                     \
    X(GetReal, GetReal, GetFloat64)                                                         \
    X(Reset, Reset, Reset)                                                                  \
    SETUP(X)
#define FIELD(f, n2, n3) PICK(fmi2##n2##TYPE, fmi3##n3##TYPE) *f;

typedef struct {
    Library lib;
    void *c;
    FUNCTIONS(FIELD)
} Fmu;

typedef struct {
    Vr real_vr[MAX_PORTS], int_vr[MAX_PORTS], in_vr[MAX_PORTS], out_vr[MAX_PORTS];
    double real_value[MAX_PORTS], in_offset[MAX_PORTS], in_amp[MAX_PORTS],
        in_freq[MAX_PORTS];
    int int_value[MAX_PORTS];
    size_t n_real, n_int, n_in, n_out;
    Vr array_vr;                 /* FMI 3.0: one Float64 array parameter (n_array values) */
    double array_value[MAX_PORTS];
    size_t n_array;
    size_t in_size[MAX_PORTS], out_size[MAX_PORTS]; /* values per reference (arrays) */
    size_t n_in_values, n_out_values;
} Case;

static int fail(const char *what, const char *where)
{
    fprintf(stderr, "host: %s %s\n", what, where);
    return 1;
}

#define CHECK(x, what) if ((int)(x) > WARNING) return fail("failed:", what)

#ifdef HOST_FMI3

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    (void)env; (void)category;
    if (status > fmi3Warning) fprintf(stderr, "FMU: %s\n", message);
}

static void *instantiate(Fmu *fmu, const char *guid)
{
    return fmu->Instantiate("host", guid, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL,
                            0, NULL, logger, NULL);
}

/* FMI 3.0 takes the experiment with the initialization mode. */
static int setup(Fmu *fmu) { (void)fmu; return 0; }
static int enter_init(Fmu *fmu)
{
    return fmu->EnterInitializationMode(fmu->c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
}
static int do_step(Fmu *fmu, double t, double h)
{
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return fmu->DoStep(fmu->c, t, h, fmi3True, &event, &terminate, &early, &last);
}

#else

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)category;
    if (status > fmi2Warning) fprintf(stderr, "FMU: %s\n", message);
}

static void *instantiate(Fmu *fmu, const char *guid)
{
    static const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    return fmu->Instantiate("host", fmi2CoSimulation, guid, "", &cb, fmi2False, fmi2False);
}

static int setup(Fmu *fmu)
{
    return fmu->SetupExperiment(fmu->c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
}
static int enter_init(Fmu *fmu) { return fmu->EnterInitializationMode(fmu->c); }
static int do_step(Fmu *fmu, double t, double h) { return fmu->DoStep(fmu->c, t, h, fmi2True); }

#endif

#define NAME(n2, n3) PICK("fmi2" #n2, "fmi3" #n3)
#define LOAD(f, n2, n3)                                                                     \
    fmu->f = (PICK(fmi2##n2##TYPE, fmi3##n3##TYPE) *)symbol(fmu->lib, NAME(n2, n3));      \
    if (!fmu->f) return fail("missing", NAME(n2, n3));

static int set_reals(Fmu *fmu, const Vr *vr, size_t n, const double *v)
{
    return fmu->SetReal(fmu->c, vr, n, v NVALUES(n));
}
#ifdef HOST_FMI3
/* n references of nv values in all (FMI 3.0 arrays take as many as their elements) */
static int set_values(Fmu *fmu, const Vr *vr, size_t n, const double *v, size_t nv)
{
    return fmu->SetReal(fmu->c, vr, n, v, nv);
}
static int get_values(Fmu *fmu, const Vr *vr, size_t n, double *v, size_t nv)
{
    return fmu->GetReal(fmu->c, vr, n, v, nv);
}
#else
static int set_values(Fmu *fmu, const Vr *vr, size_t n, const double *v, size_t nv)
{
    (void)nv;
    return fmu->SetReal(fmu->c, vr, n, v);
}
static int get_values(Fmu *fmu, const Vr *vr, size_t n, double *v, size_t nv)
{
    (void)nv;
    return fmu->GetReal(fmu->c, vr, n, v);
}
#endif
static int set_ints(Fmu *fmu, const Vr *vr, size_t n, const int *v)
{
    return fmu->SetInteger(fmu->c, vr, n, v NVALUES(n));
}

static int load(Fmu *fmu, const char *path, const char *guid)
{
    fmu->lib = open_library(path);
    if (!fmu->lib) return fail("cannot load", path);
    FUNCTIONS(LOAD)
    fmu->c = instantiate(fmu, guid);
    if (!fmu->c) return fail("cannot instantiate", path);
    return 0;
}

static void unload(Fmu *fmu)
{
    if (fmu->c) fmu->FreeInstance(fmu->c);
    if (fmu->lib) close_library(fmu->lib);
    fmu->c = NULL;
    fmu->lib = NULL;
}

/* Each input's triangle signal; an array's elements each its own phase. */
static void inputs(const Case *cs, double t, double *v)
{
    size_t k, e, at = 0;
    double x;
    for (k = 0; k < cs->n_in; k++) {
        for (e = 0; e < cs->in_size[k]; e++, at++) {
            x = cs->in_freq[k] * t + 0.25 * (double)at;
            x -= floor(x);
            v[at] = cs->in_offset[k] + cs->in_amp[k] * (4.0 * fabs(x - 0.5) - 1.0);
        }
    }
}

static int run(Fmu *fmu, const Case *cs, long steps, double h)
{
    double vin[MAX_PORTS], vout[MAX_PORTS];
    double t = 0.0;
    long step;
    size_t k;
    CHECK(setup(fmu), FMI "SetupExperiment");
    CHECK(set_reals(fmu, cs->real_vr, cs->n_real, cs->real_value), FMI "SetReal");
    CHECK(set_ints(fmu, cs->int_vr, cs->n_int, cs->int_value), FMI "SetInteger");
#ifdef HOST_FMI3
    if (cs->n_array) /* one reference, all the array's elements */
        CHECK(fmu->SetReal(fmu->c, &cs->array_vr, 1, cs->array_value, cs->n_array),
              FMI "SetFloat64 (array)");
#endif
    CHECK(enter_init(fmu), FMI "EnterInitializationMode");
    inputs(cs, 0.0, vin);
    CHECK(set_values(fmu, cs->in_vr, cs->n_in, vin, cs->n_in_values), FMI "SetReal");
    CHECK(fmu->ExitInitializationMode(fmu->c), FMI "ExitInitializationMode");
    for (step = 0; step < steps; step++) {
        inputs(cs, t, vin);
        CHECK(set_values(fmu, cs->in_vr, cs->n_in, vin, cs->n_in_values), FMI "SetReal");
        CHECK(do_step(fmu, t, h), FMI "DoStep");
        t = (double)(step + 1) * h;
        CHECK(get_values(fmu, cs->out_vr, cs->n_out, vout, cs->n_out_values), FMI "GetReal");
        for (k = 0; k < cs->n_out_values; k++) printf(k ? " %.17g" : "%.17g", vout[k]);
        printf("\n");
    }
    CHECK(fmu->Reset(fmu->c), FMI "Reset");
    return 0;
}

int main(int argc, char **argv)
{
    Fmu fmu;
    Case cs;
    char line[4096], a[2048], b[2048];
    double x, y, z, w;
    int n;
    long steps;
    FILE *plan;
    int status = 0;
    if (argc != 2) return fail("usage:", "host PLAN");
    plan = fopen(argv[1], "r");
    if (!plan) return fail("cannot open", argv[1]);
    memset(&fmu, 0, sizeof fmu);
    memset(&cs, 0, sizeof cs);
    while (status == 0 && fgets(line, sizeof line, plan)) {
        if (sscanf(line, "fmu %2047s %2047s", a, b) == 2) {
            unload(&fmu);
            status = load(&fmu, a, b);
            printf("# %s\n", a);
        } else if (cs.n_real < MAX_PORTS && sscanf(line, "real %lf %lf", &x, &y) == 2) {
            cs.real_vr[cs.n_real] = (Vr)x;
            cs.real_value[cs.n_real++] = y;
        } else if (cs.n_int < MAX_PORTS && sscanf(line, "int %lf %lf", &x, &y) == 2) {
            cs.int_vr[cs.n_int] = (Vr)x;
            cs.int_value[cs.n_int++] = (int)y;
        } else if (cs.n_in < MAX_PORTS && (n = sscanf(line, "in %lf %lf %lf %lf %lf", &x,
                                                       &y, &z, &cs.in_freq[cs.n_in], &w)) >= 4) {
            /* in VR OFFSET AMPLITUDE FREQUENCY [ELEMENTS] */
            size_t size = n == 5 && w >= 1.0 ? (size_t)w : 1u;
            if (cs.n_in_values + size > MAX_PORTS) return fail("too many input values:", line);
            cs.in_vr[cs.n_in] = (Vr)x;
            cs.in_offset[cs.n_in] = y;
            cs.in_size[cs.n_in] = size;
            cs.n_in_values += size;
            cs.in_amp[cs.n_in++] = z;
        } else if (strncmp(line, "array ", 6) == 0 && cs.n_array == 0) {
            /* array VR V1 V2 ...: the values of an FMI 3.0 array, row-major */
            char *p = line + 6, *end;
            cs.array_vr = (Vr)strtod(p, &end);
            for (p = end; cs.n_array < MAX_PORTS; p = end) {
                x = strtod(p, &end);
                if (end == p) break;
                cs.array_value[cs.n_array++] = x;
            }
        } else if (cs.n_out < MAX_PORTS && (n = sscanf(line, "out %lf %lf", &x, &w)) >= 1) {
            /* out VR [ELEMENTS] */
            size_t size = n == 2 && w >= 1.0 ? (size_t)w : 1u;
            if (cs.n_out_values + size > MAX_PORTS) return fail("too many output values:", line);
            cs.out_size[cs.n_out] = size;
            cs.n_out_values += size;
            cs.out_vr[cs.n_out++] = (Vr)x;
        } else if (sscanf(line, "run %ld %lf", &steps, &x) == 2) {
            if (!fmu.c) status = fail("run before", "fmu");
            else status = run(&fmu, &cs, steps, x);
            memset(&cs, 0, sizeof cs);
        } else if (line[0] != '\n' && line[0] != '#') {
            status = fail("bad plan line:", line);
        }
    }
    fclose(plan);
    unload(&fmu);
    return status;
}
