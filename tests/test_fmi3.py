"""The FMI 3.0 co-simulation variants of the FMUs (issue 24): valid, bit-identical to their
FMI 2.0 twins, the same FMU state round trips, the same refusals, buildable sources."""

from __future__ import annotations

import math
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu

from cosim.fmu import MODELS, build_fmus, declarations
from cosim.fmu.build import FMI3_FOLDER
from cosim.fmu.declaration import ModelDeclaration
from cosim.fmu.fmi3 import FMI3_VR_OFFSET, fmi3_variables
from cosim.fmu.generate import c_sources
from cosim.fmu.reference import run_reference
from cosim.master.fmi_versions import array_elements, array_start
from oracles.placeholder import session_starts

ALL = list(MODELS)


@pytest.fixture(scope="module")
def fmus3(fmus: dict[str, Path]) -> dict[str, Path]:
    """The FMI 3.0 FMUs, built beside the session's FMI 2.0 ones (in their fmi3/)."""
    out = build_fmus(fmus["pwm"].parent, fmi=3, **session_starts())
    assert {p.parent.name for p in out.values()} == {FMI3_FOLDER}
    assert {p.name for p in out.values()} == {fmus[m].name for m in out}
    return out


@pytest.fixture(scope="module")
def decls() -> dict[str, ModelDeclaration]:
    return declarations(**session_starts())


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


# ---------------------------------------------------------------- a host for raw calls


class _Host:
    """An fmpy slave of an FMU (``cls``: FMU2Slave or FMU3Slave) whose logger keeps every
    message, with its variables' value references by name."""

    def __init__(self, cls: type, fmu: Path, tmp: Path, name: str) -> None:
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.s = cls(guid=self.md.guid, unzipDirectory=extract(str(fmu), str(tmp)),
                     modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)

    def refused(self, call: Any, *args: Any) -> str:
        """The message of a call refused with fmi2Error / fmi3Error."""
        self.log.clear()
        with pytest.raises(FMICallException, match="status 3"):
            call(*args)
        return self.log[-1][1]


class Host3(_Host):
    """An instantiated, initialized FMU3Slave that keeps every logged message."""

    def __init__(self, fmu: Path, tmp: Path, init: bool = True) -> None:
        super().__init__(FMU3Slave, fmu, tmp, "fmi3")

        def log(env: Any, status: int, category: bytes, message: bytes) -> None:
            self.log.append((status, message.decode()))

        self.s.instantiate(logMessage=log)
        if init:
            self.s.enterInitializationMode(startTime=0.0)
            self.s.exitInitializationMode()

    def outputs(self) -> list[float]:
        outs = [v for v in self.md.modelVariables if v.causality == "output"]
        return self.s.getFloat64([v.valueReference for v in outs],
                                 sum(math.prod(v.shape or ()) for v in outs))

    def drive(self, k: int) -> None:
        """Every Real input (an array: each element) at a value of step k inside its limits
        (a varying signal)."""
        ins = [v for v in self.md.modelVariables
               if v.causality == "input" and v.type == "Float64"]
        vals = []
        for v in ins:
            lo = float(v.min) if v.min is not None else -1.0
            hi = float(v.max) if v.max is not None else 1.0
            lo, hi = max(lo, -1.0), min(hi, 1.0)
            for _ in range(math.prod(v.shape or ())):
                vals.append((lo + hi) / 2 + 0.4 * (hi - lo) * np.sin(0.3 * k + len(vals)))
        if ins:
            self.s.setFloat64([v.valueReference for v in ins], vals)

    def steps(self, n: int, k0: int = 0, h: float = 1e-3) -> list[list[float]]:
        """n steps driven from step k0: [time, outputs...] after each."""
        out = []
        for k in range(k0, k0 + n):
            self.drive(k)
            t = self.s.getFloat64([self.vr["time"]])[0]
            self.s.doStep(t, h)
            out.append([self.s.getFloat64([self.vr["time"]])[0], *self.outputs()])
        return out

    def close(self) -> None:
        self.s.freeInstance()


@pytest.fixture
def host(fmus3: dict[str, Path], tmp_path: Path) -> Iterator[Any]:
    made: list[Host3] = []

    def make(model: str, init: bool = True) -> Host3:
        h = Host3(fmus3[model], tmp_path / f"{model}{len(made)}", init)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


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


