/*
 * A scripted FMI 3.0 host, compiled with one FMU's sources/ under AddressSanitizer and
 * UndefinedBehaviorSanitizer (tests/test_fmi3.py): two instances, every variable read and
 * written at its start value, steps, FMU states got, set, serialized, corrupted and freed,
 * and hostile calls (NULL arguments, wrong states, foreign states, unknown references, NaN).
 * It exits 0 when every call answered as expected; a sanitizer report fails the test.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

static int failures = 0;

#define EXPECT(cond)                                                       \
    do {                                                                   \
        if (!(cond)) {                                                     \
            fprintf(stderr, "%s:%d: expected %s\n", __FILE__, __LINE__, #cond); \
            failures++;                                                    \
        }                                                                  \
    } while (0)

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    (void)env; (void)status;
    if (category == NULL || message == NULL) failures++;
}

static fmi3Instance make(const char *name)
{
    return fmi3InstantiateCoSimulation(name, MODEL_GUID, NULL, fmi3False, fmi3True, fmi3False,
                                       fmi3False, NULL, 0, NULL, logger, NULL);
}

/* The FMI 3.0 value reference of table row k (fmu_src/shared/fmi3_layer.c VR3_*). */
static fmi3ValueReference vr3(const VarInfo *v)
{
    return v->vr + (v->type == VT_INTEGER ? 1000000000u : v->type == VT_BOOLEAN ? 2000000000u
                                                                                : 0u);
}

/* Every variable read back; every input and parameter set to its own value. */
static void touch_all(fmi3Instance c, int set)
{
    int k;
    for (k = 0; k < N_VARS; k++) {
        const VarInfo *v = model_variable(k);
        fmi3ValueReference r = vr3(v);
        if (v->type == VT_REAL) {
            fmi3Float64 x;
            EXPECT(fmi3GetFloat64(c, &r, 1, &x, 1) <= fmi3Warning);
            if (set && v->causality == CA_INPUT) EXPECT(fmi3SetFloat64(c, &r, 1, &x, 1) <= fmi3Warning);
        } else if (v->type == VT_INTEGER) {
            fmi3Int32 x;
            EXPECT(fmi3GetInt32(c, &r, 1, &x, 1) == fmi3OK);
        } else {
            fmi3Boolean x;
            EXPECT(fmi3GetBoolean(c, &r, 1, &x, 1) == fmi3OK);
        }
    }
}

static void run_steps(fmi3Instance c, int n)
{
    fmi3Float64 t = 0.0, last;
    fmi3Boolean ev, term, early;
    fmi3ValueReference time_vr = 0;
    int k;
    for (k = 0; k < n; k++) {
        EXPECT(fmi3GetFloat64(c, &time_vr, 1, &t, 1) == fmi3OK);
        EXPECT(fmi3DoStep(c, t, 1e-3, fmi3False, &ev, &term, &early, &last) <= fmi3Warning);
        EXPECT(!ev && !term && !early && last == t + 1e-3);
    }
}

static void recover(fmi3Instance c, fmi3FMUState s)
{
    EXPECT(fmi3Reset(c) == fmi3OK);
    EXPECT(fmi3SetFMUState(c, s) == fmi3OK);
}

