"""The FMI 3.0 co-simulation variants of the FMUs (issue 24): valid, bit-identical to their
FMI 2.0 twins, the same FMU state round trips, the same refusals, buildable sources."""

from __future__ import annotations

import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu

from cosim.fmu import MODELS, build_fmus
from cosim.fmu.declaration import ModelDeclaration
from cosim.fmu.fmi3 import FMI3_VR_OFFSET, fmi3_variables
from cosim.fmu.generate import c_sources
from cosim.fmu.reference import run_reference
from cosim.master.fmi_versions import array_elements, array_start
from fmi3_hosts import Host2
from oracles.placeholder import session_starts

ALL = list(MODELS)


@pytest.mark.parametrize("model", ALL)
def test_fmi3_fmu_is_valid(fmus3: dict[str, Path], model: str) -> None:
    assert validate_fmu(str(fmus3[model])) == []
    md = read_model_description(str(fmus3[model]))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    assert md.modelExchange is None


@pytest.mark.parametrize("model", ALL)
def test_same_variables_guid_and_value_references(fmus: dict[str, Path],
                                                  fmus3: dict[str, Path], model: str) -> None:
    """Every FMI 2.0 variable is an FMI 3.0 scalar of the same name, or an element of an
    FMI 3.0 array (named by its annotation) with its start; an array's value reference is its
    first element's."""
    md2 = read_model_description(str(fmus[model]))
    md3 = read_model_description(str(fmus3[model]))
    assert md3.guid == md2.guid
    v3 = {v.name: v for v in md3.modelVariables}
    assert v3.pop("time").causality == "independent"
    elements = array_elements(md3, extract(str(fmus3[model])))
    assert {a.name for a, _ in elements.values()} == {n for n, v in v3.items() if v.shape}
    scalars = [v.name for v in md2.modelVariables if v.name not in elements]
    assert [n for n, v in v3.items() if not v.shape] == scalars
    for v in md2.modelVariables:
        w, k = elements.get(v.name, (v3.get(v.name), None))
        assert (w.causality, w.variability) == (v.causality, v.variability), v.name
        if k is None:
            assert w.valueReference == v.valueReference + FMI3_VR_OFFSET[v.type]
            assert (w.start, w.min, w.max) == (v.start, v.min, v.max), v.name
            continue
        if v.start is not None:  # outputs have none
            assert array_start(w)[k] == v._python_type(v.start), v.name
        if k == 0:
            assert w.valueReference == v.valueReference + FMI3_VR_OFFSET[v.type]


@pytest.mark.parametrize("model", ALL)
def test_outputs_bit_identical_to_fmi2(fmus: dict[str, Path], fmus3: dict[str, Path],
                                       decls: dict[str, ModelDeclaration], model: str) -> None:
    """The declaration's reference run (its stimuli, its step) through fmpy on both."""
    r2 = run_reference(decls[model], fmus[model])
    r3 = run_reference(decls[model], fmus3[model])
    assert len(r2) == len(r3) > 10
    columns = _fmi3_columns(decls[model])
    assert [c for c, _ in columns.values()] == \
        [n for n in r3.dtype.names for _ in range(max(1, r3[n][0].size))]
    for name in r2.dtype.names:
        column, k = columns[name]
        got = r3[column] if k is None else r3[column][:, k]
        assert r2[name].tobytes() == np.ascontiguousarray(got).tobytes(), name


def _fmi3_columns(decl: ModelDeclaration) -> dict[str, tuple[str, int | None]]:
    """{FMI 2.0 output column: (FMI 3.0 column, element index or None)} of a reference run."""
    out: dict[str, tuple[str, int | None]] = {"time": ("time", None)}
    for v3 in fmi3_variables(decl):
        if v3.first.causality == "output":
            out.update((e.name, (v3.name, k if v3.shape else None))
                       for k, e in enumerate(v3.elements))
    return out


def _ref_csv(fmu: Path) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        (name,) = [n for n in z.namelist() if n.endswith("-ref.csv")]
        return z.read(name)


