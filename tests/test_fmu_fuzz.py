"""Fuzzing the FMUs: a seeded random FMI 2.0 call-sequence fuzzer (``tests/fuzz/fmi_fuzz.c``)
compiled with each FMU's own sources under AddressSanitizer and UndefinedBehaviorSanitizer.

Every model that ``cosim.fmu.MODELS`` lists is fuzzed; the harness finds the variables in
the FMU's generated variable table. It fails on any sanitizer report, on a call that does not
return within its time limit, and on fmi2GetReal answering fmi2OK (or fmi2Warning) with a
non-finite value. ``pytest tests/test_fmu_fuzz.py --fuzz-calls 200000`` is the long run.
"""

from __future__ import annotations

import os
import re
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from cosim.fmu import MODELS

HARNESS = Path(__file__).with_name("fuzz") / "fmi_fuzz.c"
SANITIZE = ("-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer")
CI_CALLS = 20_000
CALL_LIMIT_S = 2.0  # one call under the sanitizers, at most (an FMU call takes microseconds)


def _build(fmu: Path, dest: Path) -> Path:
    """The harness compiled together with the FMU's sources/ (its <SourceFiles>)."""
    with zipfile.ZipFile(fmu) as z:
        names = [n for n in z.namelist() if n.startswith("sources/")]
        z.extractall(dest, names)
        xml = ET.fromstring(z.read("modelDescription.xml"))
    files = [f.get("name") for f in xml.iterfind("CoSimulation/SourceFiles/File")]
    src = dest / "sources"
    exe = dest / "fuzz"
    cc = os.environ.get("CC", "gcc")
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", "-g", *SANITIZE,
           "-D_POSIX_C_SOURCE=200809L", f"-I{src}", "-o", str(exe), str(HARNESS),
           *(str(src / f) for f in files), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr  # gcc ships libasan and libubsan (Debian: yes)
    return exe


@pytest.mark.parametrize("model", list(MODELS))
def test_random_fmi_call_sequences_under_sanitizers(fmus: dict[str, Path], model: str,
                                                    tmp_path: Path,
                                                    request: pytest.FixtureRequest) -> None:
    calls = request.config.getoption("--fuzz-calls") or CI_CALLS
    seed = request.config.getoption("--fuzz-seed")
    exe = _build(fmus[model], tmp_path)
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=86",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1:exitcode=87"}
    proc = subprocess.run([str(exe), str(calls), str(seed), str(CALL_LIMIT_S)],
                          capture_output=True, text=True, env=env,
                          timeout=60 + calls * 0.01)
    report = (proc.stdout + proc.stderr)[-4000:]
    assert proc.returncode == 0, report
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, report
    summary = proc.stdout.strip().splitlines()[-1]
    print(summary)  # pytest -s shows the counts of the run
    match = re.search(r": (\d+) calls, .* 0 violations$", summary)
    assert match and int(match.group(1)) > 0.99 * calls, summary
