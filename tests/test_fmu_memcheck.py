"""Memory: a 1000-step run of each FMU from a small C host, under valgrind memcheck.

The host dlopen()s the binary with RTLD_NOW (so an unresolved libm symbol would fail here, as
in any plain C importer), runs the full life cycle including FMU-state get/set/serialize, a
rejected NaN input and a reset, and frees everything.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

HOST_C = r"""
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

#define LOAD(fn) fmi2##fn##TYPE *fn = (fmi2##fn##TYPE *)dlsym(lib, "fmi2" #fn); \
    if (!fn) { fprintf(stderr, "missing fmi2" #fn "\n"); return 2; }
#define CHECK(x) do { if ((x) > fmi2Warning) { fprintf(stderr, "fail: %s\n", #x); return 3; } } \
    while (0)

int main(int argc, char **argv)
{
    fmi2ValueReference in[16], out[64];
    fmi2Real vin[16], vout[64];
    size_t nin = 0, nout = 0, k, size;
    int i, step;
    double t = 0.0, h = 1e-3, nan = NAN;
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2FMUstate state = NULL, state2 = NULL;
    fmi2Byte *buf;
    if (argc < 3) return 1;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    for (i = 3; i < argc; i++) {
        if (nin == 16 || nout == 64) { fprintf(stderr, "too many variables\n"); return 1; }
        if (argv[i][0] == 'i') in[nin++] = (fmi2ValueReference)atoi(argv[i] + 2);
        else out[nout++] = (fmi2ValueReference)atoi(argv[i] + 2);
    }
    {
        LOAD(Instantiate) LOAD(FreeInstance) LOAD(SetupExperiment)
        LOAD(EnterInitializationMode) LOAD(ExitInitializationMode) LOAD(DoStep)
        LOAD(SetReal) LOAD(GetReal) LOAD(Terminate) LOAD(Reset) LOAD(GetFMUstate)
        LOAD(SetFMUstate) LOAD(FreeFMUstate) LOAD(SerializedFMUstateSize)
        LOAD(SerializeFMUstate) LOAD(DeSerializeFMUstate)
        c = Instantiate("host", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2True);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
        CHECK(SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(EnterInitializationMode(c));
        CHECK(ExitInitializationMode(c));
        for (step = 0; step < 1000; step++) {
            for (k = 0; k < nin; k++) vin[k] = 0.1 + 0.001 * sin(0.01 * step + (double)k);
            CHECK(SetReal(c, in, nin, vin));
            CHECK(DoStep(c, t, h, fmi2True));
            t += h;
            CHECK(GetReal(c, out, nout, vout));
            if (step == 500) CHECK(GetFMUstate(c, &state));
        }
        CHECK(SetFMUstate(c, state));
        CHECK(SerializedFMUstateSize(c, state, &size));
        buf = (fmi2Byte *)malloc(size);
        CHECK(SerializeFMUstate(c, state, buf, size));
        CHECK(DeSerializeFMUstate(c, buf, size, &state2));
        CHECK(SetFMUstate(c, state2));
        free(buf);
        CHECK(FreeFMUstate(c, &state));
        CHECK(FreeFMUstate(c, &state2));
        if (nin > 0 && SetReal(c, in, 1, &nan) != fmi2Error) return 5;
        CHECK(Reset(c));
        CHECK(SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(EnterInitializationMode(c));
        CHECK(ExitInitializationMode(c));
        CHECK(DoStep(c, 0.0, h, fmi2True));
        CHECK(Terminate(c));
        FreeInstance(c);
    }
    dlclose(lib);
    printf("ok\n");
    return 0;
}
"""


@pytest.fixture(scope="module")
def host_exe(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("host")
    with zipfile.ZipFile(fmus["pwm"]) as z:
        for name in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
            (d / name).write_bytes(z.read(f"sources/{name}"))
    (d / "host.c").write_text(HOST_C)
    exe = d / "host"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", f"-I{d}",
                    "-o", str(exe), str(d / "host.c"), "-ldl", "-lm"], check=True)
    return exe


def _args(fmu: Path, dest: Path) -> list[str]:
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    so = dest / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    args = [str(so), md.guid]
    for v in md.modelVariables:
        if v.type == "Real" and v.causality == "input":
            args.append(f"i:{v.valueReference}")
        elif v.type == "Real" and v.causality == "output":
            args.append(f"o:{v.valueReference}")
    return args


@pytest.mark.parametrize("model", ["pwm", "road", "qov", "observer", "fullcar"])
def test_c_host_runs_clean_under_valgrind(
    fmus: dict[str, Path], host_exe: Path, tmp_path: Path, model: str
) -> None:
    args = _args(fmus[model], tmp_path)
    plain = subprocess.run([str(host_exe), *args], capture_output=True, text=True, timeout=60)
    assert plain.returncode == 0 and plain.stdout.strip() == "ok", plain.stderr
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind not installed (.ci/run installs it)")
    proc = subprocess.run(
        [valgrind, "--leak-check=full", "--error-exitcode=99", str(host_exe), *args],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr
    assert "definitely lost: 0 bytes" in proc.stderr or "no leaks are possible" in proc.stderr