@pytest.mark.parametrize("model", ALL)
def test_shipped_reference_results_are_the_fmi2_ones(fmus: dict[str, Path],
                                                     fmus3: dict[str, Path],
                                                     decls: dict[str, ModelDeclaration],
                                                     model: str) -> None:
    """The same CSV where every output is a scalar; an array output is one column of its
    elements, which fmpy's write_csv writes with 16 digits."""
    if not any(a.elements[0] in {v.name for v in decls[model].of("output")}
               for a in decls[model].arrays):
        assert _ref_csv(fmus3[model]) == _ref_csv(fmus[model])
        return
    rows2 = [line.split(",") for line in _ref_csv(fmus[model]).decode().splitlines()]
    rows3 = [line.split(",") for line in _ref_csv(fmus3[model]).decode().splitlines()]
    head2, head3 = [h.strip('"') for h in rows2[0]], [h.strip('"') for h in rows3[0]]
    columns = _fmi3_columns(decls[model])
    assert len(rows2) == len(rows3)
    for r2, r3 in zip(rows2[1:], rows3[1:], strict=True):
        for name, text in zip(head2, r2, strict=True):
            column, k = columns[name]
            cell = r3[head3.index(column)]
            if k is None:
                assert cell == text, name
            else:
                assert float(cell.split()[k]) == pytest.approx(float(text), rel=1e-15, abs=0)


@pytest.mark.parametrize("model", ALL)
def test_fmu_state_round_trips_bit_identical(host: Any, model: str) -> None:
    h = host(model)
    h.steps(20)
    state = h.s.getFMUState()
    first = h.steps(30, 20)
    if model not in ("pwm", "road"):  # their outputs are functions of time (its column)
        assert len({tuple(row[1:]) for row in first}) > 1  # the outputs move
    h.s.setFMUState(state)
    assert h.steps(30, 20) == first
    blob = h.s.serializeFMUState(state)
    h.s.freeFMUState(state)
    restored = h.s.deserializeFMUState(blob)
    h.s.setFMUState(restored)
    assert h.steps(30, 20) == first
    h.s.freeFMUState(restored)