class Host2(_Host):
    """The FMI 2.0 twin, with a capturing logger (for the messages to compare)."""

    def __init__(self, fmu: Path, tmp: Path) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        super().__init__(FMU2Slave, fmu, tmp, "fmi2")

        def log(env: Any, inst: Any, status: int, cat: bytes, msg: bytes) -> None:
            self.log.append((status, msg.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.s.instantiate(callbacks=cb)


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
ARRAYS = {
    "observer": {"L": (5, 2), "L_bias": (6, 2), "schedule_u": (9,), "L_schedule": (8, 5, 2),
                 "L_bank": (3, 9, 5, 2), "bank_schedule_points": (3,)},
    "carobserver": {"K": (43, 15), "m_s": (4,), "acc_s_fitted": (4,), "F_D_hat": (4,)},
    "fullcar": {"m_s": (4,), "m_us": (4,), "z_r": (4,), "u": (4,), "F_D": (4,),
                "u_eff": (4,)},
}


@pytest.mark.parametrize("model", sorted(ARRAYS))
def test_arrays_are_one_variable_with_their_dimensions(fmus3: dict[str, Path],
                                                       decls: dict[str, ModelDeclaration],
                                                       model: str) -> None:
    root = ET.fromstring(zipfile.ZipFile(fmus3[model]).read("modelDescription.xml"))
    found = {el.get("name"): el for el in root.find("ModelVariables")}
    for name, shape in ARRAYS[model].items():
        el = found[name]
        assert tuple(int(d.get("start")) for d in el.findall("Dimension")) == shape
        (note,) = el.iter("Annotation")
        elements = note.text.split()
        assert len(elements) == math.prod(shape)
        if el.get("causality") != "output":  # outputs have no start
            assert len(el.get("start").split()) == len(elements)
        first = decls[model].variable(elements[0])
        assert int(el.get("valueReference")) == first.vr + FMI3_VR_OFFSET[first.type]
        assert not set(elements) & set(found)  # no scalar aliases
    if model == "observer":  # row-major: the last index the fastest
        (note,) = found["L"].iter("Annotation")
        assert note.text.split()[:3] == ["L_11", "L_12", "L_21"]
    if model == "carobserver":
        (note,) = found["K"].iter("Annotation")
        assert note.text.split()[14:16] == ["K_z_def_fl_warp", "K_z_def_fr_acc_s_fl"]


def _init(h: Any) -> None:
    """Back to Initialization Mode after a refusal (fmi3Reset leaves the Error state)."""
    h.s.reset()
    h.s.enterInitializationMode(startTime=0.0)


def test_wrong_array_sizes_are_refused_naming_the_variable_and_both_sizes(host: Any) -> None:
    h = host("observer", init=False)
    L, acc_s, points = h.vr["L"], h.vr["acc_s"], h.vr["bank_schedule_points"]
    assert h.refused(h.s.setFloat64, [L], [0.0] * 7) == \
        "fmi3SetFloat64: L has 10 elements, 7 values given"
    _init(h)
    assert h.refused(h.s.getFloat64, [L], 11) == \
        "fmi3GetFloat64: L has 10 elements, 11 values given"
    _init(h)
    assert h.refused(h.s.getFloat64, [acc_s, L], 10) == \
        "fmi3GetFloat64: 10 values given for 2 variables of 11 elements (L has 10)"
    _init(h)
    assert h.refused(h.s.getFloat64, [acc_s], 2) == \
        "fmi3GetFloat64: acc_s has 1 element, 2 values given"
    _init(h)
    assert h.refused(h.s.setInt32, [points], [1, 1]) == \
        "fmi3SetInt32: bank_schedule_points has 3 elements, 2 values given"
    _init(h)
    assert h.refused(h.s.getInt32, [points], 4) == \
        "fmi3GetInt32: bank_schedule_points has 3 elements, 4 values given"
    _init(h)
    # an array's other elements have no FMI 3.0 value reference of their own
    assert h.refused(h.s.getFloat64, [L + 1], 1) == \
        f"fmi3GetFloat64: unknown value reference {L + 1}"
    _init(h)
    assert h.s.getInt32([points], 3) == [int(x) for x in
                                         next(v for v in h.md.modelVariables
                                              if v.name == "bank_schedule_points").start.split()]
    # each element under the FMI 2.0 rules, with their messages (the element's name)
    start = array_start(next(v for v in h.md.modelVariables if v.name == "L"))
    h.s.setFloat64([L], start)
    h.s.setFloat64([L], start)  # the kept request
    assert h.refused(h.s.setFloat64, [L], [*start[:3], math.nan, *start[4:]]) == \
        "fmi3SetFloat64: L_22 set to non-finite value nan at t=0"
    _init(h)
    h.s.exitInitializationMode()
    assert h.refused(h.s.setFloat64, [L], start) == \
        "fmi3SetFloat64: fixed parameter L_11 cannot be set in state StepComplete"


def test_a_gain_array_set_from_fmpy_is_the_fmi2_scalars(fmus: dict[str, Path],
                                                        fmus3: dict[str, Path],
                                                        decls: dict[str, ModelDeclaration]
                                                        ) -> None:
    """fmpy.simulate_fmu sets an FMI 3.0 array from a list (start_values): the observer's
    gain L as one array changes the estimate exactly as its ten FMI 2.0 scalars do."""
    from fmpy import simulate_fmu

    from cosim.fmu.reference import stimuli_array

    d = decls["observer"]
    names = [f"L_{i}{j}" for i in range(1, 6) for j in range(1, 3)]
    gain = [0.95 * float(d.variable(n).start) for n in names]  # A - L C stays Hurwitz
    outputs = [v.name for v in d.of("output")]

    def run(fmu: Path, starts: dict[str, Any]) -> np.ndarray:
        return simulate_fmu(str(fmu), start_time=0.0, stop_time=d.stop_time,
                            step_size=d.step_size, output_interval=d.step_size,
                            input=stimuli_array(d), output=outputs, start_values=starts,
                            fmi_type="CoSimulation")

    r2 = run(fmus["observer"], dict(zip(names, gain, strict=True)))
    r3 = run(fmus3["observer"], {"L": gain})
    base = run_reference(d, fmus3["observer"])
    for name in outputs:
        assert r2[name].tobytes() == r3[name].tobytes(), name
    assert r3["F_D_hat"].tobytes() != base["F_D_hat"].tobytes()  # the gain is used


def test_the_master_sets_array_elements_given_by_fmi2_name_as_whole_arrays(
        fmus3: dict[str, Path]) -> None:
    """cosim.master names variables as FMI 2.0 does: elements given as parameters are set with
    their array, the others at their starts; an element is connected as its array allows."""
    from cosim.master.fmi_versions import parameter_sets
    from cosim.master.instance import Instance
    from cosim.master.system import Component, SystemDefinitionError

    md = read_model_description(str(fmus3["observer"]))
    variables = {v.name: v for v in md.modelVariables}
    sets = parameter_sets(variables, array_elements(md, fmus3["observer"]),
                          {"L_12": 1.5, "m_s": 3.0, "L_51": -2.0}, lambda v, x, n: x)
    start = array_start(variables["L"])
    assert [(v.name, n) for v, _, n in sets] == [("L", "L"), ("m_s", "m_s")]
    assert sets[0][1] == [start[0], 1.5, *start[2:8], -2.0, start[9]]
    assert sets[1][1] == [3.0]
    inst = Instance(Component("obs", fmus3["observer"], {"L_22": 0.5}))
    try:
        array, k = inst.elements["L_22"]
        assert (array.name, k) == ("L", 3)
        with pytest.raises(SystemDefinitionError, match=r"obs\.L_11 is an element of the array "
                           r"L, a parameter, not a input \(connection\)"):
            inst.variable("L_11", ("input",), "connection")
        with pytest.raises(SystemDefinitionError, match="has no parameter 'L_61'"):
            inst.override({"L_61": 1.0})
    finally:
        inst.free()


@pytest.mark.parametrize(("array", "message"), [
    ('name = "m_s"\nelements = "m_s_{c}"\nrepeat = { c = ["fl", "xx"] }\ndescription = "d"',
     r"array #1 \('m_s'\): element m_s_xx is not a declared variable"),
    ('name = "mix"\nelements = "{n}"\nrepeat = { n = ["m_s_fl", "noise_seed"] }\n'
     'description = "d"', r"element noise_seed is a fixed Integer parameter, m_s_fl a fixed "
     r"Real parameter: the elements of an array are alike"),
    ('name = "k_s"\nelements = "m_s_{c}"\nrepeat = { c = ["fl", "fr"] }\ndescription = "d"',
     r"array k_s: the name is taken"),
    ('name = "m"\nelements = "m_s_{c}"\nrepeat = { c = ["fl"] }\ndescription = "d"\n'
     'unit = "kg"', r"an array has exactly the keys"),
    ('name = "m"\nelements = "m_s"\nrepeat = { c = ["fl"] }\ndescription = "d"',
     r"elements must be a name holding \{c\}"),
])
def test_bad_array_declarations_are_refused_naming_the_array(tmp_path: Path, array: str,
                                                            message: str) -> None:
    from cosim.fmu.declaration import FMU_SRC, DeclarationError, load_declaration

    src = (FMU_SRC / "fullcar" / "variables.toml").read_text()
    src = src[:src.index("[[array]]")]  # the declared arrays off, one bad one on
    bad = tmp_path / "fullcar"
    bad.mkdir()
    (bad / "variables.toml").write_text(src + "[[array]]\n" + array + "\n")
    with pytest.raises(DeclarationError, match=message):
        load_declaration(bad)
    taken = src + ('[[array]]\nname = "a"\nelements = "m_s_{c}"\nrepeat = { c = ["fl"] }\n'
                   'description = "d"\n[[array]]\nname = "b"\nelements = "m_s_{c}"\n'
                   'repeat = { c = ["fl", "fr"] }\ndescription = "d"\n')
    (bad / "variables.toml").write_text(taken)
    with pytest.raises(DeclarationError, match="element m_s_fl is already in array a"):
        load_declaration(bad)
