"""cosim export-container: the whole loop as one FMU (fmu-manipulation-toolbox's container),
run by fmpy.simulate_fmu, matches the Jacobi master bit for bit."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from cosim.cli import main
from cosim.errors import EXIT_BAD_INPUT, EXIT_USAGE
from cosim.experiments.container import export_container
from cosim.experiments.experiment import scenario_design, scenario_system
from cosim.experiments.scenario import load_scenario
from cosim.master import CoSimulation

SHORT = {"scenario.duration": 2.0}  # s (chosen: 2000 steps, past the metric start of 1 s)


def _compare(sc_name: str, overrides: dict[str, object], fmus: dict[str, Path],
             tmp_path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    sc = load_scenario(sc_name, overrides)
    system = scenario_system(sc, scenario_design(sc), fmus, algorithm="jacobi")
    path = export_container(sc, tmp_path / f"{sc_name}_loop.fmu", fmus=fmus)
    columns = list(system.record)
    got = simulate_fmu(str(path), stop_time=sc.duration, step_size=sc.step,
                       output_interval=sc.step, output=columns)
    with CoSimulation(system, "jacobi") as cosim:
        ref = cosim.run(progress=False).data
    return got, ref, columns


def test_container_matches_the_jacobi_master_bit_for_bit(fmus: dict[str, Path],
                                                         tmp_path: Path) -> None:
    got, ref, columns = _compare("test2", SHORT, fmus, tmp_path)
    assert len(got) == len(ref) == 2001
    np.testing.assert_array_equal(got["time"], ref["time"])
    for col in columns:
        np.testing.assert_array_equal(got[col], ref[col], err_msg=col)
    assert np.ptp(ref["observer.F_D_hat"]) > 1.0  # the estimate moves (N)


def test_container_holds_two_instances_of_one_fmu(fmus: dict[str, Path],
                                                  tmp_path: Path) -> None:
    """A rig-like scenario, the observer at the step: two SensorChain instances inside."""
    got, ref, columns = _compare("rig_rough", {**SHORT, "scenario.sample_time": 0.001}, fmus,
                                 tmp_path)
    assert {"sensor_s.y", "sensor_us.y"} <= set(columns)
    for col in columns:
        np.testing.assert_array_equal(got[col], ref[col], err_msg=col)


def test_container_carries_the_scenario_and_the_design_as_start_values(
        fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "Test2Loop.fmu"
    assert main(["export-container", "test2", str(out), "--fmu-dir",
                 str(fmus["pwm"].parent)]) == 0
    assert "wrote" in capsys.readouterr().out
    md = read_model_description(str(out))
    assert md.coSimulation.modelIdentifier == "Test2Loop"
    names = {v.name: v.causality for v in md.modelVariables}
    assert names["observer.F_D_hat"] == "output" and names["plant.acc_s"] == "local"
    sc = load_scenario("test2")
    gains = scenario_design(sc).fmu_parameters()
    with zipfile.ZipFile(out) as z:
        assert "binaries/linux64/Test2Loop.so" in z.namelist()
        # the container's own description: start values in full precision
        text = z.read("resources/container.txt").decode()
    for name in ("L_11", "L_51", "L_52"):
        assert f" {gains[name]!r}\n" in text, name


def test_bad_container_requests_are_one_line(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export-container", "test2", str(tmp_path / "2loop.fmu")]) == EXIT_USAGE
    assert "IDENTIFIER.fmu" in capsys.readouterr().err
    assert main(["export-container", "rig_rough", str(tmp_path / "rig.fmu")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sample_time = scenario.step" in err


def test_a_four_corner_scenario_is_one_fmu_too(fmus: dict[str, Path], tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """car_* through the same command: 13 instances (4 roads, 4 PWM, the car, 4 observers),
    bit for bit the Jacobi master's run."""
    from cosim.fullcar.experiment import car_designs, car_system
    from cosim.fullcar.export import export_car_container
    from cosim.fullcar.scenario import load_car_scenario

    sc = load_car_scenario("car_pitch", SHORT)
    system = car_system(sc, car_designs(sc), fmus, algorithm="jacobi")
    assert len(system.components) == 13
    path = export_car_container(sc, tmp_path / "CarPitch.fmu", fmus)
    columns = list(system.record)
    got = simulate_fmu(str(path), stop_time=sc.duration, step_size=sc.step,
                       output_interval=sc.step, output=columns)
    with CoSimulation(system, "jacobi") as cosim:
        ref = cosim.run(progress=False).data
    for col in columns:
        np.testing.assert_array_equal(got[col], ref[col], err_msg=col)
    assert main(["export-container", "car_pitch", str(tmp_path / "c.fmu"), "--params",
                 "x.toml"]) == EXIT_USAGE
    assert "four-corner" in capsys.readouterr().err


def test_the_runtimes_only_error_line_is_the_one_explained(
        fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """fmu-manipulation-toolbox 2.0's runtime logs one false error per instance; the export
    says what it is, and nothing else in a good run is an error or a warning of ours."""
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    from cosim.experiments.container import FALSE_ERROR, runtime_note

    out = tmp_path / "loop.fmu"
    assert main(["export-container", "test2", str(out), "--fmu-dir",
                 str(fmus["observer"].parent)]) == 0
    printed = capsys.readouterr().out
    note = runtime_note()
    assert (note is not None) == (f"note: {note}" in printed)
    errors: list[str] = []

    def log(env: object, name: bytes, status: int, category: bytes, message: bytes) -> None:
        if status >= 3:  # fmi2Error and worse
            errors.append(message.decode())

    simulate_fmu(str(out), stop_time=0.1, step_size=0.001, output_interval=0.001,
                 logger=fmi2CallbackLoggerTYPE(log))
    expected = [FALSE_ERROR.removeprefix("[ERROR] ")] if note else []
    assert errors == expected, errors