def _fmi3_text(msg: str) -> str:
    """An FMI 2.0 layer message as the FMI 3.0 layer words it (its function names)."""
    for a, b in (("fmi2SetReal", "fmi3SetFloat64"), ("fmi2GetReal", "fmi3GetFloat64"),
                 ("fmi2SetInteger", "fmi3SetInt32"), ("fmi2DoStep", "fmi3DoStep"),
                 ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode")):
        msg = msg.replace(a, b)
    return msg


def test_hostile_calls_are_refused_as_fmi2_refuses_them(host: Any, fmus: dict[str, Path],
                                                        tmp_path: Path) -> None:
    h3 = host("qov")
    h2 = Host2(fmus["qov"], tmp_path / "qov2")
    h2.s.setupExperiment(startTime=0.0)
    h2.s.enterInitializationMode()
    h2.s.exitInitializationMode()
    try:
        z2, z3 = h2.vr["z_r"], h3.vr["z_r"]
        for bad in (float("nan"), float("inf"), 1e3, -1e3):
            m2 = h2.refused(h2.s.setReal, [z2], [bad])
            assert h3.refused(h3.s.setFloat64, [z3], [bad]) == _fmi3_text(m2)
            assert "z_r" in m2
            h2.s.reset()
            h3.s.reset()
            for h in (h2, h3):  # the Error state is left by a reset, as in FMI 2.0
                if h is h2:
                    h.s.setupExperiment(startTime=0.0)
                    h.s.enterInitializationMode()
                else:
                    h.s.enterInitializationMode(startTime=0.0)
                h.s.exitInitializationMode()
        # a fixed parameter in Step Mode
        k = next(v.name for v in h2.md.modelVariables
                 if v.causality == "parameter" and v.variability == "fixed" and v.type == "Real")
        m2 = h2.refused(h2.s.setReal, [h2.vr[k]], [1.0])
        assert h3.refused(h3.s.setFloat64, [h3.vr[k]], [1.0]) == _fmi3_text(m2)
    finally:
        h2.s.freeInstance()


def test_bad_integer_parameter_and_corrupt_state_are_refused_as_in_fmi2(
        host: Any, fmus: dict[str, Path], tmp_path: Path) -> None:
    h3 = host("fullcar", init=False)
    h2 = Host2(fmus["fullcar"], tmp_path / "car2")
    try:
        h2.s.setInteger([h2.vr["damper_lag"]], [5])
        h3.s.setInt32([h3.vr["damper_lag"]], [5])
        h2.s.setupExperiment(startTime=0.0)
        h2.s.enterInitializationMode()
        h3.s.enterInitializationMode(startTime=0.0)
        h2.log.clear()
        h3.log.clear()
        with pytest.raises(FMICallException, match="status 3"):
            h2.s.exitInitializationMode()
        with pytest.raises(FMICallException, match="status 3"):
            h3.s.exitInitializationMode()
        assert any("damper_lag = 5" in m for _, m in h2.log)
        assert [_fmi3_text(m) for _, m in h2.log] == [m for _, m in h3.log]
    finally:
        h2.s.freeInstance()
    h = host("qov")
    h.steps(5)
    blob = bytearray(h.s.serializeFMUState(h.s.getFMUState()))
    blob[len(blob) // 2] ^= 0x10
    assert h.refused(h.s.deserializeFMUState, bytes(blob)) == \
        "fmi3DeserializeFMUState: rejected: checksum mismatch (corrupt bytes)"


def test_wrong_state_and_wrong_instance_calls_are_refused(host: Any, fmus3: dict[str, Path],
                                                          tmp_path: Path) -> None:
    h = host("pwm", init=False)
    assert h.refused(h.s.doStep, 0.0, 1e-3) == \
        "fmi3DoStep: illegal call in state Instantiated"
    h = host("pwm")
    assert h.refused(h.s.enterInitializationMode) == \
        "fmi3EnterInitializationMode: illegal call in state StepComplete"
    h = host("pwm")
    assert "does not match the FMU time" in h.refused(h.s.doStep, 1.0, 1e-3)
    h = host("pwm")
    assert "not supported (hasEventMode=false)" in h.refused(h.s.enterEventMode)
    # another FMU's state is never read
    other = host("road")
    theirs = other.s.getFMUState()
    h = host("pwm")
    assert "is not a state made by this instance" in h.refused(h.s.setFMUState, theirs)
    # event mode is refused at instantiation, with a message
    s = FMU3Slave(guid=h.md.guid, unzipDirectory=extract(str(fmus3["pwm"]), str(tmp_path / "e")),
                  modelIdentifier="PwmSignal")
    msgs: list[str] = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        s.instantiate(eventModeUsed=True,
                      logMessage=lambda env, st, cat, msg: msgs.append(msg.decode()))
    assert msgs == ["fmi3InstantiateCoSimulation: PwmSignal has no event mode "
                    "(hasEventMode=false)"]


def test_logging_categories_as_in_fmi2(fmus3: dict[str, Path], tmp_path: Path) -> None:
    md = read_model_description(str(fmus3["pwm"]))
    assert [c.name for c in md.logCategories] == [
        "logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError",
        "logStatusFatal", "logCalls"]
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmus3["pwm"]), str(tmp_path)),
                  modelIdentifier="PwmSignal", instanceName="logged")
    log: list[tuple[int, str, str]] = []
    s.instantiate(loggingOn=True, logMessage=lambda env, st, cat, msg:
                  log.append((st, cat.decode(), msg.decode())))
    try:
        assert log == [(0, "logEvents", "fmi3InstantiateCoSimulation: PwmSignal instance "
                                        "logged")]
        s.setDebugLogging(True, ["logCalls"])
        s.enterInitializationMode(startTime=0.0)
        assert log[-1] == (0, "logCalls",
                           "fmi3EnterInitializationMode (state Instantiated, t=0)")
        with pytest.raises(FMICallException):
            s.setDebugLogging(True, ["logNothing"])
        assert log[-1] == (3, "logStatusError",
                           "fmi3SetDebugLogging: unknown log category logNothing")
    finally:
        s.freeInstance()


