"""cosim.master.ssp: the SSP 1.0 export, validated by fmpy and run by two independent masters.

The runs are shortened to 2 s (test1/test4 with the bumps moved into the window) so that the
cross-master checks stay fast. The runs take a design other than the one the observer FMU
carries as start values (the default), so agreeing with our run proves that the SSD
parameter bindings (Real gains, Integer road/PWM modes and seeds) were applied.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd

import cosim
from cosim.cli import main
from cosim.design.cache import design_for
from cosim.errors import EXIT_BAD_INPUT
from cosim.experiments.experiment import CONNECTIONS, scenario_system
from cosim.experiments.scenario import Scenario, load_scenario
from cosim.master import Connection, System, simulate
from cosim.master.ssp import NS, SSD_NAME, export_ssp, fmpy_parameter_set, read_step

DURATION = 2.0  # s
COMPARED = ("plant.F_D", "observer.F_D_hat", "pwm.u")


def _short(name: str) -> Scenario:
    """A scenario cut to DURATION, with the bumps moved to 0.3 s, 0.8 s, ... (inside it)."""
    sc = load_scenario(name)
    road = {**sc.road, "bump_start": 0.3, "bump_spacing": 0.5}
    return dataclasses.replace(sc, duration=DURATION, road=road)


@pytest.fixture(scope="module", params=["test1", "test4"])
def case(request: pytest.FixtureRequest, fmus: dict[str, Path],
         tmp_path_factory: pytest.TempPathFactory) -> tuple[System, Path, object]:
    """(system, exported .ssp, our Jacobi result) of a shortened scenario."""
    sc = _short(request.param)
    other = dataclasses.replace(sc.design, model_error_weight=0.5 * sc.design.model_error_weight)
    system = scenario_system(sc, design_for(sc.params, other), fmus, algorithm="jacobi")
    ssp = export_ssp(system, tmp_path_factory.mktemp("ssp") / f"{sc.name}.ssp", name=sc.name,
                     description=sc.description)
    return system, ssp, simulate(system, "jacobi", progress=False)


def _rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(a - ref).max() / max(np.abs(ref).max(), 1e-300))


# --------------------------------------------------------------------------- the package


def test_package_layout_and_schema(case: tuple[System, Path, object]) -> None:
    system, ssp, _ = case
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
    assert names == {SSD_NAME, "resources/RoadProfile.fmu", "resources/PwmSignal.fmu",
                     "resources/QoVPlant.fmu", "resources/HinfObserver.fmu"}
    ssd = read_ssd(str(ssp), validate=True)  # fmpy's SSD 1.0 XML-schema validation
    comps = {c.name: c for c in ssd.system.elements}
    assert list(comps) == ["road", "pwm", "plant", "observer"]
    assert {c.type for c in comps.values()} == {"application/x-fmu-sharedlibrary"}
    assert comps["plant"].source == "resources/QoVPlant.fmu"
    got = [Connection(c.startElement, c.startConnector, c.endElement, c.endConnector)
           for c in ssd.system.connections]
    assert got == [Connection.parse(c) for c in CONNECTIONS]
    kinds = {(c.name, k.name): k.kind for c in comps.values() for k in c.connectors}
    for c in got:
        assert kinds[c.src, c.src_var] == "output" and kinds[c.dst, c.dst_var] == "input"
    assert read_step(ssp) == system.step
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read(SSD_NAME))
    assert root.get("generationTool") == f"cosim {cosim.__version__}"
    # OMSimulator's loader makes a system only of one that carries its master (else its
    # command line stops with "[NewSystem] internal error")
    from cosim.master.ssp import NS

    (master,) = root.findall("ssd:System/ssd:Annotations/ssc:Annotation[@type="
                             "'org.openmodelica']/oms:Annotations/oms:SimulationInformation/"
                             "oms:FixedStepMaster", NS)
    assert master.get("description") == "oms-ma"
    assert float(master.get("stepSize")) == system.step
    assert list(root.find("ssd:System", NS))[-1].tag.endswith("Annotations")  # schema order


def test_parameter_bindings_carry_every_value_with_its_type(
        case: tuple[System, Path, object]) -> None:
    system, ssp, _ = case
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read(SSD_NAME))
    de = root.find("ssd:DefaultExperiment", NS)
    assert float(de.get("startTime")) == 0.0 and float(de.get("stopTime")) == DURATION
    for comp in system.components:
        types = {v.name: v.type for v in read_model_description(str(comp.path)).modelVariables}
        el = root.find(f"ssd:System/ssd:Elements/ssd:Component[@name='{comp.name}']", NS)
        params = el.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                            "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS)
        bound = {}
        for p in params:
            (value,) = list(p)
            kind = value.tag.split("}")[1]
            assert kind == types[p.get("name")], p.get("name")
            bound[p.get("name")] = (int if kind == "Integer" else float)(value.get("value"))
        assert bound == dict(comp.parameters)  # exactly what scenario_system passes
    gains = {f"L_{i}{j}" for i in range(1, 6) for j in (1, 2)}
    observer = system.components[3]
    assert gains <= set(observer.parameters)
    starts = {v.name: v.start for v in read_model_description(str(observer.path)).modelVariables}
    assert all(float(starts[g]) != observer.parameters[g] for g in gains)  # bound, not started


def test_cli_export_and_bad_scenario(fmus: dict[str, Path], tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    import cosim.experiments.experiment

    monkeypatch.setattr(cosim.experiments.experiment, "ensure_fmus", lambda *a, **k: fmus)
    out = tmp_path / "sub" / "t2.ssp"
    assert main(["export-ssp", "test2", str(out)]) == 0
    assert read_ssd(str(out)).system.name == "test2"
    assert read_step(out) == 0.001
    with zipfile.ZipFile(out) as zf:  # SSP runners are Jacobi: the observer holds samples
        root = ET.fromstring(zf.read(SSD_NAME))
    hold = root.find("ssd:System/ssd:Elements/ssd:Component[@name='observer']//"
                     "ssv:Parameter[@name='input_hold']/ssv:Integer", NS)
    assert hold is not None and hold.get("value") == "0"
    bad = tmp_path / "bad.toml"
    bad.write_text(load_scenario("test1").path.read_text().replace("duration = 20.0",
                                                                  "duration = -1.0"))
    capsys.readouterr()
    assert main(["export-ssp", str(bad), str(tmp_path / "x.ssp")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("cosim: error: ") and "scenario.duration" in err and str(bad) in err
    assert err.count("\n") == 1 and not (tmp_path / "x.ssp").exists()


# --------------------------------------------------------------------------- libcosim


def _libcosim_series(ssp: Path, system: System, names: tuple[str, ...], *,
                     from_annotation: bool = False) -> dict[str, np.ndarray]:
    """Run the .ssp in libcosim; each series sampled at t_0 ... t_n (libcosim step k = t_k).
    ``from_annotation``: the step (and worker threads) from the package's OSP annotation."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    n = system.n_steps
    ex = (CosimExecution.from_ssp_file(str(ssp)) if from_annotation else
          CosimExecution.from_ssp_file(str(ssp), step_size=round(system.step * 1e9)))
    obs = CosimObserver.create_time_series(buffer_size=n + 10)  # default keeps 10 000
    ex.add_observer(obs)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    paths = {c.name: c.path for c in system.components}
    refs = {}
    for name in names:
        inst, var = name.split(".")
        vrs = {v.name: v.valueReference for v in read_model_description(str(paths[inst]))
               .modelVariables}
        refs[name] = (index[inst], vrs[var])
        obs.start_time_series(*refs[name], CosimVariableType.REAL)
    assert ex.simulate_until(round(system.stop * 1e9))
    out = {}
    for name, (idx, vr) in refs.items():
        # libcosimpy 0.0.6 trims a sample per step number equal to 0 it sees, so a read from
        # step 0 loses its last sample: read step 0 ... n-1 and then 1 ... n.
        _, steps0, head = obs.time_series_real_samples(idx, vr, 0, n + 1)
        _, steps1, tail = obs.time_series_real_samples(idx, vr, 1, n)
        assert list(steps0) == list(range(n)) and list(steps1) == list(range(1, n + 1))
        out[name] = np.array([head[0], *tail])
    return out