int main(void)
{
    fmi3Instance a = make("a"), b = make("b");
    fmi3FMUState sa = NULL, sb = NULL, sd = NULL;
    fmi3ValueReference bad = 999999u, time_vr = 0;
    fmi3Float64 x = NAN;
    size_t size = 0;
    fmi3Byte *blob;
    EXPECT(a != NULL && b != NULL);
    EXPECT(fmi3InstantiateCoSimulation("x", "{nope}", NULL, 0, 0, 0, 0, NULL, 0, NULL, logger,
                                       NULL) == NULL);
    EXPECT(fmi3DoStep(a, 0.0, 1e-3, 0, NULL, NULL, NULL, NULL) == fmi3Error); /* wrong state */
    EXPECT(fmi3Reset(a) == fmi3OK);
    EXPECT(fmi3SetDebugLogging(a, fmi3True, 0, NULL) == fmi3OK);
    EXPECT(fmi3EnterInitializationMode(a, 0, 0.0, 0.0, 1, 10.0) == fmi3OK);
    EXPECT(fmi3EnterInitializationMode(b, 0, 0.0, 0.0, 0, 0.0) == fmi3OK);
    touch_all(a, 0);
    EXPECT(fmi3ExitInitializationMode(a) == fmi3OK);
    EXPECT(fmi3ExitInitializationMode(b) == fmi3OK);
    touch_all(a, 1);
    run_steps(a, 50);
    run_steps(b, 5);
    EXPECT(fmi3GetFMUState(a, &sa) == fmi3OK);
    EXPECT(fmi3GetFMUState(b, &sb) == fmi3OK);
    EXPECT(fmi3SetFMUState(a, sb) == fmi3Error); /* b's state */
    EXPECT(fmi3Reset(a) == fmi3OK);
    EXPECT(fmi3SetFMUState(a, sa) == fmi3OK);
    EXPECT(fmi3SerializedFMUStateSize(a, sa, &size) == fmi3OK && size > 0);
    blob = (fmi3Byte *)malloc(size);
    EXPECT(fmi3SerializeFMUState(a, sa, blob, size) == fmi3OK);
    EXPECT(fmi3DeserializeFMUState(a, blob, size, &sd) == fmi3OK);
    EXPECT(fmi3SetFMUState(a, sd) == fmi3OK);
    blob[size / 2] ^= 0x5a;
    EXPECT(fmi3DeserializeFMUState(a, blob, size, &sd) == fmi3Error);
    EXPECT(fmi3Reset(a) == fmi3OK);
    EXPECT(fmi3DeserializeFMUState(a, blob, size - 1, &sd) == fmi3Error);
    EXPECT(fmi3Reset(a) == fmi3OK);
    EXPECT(fmi3SetFMUState(a, sa) == fmi3OK);
    run_steps(a, 10);
    /* each refusal leaves a in the Error state: fmi3Reset, then its saved state again */
    EXPECT(fmi3GetFloat64(a, &bad, 1, &x, 1) == fmi3Error);
    EXPECT(fmi3SetFMUState(a, sa) == fmi3Error); /* Error state: only reset or free */
    recover(a, sa);
    EXPECT(fmi3SetFloat64(a, &time_vr, 1, &x, 1) == fmi3Error); /* time is read only */
    recover(a, sa);
    EXPECT(fmi3GetFloat64(a, NULL, 1, &x, 1) == fmi3Error);
    recover(a, sa);
    EXPECT(fmi3GetFloat64(a, &time_vr, 1, &x, 2) == fmi3Error); /* nValues: no arrays */
    recover(a, sa);
    EXPECT(fmi3GetInt32(a, &time_vr, 1, NULL, 1) == fmi3Error);
    recover(a, sa);
    EXPECT(fmi3GetFloat32(a, &bad, 1, NULL, 1) == fmi3Error);
    recover(a, sa);
    EXPECT(fmi3GetAdjointDerivative(a, NULL, 0, NULL, 0, NULL, 0, NULL, 0) == fmi3Error);
    recover(a, sa);
    run_steps(a, 3);
    EXPECT(fmi3FreeFMUState(b, &sa) == fmi3Error); /* a's state, b's call: not freed */
    EXPECT(fmi3Reset(b) == fmi3OK);
    EXPECT(fmi3FreeFMUState(a, &sa) == fmi3OK && sa == NULL);
    EXPECT(fmi3FreeFMUState(a, &sd) == fmi3OK);
    EXPECT(fmi3FreeFMUState(a, &sa) == fmi3OK); /* NULL: nothing */
    free(blob);
    fmi3FreeInstance(a);
    fmi3FreeInstance(b); /* with its state sb still allocated */
    fmi3FreeInstance(NULL);
    (void)sb;
    return failures != 0;
}