def test_integers_and_time_use_the_fmi3_value_references(host: Any) -> None:
    h = host("pwm", init=False)
    mode = next(v for v in h.md.modelVariables if v.name == "mode")
    assert mode.valueReference == 1 + FMI3_VR_OFFSET["Integer"]
    h.s.setInt32([mode.valueReference], [0])
    h.s.enterInitializationMode(startTime=0.25)
    h.s.exitInitializationMode()
    assert h.s.getInt32([mode.valueReference]) == [0]
    assert h.s.getFloat64([h.vr["time"]]) == [0.25]
    assert "unknown value reference 1" in h.refused(h.s.getInt32, [1])  # a Real's


@pytest.mark.parametrize("model", ALL)
def test_build_description_names_files_in_the_fmu(fmus3: dict[str, Path],
                                                  decls: dict[str, ModelDeclaration],
                                                  model: str) -> None:
    (config,) = read_build_description(str(fmus3[model]))  # validated against the schema
    (files,) = config.sourceFileSets
    assert files.sourceFiles == c_sources(decls[model], 3)
    with zipfile.ZipFile(fmus3[model]) as z:
        names = set(z.namelist())
    assert {f"sources/{f}" for f in files.sourceFiles} <= names
    assert files.includeDirectories == ["."]
    assert f"binaries/x86_64-linux/{config.modelIdentifier}.so" in names
    md = ET.fromstring(zipfile.ZipFile(fmus3[model]).read("modelDescription.xml"))
    vrs = [int(v.get("valueReference")) for v in md.find("ModelVariables")]
    assert len(vrs) == len(set(vrs))  # unique across types (FMI 3.0)
    assert sorted(vrs[1:]) == sorted(v3.vr for v3 in fmi3_variables(decls[model]))


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_fmi3_sources_build_with_cmake(fmus3: dict[str, Path], tmp_path: Path) -> None:
    """sources/CMakeLists.txt builds the FMI 3.0 binary, with no undefined symbol, exporting
    the fmi3 functions only (the FMI 2.0 layer inside stays hidden)."""
    src = tmp_path / "fmu"
    with zipfile.ZipFile(fmus3["observer"]) as z:
        z.extractall(src)
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(src / "sources"), "-B", str(build)], check=True,
                   capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    so = build / "binaries" / "x86_64-linux" / "HinfObserver.so"
    assert so.is_file()
    proc = subprocess.run(["ldd", "-r", str(so)], capture_output=True, text=True)
    assert "undefined symbol" not in proc.stdout + proc.stderr
    syms = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                          text=True, check=True).stdout.split()
    exported = {s for s in syms if s.startswith("fmi")}
    assert exported and all(s.startswith("fmi3") for s in exported)
    assert np.all([s in exported for s in ("fmi3DoStep", "fmi3GetFloat64")])


def test_fmi_versions_parse_and_unknown_ones_are_usage_errors(
        capsys: pytest.CaptureFixture[str]) -> None:
    from cosim.cli import main
    from cosim.errors import EXIT_USAGE
    from cosim.fmu.build import BuildError, parse_fmi_versions

    assert parse_fmi_versions("3, 2") == (2, 3)
    assert parse_fmi_versions("2") == (2,)
    assert parse_fmi_versions([3]) == (3,)
    assert main(["build", "--fmi", "2,4"]) == EXIT_USAGE
    assert capsys.readouterr().err.strip() == \
        "cosim: error: --fmi: unknown FMI version '4'; known: 2, 3"
    with pytest.raises(BuildError, match="unknown FMI version 1"):
        build_fmus(None, models=["pwm"], fmi=1)


def test_fmi3_is_cached_apart_from_fmi2(fmus: dict[str, Path], fmus3: dict[str, Path]) -> None:
    """A second FMI 3.0 build of the same folder rebuilds nothing and leaves the FMI 2.0
    FMUs beside it as they were."""
    before = {m: (p.stat().st_mtime_ns, fmus3[m].stat().st_mtime_ns) for m, p in fmus.items()}
    again = build_fmus(fmus["pwm"].parent, fmi=3, **session_starts())
    assert again == fmus3
    assert {m: (p.stat().st_mtime_ns, fmus3[m].stat().st_mtime_ns)
            for m, p in fmus.items()} == before


# ---------------------------------------------------------------- arrays

#: Arrays of the FMI 3.0 variants (variables.toml [[array]]) and their shapes.