def test_libcosim_runs_the_ssp_like_our_jacobi_master(case: tuple[System, Path, object]) -> None:
    system, ssp, ours = case
    lc = _libcosim_series(ssp, system, COMPARED)
    for name in COMPARED:
        assert len(lc[name]) == system.n_steps + 1
        assert _rel_err(lc[name], ours[name]) <= 1e-9, name  # measured ~3e-14
    assert np.abs(ours["plant.F_D"]).max() > 1.0  # the bumps excite the damper
    if system.components[1].parameters["mode"] == 1:  # Integer binding applied: random PWM
        assert np.unique(lc["pwm.u"]).size > 3
    start_L = {v.name: float(v.start) for v in read_model_description(
        str(system.components[3].path)).modelVariables if v.name.startswith("L_")}
    assert any(start_L[k] != system.components[3].parameters[k] for k in start_L)  # bound


# --------------------------------------------------------------------------- fmpy


def test_fmpy_simulate_ssp_runs_it(case: tuple[System, Path, object]) -> None:
    """fmpy's runner ignores SSD bindings (we pass a ParameterSet) and differs from us by:

    - every connector starts at 0.0 (initial outputs are not propagated), so the first step's
      inputs are 0 instead of u(0), acc(0): the observer's first step takes the gain of duty 0
      and samples of 0, so it starts off (by up to ~6 % of the run's largest force) and
      converges;
    - a row is recorded *after* the step but labelled with its start time: row k = t_{k+1};
    - its time accumulates ``t += h``, so it may take one extra step (n or n + 1 rows).
    Measured (2 s): plant.F_D within ~4e-12 of ours, observer.F_D_hat within ~2e-5 for
    t >= 1 s and decaying (4e-6 and 7e-6 after 1.75 s; up to ~6 % in the first steps: the
    sensor offsets' states take the zero start slowly), pwm.u identical.
    """
    from fmpy.ssp.simulation import simulate_ssp

    system, ssp, ours = case
    n = system.n_steps
    res = simulate_ssp(str(ssp), stop_time=system.stop, step_size=system.step,
                       parameter_set=fmpy_parameter_set(system))
    assert len(res) in (n, n + 1)
    late = ours["time"][1:] >= 1.0
    for name in COMPARED:
        got = res[name][:n]
        assert np.isfinite(got).all()
        ref = ours[name][1:]
        assert _rel_err(got[late], ref[late]) <= 5e-5, name
    assert _rel_err(res["plant.F_D"][:n], ours["plant.F_D"][1:]) <= 1e-9
    assert _rel_err(res["pwm.u"][:n], ours["pwm.u"][1:]) == 0.0
    assert _rel_err(res["observer.F_D_hat"][:n], ours["observer.F_D_hat"][1:]) <= 0.1


