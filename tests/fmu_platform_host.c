/* A small FMI 2.0 co-simulation host that runs the same plan on a linux64 .so or a win64 .dll.
 *
 * Built twice by tests/test_fmu_platforms.py: with gcc (dlopen) and with mingw-w64
 * (LoadLibrary, run under wine). One process runs every case of the plan, so wine starts once.
 *
 * The plan (argv[1]) is a text file, one directive a line:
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
 * Every status worse than fmi2Warning ends the host with a message naming the call.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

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

typedef struct {
    Library lib;
    fmi2Component c;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2DoStepTYPE *DoStep;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2GetRealTYPE *GetReal;
    fmi2ResetTYPE *Reset;
} Fmu;

typedef struct {
    fmi2ValueReference real_vr[MAX_PORTS], int_vr[MAX_PORTS], in_vr[MAX_PORTS],
        out_vr[MAX_PORTS];
    fmi2Real real_value[MAX_PORTS], in_offset[MAX_PORTS], in_amp[MAX_PORTS],
        in_freq[MAX_PORTS];
    fmi2Integer int_value[MAX_PORTS];
    size_t n_real, n_int, n_in, n_out;
} Case;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)category;
    if (status > fmi2Warning) fprintf(stderr, "FMU: %s\n", message);
}

static int fail(const char *what, const char *where)
{
    fprintf(stderr, "host: %s %s\n", what, where);
    return 1;
}

#define LOAD(f, T, name) if (!((f) = (T *)symbol(fmu->lib, name))) return fail("missing", name)
#define CHECK(x, what) if ((x) > fmi2Warning) return fail("failed:", what)

static int load(Fmu *fmu, const char *path, const char *guid, fmi2CallbackFunctions *cb)
{
    fmu->lib = open_library(path);
    if (!fmu->lib) return fail("cannot load", path);
    LOAD(fmu->Instantiate, fmi2InstantiateTYPE, "fmi2Instantiate");
    LOAD(fmu->FreeInstance, fmi2FreeInstanceTYPE, "fmi2FreeInstance");
    LOAD(fmu->SetupExperiment, fmi2SetupExperimentTYPE, "fmi2SetupExperiment");
    LOAD(fmu->EnterInitializationMode, fmi2EnterInitializationModeTYPE,
         "fmi2EnterInitializationMode");
    LOAD(fmu->ExitInitializationMode, fmi2ExitInitializationModeTYPE,
         "fmi2ExitInitializationMode");
    LOAD(fmu->DoStep, fmi2DoStepTYPE, "fmi2DoStep");
    LOAD(fmu->SetReal, fmi2SetRealTYPE, "fmi2SetReal");
    LOAD(fmu->SetInteger, fmi2SetIntegerTYPE, "fmi2SetInteger");
    LOAD(fmu->GetReal, fmi2GetRealTYPE, "fmi2GetReal");
    LOAD(fmu->Reset, fmi2ResetTYPE, "fmi2Reset");
    fmu->c = fmu->Instantiate("host", fmi2CoSimulation, guid, "", cb, fmi2False, fmi2False);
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

static void inputs(const Case *cs, double t, fmi2Real *v)
{
    size_t k;
    double x;
    for (k = 0; k < cs->n_in; k++) {
        x = cs->in_freq[k] * t + 0.25 * (double)k;
        x -= floor(x);
        v[k] = cs->in_offset[k] + cs->in_amp[k] * (4.0 * fabs(x - 0.5) - 1.0);
    }
}

static int run(Fmu *fmu, const Case *cs, long steps, double h)
{
    fmi2Real vin[MAX_PORTS], vout[MAX_PORTS];
    double t = 0.0;
    long step;
    size_t k;
    CHECK(fmu->SetupExperiment(fmu->c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
          "fmi2SetupExperiment");
    CHECK(fmu->SetReal(fmu->c, cs->real_vr, cs->n_real, cs->real_value), "fmi2SetReal");
    CHECK(fmu->SetInteger(fmu->c, cs->int_vr, cs->n_int, cs->int_value), "fmi2SetInteger");
    CHECK(fmu->EnterInitializationMode(fmu->c), "fmi2EnterInitializationMode");
    inputs(cs, 0.0, vin);
    CHECK(fmu->SetReal(fmu->c, cs->in_vr, cs->n_in, vin), "fmi2SetReal");
    CHECK(fmu->ExitInitializationMode(fmu->c), "fmi2ExitInitializationMode");
    for (step = 0; step < steps; step++) {
        inputs(cs, t, vin);
        CHECK(fmu->SetReal(fmu->c, cs->in_vr, cs->n_in, vin), "fmi2SetReal");
        CHECK(fmu->DoStep(fmu->c, t, h, fmi2True), "fmi2DoStep");
        t = (double)(step + 1) * h;
        CHECK(fmu->GetReal(fmu->c, cs->out_vr, cs->n_out, vout), "fmi2GetReal");
        for (k = 0; k < cs->n_out; k++) printf(k ? " %.17g" : "%.17g", vout[k]);
        printf("\n");
    }
    CHECK(fmu->Reset(fmu->c), "fmi2Reset");
    return 0;
}

int main(int argc, char **argv)
{
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    Fmu fmu;
    Case cs;
    char line[4096], a[2048], b[2048];
    double x, y, z;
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
            status = load(&fmu, a, b, &cb);
            printf("# %s\n", a);
        } else if (cs.n_real < MAX_PORTS && sscanf(line, "real %lf %lf", &x, &y) == 2) {
            cs.real_vr[cs.n_real] = (fmi2ValueReference)x;
            cs.real_value[cs.n_real++] = y;
        } else if (cs.n_int < MAX_PORTS && sscanf(line, "int %lf %lf", &x, &y) == 2) {
            cs.int_vr[cs.n_int] = (fmi2ValueReference)x;
            cs.int_value[cs.n_int++] = (fmi2Integer)y;
        } else if (cs.n_in < MAX_PORTS && sscanf(line, "in %lf %lf %lf %lf", &x, &y, &z,
                                                  &cs.in_freq[cs.n_in]) == 4) {
            cs.in_vr[cs.n_in] = (fmi2ValueReference)x;
            cs.in_offset[cs.n_in] = y;
            cs.in_amp[cs.n_in++] = z;
        } else if (cs.n_out < MAX_PORTS && sscanf(line, "out %lf", &x) == 1) {
            cs.out_vr[cs.n_out++] = (fmi2ValueReference)x;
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
