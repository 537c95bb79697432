"""cosim.master: a generic fixed-step master, Gauss-Seidel and Jacobi, and its failure path."""

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.design import design_observer
from cosim.fmu import gain_starts
from cosim.master import (
    Component,
    CosimError,
    CoSimulation,
    System,
    SystemDefinitionError,
    simulate,
)
from cosim.vehicle.model import force_row, state_space
from cosim.vehicle.params import load_parameters

P = load_parameters()
H = 1e-3
BUMP = {
    "profile": 1,
    "bump_height": 0.01,
    "bump_length": 0.2,
    "bump_count": 2,
    "bump_spacing": 0.3,
    "bump_start": 0.05,
}


def _bumps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed form of the bump road: h/2 (1 - cos(2 pi s / L)) on each bump."""
    z = np.zeros_like(t)
    dz = np.zeros_like(t)
    for i in range(BUMP["bump_count"]):
        s = t - (BUMP["bump_start"] + i * BUMP["bump_spacing"])
        on = (s >= 0) & (s <= BUMP["bump_length"])
        w = 2 * np.pi / BUMP["bump_length"]
        z += np.where(on, BUMP["bump_height"] / 2 * (1 - np.cos(w * s)), 0.0)
        dz += np.where(on, BUMP["bump_height"] / 2 * w * np.sin(w * s), 0.0)
    return z, dz


def _two_fmu_system(fmus: dict[str, Path], L: np.ndarray, stop: float = 0.8) -> System:
    """Road -> observer, with u = 0 the observer is linear: a closed-form recursion."""
    return System.build(
        [
            Component("road", fmus["road"], BUMP),
            Component("obs", fmus["observer"], {**gain_starts(L), "xhat0_z_def": 0.001, "u": 0.0}),
        ],
        ["road.z_r -> obs.acc_s", "road.dz_r -> obs.acc_us"],
        ["road.z_r", "obs.F_D_hat", "obs.xhat_F_ER"],
        stop=stop,
        step=H,
    )


def _reference(L: np.ndarray, t: np.ndarray, delayed: bool) -> np.ndarray:
    ss = state_space(P)
    M = np.zeros((10, 10))
    M[:5, :5] = ss.A - L @ ss.C
    M[:5, 5:] = np.eye(5)
    E = expm(M * H)
    phi, gam = E[:5, :5], E[:5, 5:]
    z, dz = _bumps(t)
    y = np.stack([z, dz], axis=1)
    x = np.array([0.001, 0, 0, 0, 0.0])
    out = [float(force_row(P)[0] @ x)]
    for k in range(len(t) - 1):
        yk = y[k] if delayed else y[k + 1]  # Jacobi: y(t_k); Gauss-Seidel: y(t_k+1)
        x = phi @ x + gam @ (L @ yk)
        out.append(float(force_row(P)[0] @ x))
    return np.array(out)


@pytest.fixture(scope="module")
def gain() -> np.ndarray:
    return np.asarray(design_observer(P).L)


@pytest.mark.parametrize(("algorithm", "delayed"), [("gauss-seidel", False), ("jacobi", True)])
def test_two_fmus_against_closed_form(
    fmus: dict[str, Path], gain: np.ndarray, algorithm: str, delayed: bool
) -> None:
    res = simulate(_two_fmu_system(fmus, gain), algorithm, progress=False)
    t = res["time"]
    assert res.complete and len(t) == 801 and t[-1] == pytest.approx(0.8, abs=1e-12)
    z, _ = _bumps(t)
    np.testing.assert_allclose(res["road.z_r"], z, rtol=0, atol=1e-15)
    ref = _reference(gain, t, delayed)
    np.testing.assert_allclose(res["obs.F_D_hat"], ref, rtol=1e-9, atol=1e-12)
    other = _reference(gain, t, not delayed)
    assert np.abs(res["obs.F_D_hat"] - other).max() > 1e-6  # the delay is visible


def test_rerun_reuses_instances_and_repeats(fmus: dict[str, Path], gain: np.ndarray) -> None:
    with CoSimulation(_two_fmu_system(fmus, gain, stop=0.3)) as cs:
        a = cs.run(progress=False)
        b = cs.run(progress=False)
    np.testing.assert_array_equal(a.data, b.data)


def test_csv_round_trip(fmus: dict[str, Path], gain: np.ndarray, tmp_path: Path) -> None:
    from cosim.master.results import read_csv

    res = simulate(_two_fmu_system(fmus, gain, stop=0.05), progress=False)
    back = read_csv(res.to_csv(tmp_path / "r.csv"))
    assert back.dtype.names == res.data.dtype.names
    for name in res.names:
        np.testing.assert_array_equal(back[name], res[name])


def test_csv_is_the_csv_modules_output_to_the_byte(tmp_path: Path) -> None:
    """write_csv formats numeric rows itself (orjson, faster): the file is what csv.writer
    writes, over more rows than one formatting chunk, with extremes, every magnitude around
    where orjson and repr spell numbers differently (1e-4, 1e-5, 1e-10, 1e16), any bit
    pattern, and a view with offsets (the master's results); text columns keep its quoting."""
    import csv
    import io

    from cosim.master.results import write_csv

    rng = np.random.default_rng(3)
    data = np.zeros(9000, dtype=[("time", "f8"), ("a.x", "f8"), ("b.n", "i8"), ("c.on", "?")])
    data["time"] = np.arange(9000) * 1e-3
    data["a.x"] = rng.standard_normal(9000) * 10.0 ** rng.integers(-300, 300, 9000)
    data["a.x"][:4] = [0.0, -0.0, 5e-324, 1.7976931348623157e308]
    data["b.n"] = rng.integers(-2**62, 2**62, 9000)
    data["c.on"] = rng.random(9000) < 0.5
    text = np.array([(1.0, 'say "hi", then go')], dtype=[("time", "f8"), ("note", "U20")])
    floats = np.zeros(9000, dtype=[("time", "f8"), ("a.x", "f8"), ("a.y", "f8")])
    floats["time"], floats["a.x"] = data["time"], data["a.x"]
    floats["a.y"] = rng.standard_normal(9000)
    floats["a.y"] = rng.standard_normal(9000) * 10.0 ** rng.uniform(-12, 20, 9000)
    floats["a.y"][:9] = [np.inf, -np.inf, np.nan, 1e16, 1e-5, -1e-4, 9.999999999999999e-05,
                         1e-10, 9999999999999998.0]
    bits = rng.integers(0, 2**63, 9000, dtype=np.uint64).view(np.float64)
    floats["time"][4500:] = np.where(np.isfinite(bits), bits, 1.0)[4500:]
    padded = np.ndarray(shape=(9000,), buffer=np.column_stack(  # a view with offsets, as
        [floats["a.y"], floats["time"], floats["a.x"]]),  # the master's results are
        dtype=np.dtype({"names": ["time", "a.x"], "formats": ["f8", "f8"],
                        "offsets": [8, 16], "itemsize": 24}))
    for table in (data, text, floats, padded):
        expected = io.StringIO(newline="")
        writer = csv.writer(expected)
        writer.writerow(table.dtype.names)
        writer.writerows(table.tolist())
        path = write_csv(table, tmp_path / "t.csv")
        assert path.read_bytes() == expected.getvalue().encode()


def test_algebraic_loop_is_named(fmus: dict[str, Path]) -> None:
    """plant.acc_us depends on plant.z_r and sensor.y on sensor.a (their ModelStructure):
    a loop through both is algebraic."""
    loop = System.build(
        [Component("plant", fmus["qov"]), Component("sensor", fmus["sensor"], {"scale": 1e-6})],
        ["plant.acc_us -> sensor.a", "sensor.y -> plant.z_r"],
        ["sensor.y"],
        stop=0.01,
        step=H,
    )
    with pytest.raises(SystemDefinitionError,
                       match=r"plant -> sensor -> plant|sensor -> plant -> sensor"):
        simulate(loop, "gauss-seidel", progress=False)
    assert simulate(loop, "jacobi", progress=False).complete  # Jacobi allows cycles


def test_a_loop_through_an_fmu_without_feedthrough_is_stepped(fmus: dict[str, Path]) -> None:
    """The observer's outputs depend on no input (its ModelStructure): a loop through it is
    not algebraic, and Gauss-Seidel steps it first, on the outputs of t_k. That is the Jacobi
    value for its inputs, so its outputs equal the Jacobi run's; the plant, stepped after it,
    reads the observer's new outputs."""
    loop = System.build(
        [Component("plant", fmus["qov"], {"x0_z_def": 0.01}), Component("obs", fmus["observer"])],
        ["plant.acc_s -> obs.acc_s", "obs.F_D_hat -> plant.u"],
        ["obs.F_D_hat", "plant.z_def"],
        stop=0.05,
        step=H,
    )
    gs = simulate(loop, "gauss-seidel", progress=False)
    jac = simulate(loop, "jacobi", progress=False)
    assert gs.complete and jac.complete
    np.testing.assert_array_equal(gs["obs.F_D_hat"][:2], jac["obs.F_D_hat"][:2])


@pytest.mark.parametrize(
    ("conn", "why"),
    [
        ("road.z_x -> obs.acc_s", "has no variable 'z_x'"),
        ("road.z_r -> obs.F_D_hat", "is a output, not a input"),
        ("rood.z_r -> obs.acc_s", "no instance named 'rood'"),
        ("road.z_r obs.acc_s", "is not 'instance.var -> instance.var'"),
    ],
)
def test_bad_system_definitions(fmus: dict[str, Path], conn: str, why: str) -> None:
    with pytest.raises(SystemDefinitionError, match=why):
        simulate(
            System.build(
                [Component("road", fmus["road"]), Component("obs", fmus["observer"])],
                [conn],
                [],
                stop=0.01,
                step=H,
            ),
            progress=False,
        )


def test_unknown_parameter_and_missing_file(fmus: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(SystemDefinitionError, match="no parameter 'bump_hight'"):
        simulate(
            System.build(
                [Component("road", fmus["road"], {"bump_hight": 1.0})], [], [], stop=0.01, step=H
            ),
            progress=False,
        )
    with pytest.raises(SystemDefinitionError, match="not found"):
        simulate(
            System.build([Component("x", tmp_path / "none.fmu")], [], [], stop=0.01, step=H),
            progress=False,
        )


def test_failure_mid_run_keeps_partial_results(fmus: dict[str, Path]) -> None:
    # RK4 with one sub-step of 20 ms (max_substep lifted; c_0 = 0, so no damping rate asks
    # for more sub-steps; the lag on the field keeps the plant on RK4, the exponential
    # sub-steps being stable) is unstable for the 36 Hz wheel-hop mode: the plant's state overflows
    # after some steps and its doStep returns fmi2Error.
    sysm = System.build(
        [
            Component("road", fmus["road"], {**BUMP, "bump_start": 0.0}),
            Component("plant", fmus["qov"], {"n_substeps": 1, "max_substep": 1.0, "c_0": 0.0,
                                              "damper_lag": 1, "u": 0.0}),
        ],
        ["road.z_r -> plant.z_r"],
        ["plant.F_D"],
        stop=200.0,
        step=0.02,
    )
    cs = CoSimulation(sysm)
    with pytest.raises(CosimError) as err:
        cs.run(progress=False)
    cs.close()
    exc = err.value
    assert exc.instance == "plant" and exc.function.startswith("fmi2")
    assert 0.0 < exc.time < 200.0
    assert str(exc.time)[:4] in str(exc) or f"{exc.time:.6g}" in str(exc)
    assert exc.log and "plant" in str(exc)
    part = exc.result
    assert part is not None and not part.complete
    assert len(part.data) > 10 and part.steps == len(part.data) - 1
    assert part["time"][-1] == pytest.approx(exc.time, abs=1e-9)  # up to the failing step
    assert np.all(np.isfinite(part["plant.F_D"][:-1]))
    assert all(s.state == "freed" for s in cs._slaves) and cs._slaves == []


def test_parameter_overrides_per_run(fmus: dict[str, Path], gain: np.ndarray) -> None:
    with CoSimulation(_two_fmu_system(fmus, gain, stop=0.4)) as cs:
        a = cs.run(progress=False)
        b = cs.run(progress=False, parameters={"road": {"bump_height": 0.02}})
        c = cs.run(progress=False)
        with pytest.raises(SystemDefinitionError, match="no parameter 'nope'"):
            cs.run(progress=False, parameters={"road": {"nope": 1.0}})
        with pytest.raises(SystemDefinitionError, match="unknown instances"):
            cs.run(progress=False, parameters={"rod": {"bump_height": 0.02}})
    np.testing.assert_allclose(b["road.z_r"], 2 * a["road.z_r"], rtol=1e-14)
    np.testing.assert_array_equal(a.data, c.data)  # overrides last one run only


def test_each_instance_keeps_its_own_log_lines(fmus: dict[str, Path], gain: np.ndarray) -> None:
    """The plant's reason reaches its error even when other instances were loaded after it."""
    sysm = System.build(
        [Component("plant", fmus["qov"], {"tau": -0.05}), Component("road", fmus["road"], BUMP),
         Component("obs", fmus["observer"], gain_starts(gain))],
        ["road.z_r -> plant.z_r", "plant.acc_s -> obs.acc_s"], ["obs.F_D_hat"],
        stop=0.01, step=H)
    with pytest.raises(CosimError) as err:
        simulate(sysm, progress=False)
    assert err.value.instance == "plant"
    assert err.value.function == "fmi2ExitInitializationMode"
    assert any("invalid parameter tau" in line for line in err.value.log)
    assert "invalid parameter tau" in str(err.value)


def test_instances_bind_the_fmi_functions_as_fmpy_does(fmus: dict[str, Path],
                                                       tmp_path: Path) -> None:
    """FMU2Instance reuses the prototypes fmpy derived for the first instance: every later
    instance, of any FMU, has the same functions with the same names and ctypes types."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from cosim.master.slave import FMU2Instance

    def table(fmu: FMU2Slave) -> dict[str, tuple[object, ...]]:
        return {k: (f.argnames, f.argtypes, f.restype) for k, f in fmu._functions.items()}

    made = []
    for k, name in enumerate(("qov", "observer", "road", "qov")):
        md = read_model_description(str(fmus[name]), validate=False)
        unzipped = extract(str(fmus[name]), unzipdir=str(tmp_path / str(k)))
        kw = dict(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        ref, ours = FMU2Slave(**kw), FMU2Instance(**kw)
        made += [ref, ours]
        assert len(table(ref)) == 34 and table(ours) == table(ref), name
        assert ours._functions["fmi2DoStep"] is not ref._functions["fmi2DoStep"]
    for fmu in made:
        fmu.freeLibrary()