def test_libcosim_agrees_on_unusual_wiring(fmus: dict[str, Path], tmp_path: Path) -> None:
    """Five instances (two of one FMU), an output feeding two inputs of one instance and inputs
    whose sources cannot all be adjacent: our master's in-place and copied input paths
    (cosim.master._layout) against libcosim, Jacobi, through an exported .ssp."""
    from cosim.master import Component, CoSimulation

    bumps = {"profile": 1, "bump_height": 0.01, "bump_length": 0.2, "bump_count": 2,
             "bump_spacing": 0.3, "bump_start": 0.05}
    system = System.build(
        [Component("road", fmus["road"], bumps), Component("pwm", fmus["pwm"], {"duty": 0.2}),
         Component("plant", fmus["qov"], {"road_input": 1}),
         Component("obs", fmus["observer"]), Component("obs2", fmus["observer"])],
        ["road.z_r -> plant.z_r", "road.dz_r -> plant.dz_r", "pwm.u -> plant.u",
         "plant.acc_us -> obs.acc_us", "pwm.u -> obs.u", "road.z_r -> obs.acc_s",
         "plant.acc_s -> obs2.acc_s", "plant.acc_s -> obs2.acc_us", "road.dz_r -> obs2.u"],
        ["obs.F_D_hat", "obs2.F_D_hat", "plant.F_D", "plant.acc_s"], stop=0.5, step=1e-3)
    with CoSimulation(system, "jacobi") as cs:
        ours = cs.run(progress=False)
        copied = {st.slave.name: bool(st.copies) for st in cs._plan.steps}
    assert copied == {"road": False, "pwm": False, "plant": False, "obs": False, "obs2": True}
    ssp = export_ssp(system, tmp_path / "odd.ssp", name="odd")
    lc = _libcosim_series(ssp, system, ("obs.F_D_hat", "obs2.F_D_hat", "plant.F_D"))
    for name, series in lc.items():
        assert _rel_err(series, ours[name]) <= 1e-9, name


def test_libcosim_takes_the_step_from_the_annotation(case: tuple[System, Path, object]) -> None:
    """Without step_size, libcosim steps at the OSP annotation's baseStepSize (1 ms)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    system, ssp, _ = case
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(ssp))
    obs = CosimObserver.create_time_series(buffer_size=100)
    ex.add_observer(obs)
    road = next(s.index for s in ex.slave_infos() if s.name == b"road")
    vr = next(v.valueReference for v in read_model_description(
        str(system.components[0].path)).modelVariables if v.name == "z_r")
    obs.start_time_series(road, vr, CosimVariableType.REAL)
    assert ex.simulate_until(10_000_000)  # 10 ms
    times, _, _ = obs.time_series_real_samples(road, vr, 1, 10)
    assert times == [round(k * system.step * 1e9) for k in range(1, 11)]


def test_libcosim_inline_with_zero_worker_threads(case: tuple[System, Path, object],
                                                  tmp_path: Path) -> None:
    """numWorkerThreads="0" (libcosim steps the FMUs on the calling thread) changes nothing."""
    system, _, ours = case
    ssp = export_ssp(system, tmp_path / "inline.ssp", name="inline", worker_threads=0)
    with zipfile.ZipFile(ssp) as zf:
        fixed = ET.fromstring(zf.read(SSD_NAME)).find(".//osp:FixedStepAlgorithm", NS)
    assert fixed is not None and fixed.get("numWorkerThreads") == "0"
    lc = _libcosim_series(ssp, system, COMPARED, from_annotation=True)
    for name in COMPARED:
        assert _rel_err(lc[name], ours[name]) <= 1e-9, name


def test_one_resource_per_fmu_file(fmus: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    from cosim.master import Component

    other = tmp_path / "copy" / fmus["observer"].name
    other.parent.mkdir()
    shutil.copy(fmus["observer"], other)
    system = System.build([Component("a", fmus["observer"]), Component("b", fmus["observer"]),
                           Component("c", other)], [], [], stop=1.0, step=1e-3)
    ssp = export_ssp(system, tmp_path / "three.ssp", name="three")
    with zipfile.ZipFile(ssp) as zf:
        assert sorted(zf.namelist()) == [SSD_NAME, "resources/HinfObserver.fmu",
                                         "resources/HinfObserver_2.fmu"]
    sources = [c.source for c in read_ssd(str(ssp)).system.elements]
    assert sources == ["resources/HinfObserver.fmu"] * 2 + ["resources/HinfObserver_2.fmu"]
