"""The observer's step tolerance: a step that jitters in its last bits is the same step.

Masters and rigs do not all pass one exact h. libcosim keeps time in integer nanoseconds and
passes h = t_k+1 / 1e9 - t_k / 1e9; a rig passes the difference of its timestamps k * 1e-3.
Either way h wanders by an ulp or two around 1 ms. The observer discretises its model for
the step (a 15 x 15 matrix exponential); it must treat such an h as the step it already
discretised for (a small relative tolerance), not recompute it on every step, and the
estimate must stay within 1e-12 of the constant-step run.

The tolerance is ``H_RTOL`` in fmu_src/observer/model.c.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.experiments.experiment import design_for, observer_parameters
from cosim.experiments.scenario import load_scenario
from fmu_host import slave

N = 3000  # steps of 1 ms


def _time_bases() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(t_k, h_k) of the k-th step under each time base."""
    k = np.arange(N, dtype=np.int64)
    ns = (k * 1_000_000) / 1e9, ((k + 1) * 1_000_000) / 1e9  # libcosim: integer ns
    rig = k * 1e-3, (k + 1) * 1e-3  # timestamps of a 1 kHz rig
    return {
        "constant": (0.0 + k * 1e-3, np.full(N, 1e-3)),  # cosim.master: start + k * h, h
        "libcosim-ns": (ns[0], ns[1] - ns[0]),
        "rig k*1e-3": (rig[0], rig[1] - rig[0]),
    }


def _run(fmu: Path, tmp: Path, t: np.ndarray, h: np.ndarray, hold: int, name: str
         ) -> np.ndarray:
    sc = load_scenario("test2")
    params = {**observer_parameters(design_for(sc.params, sc.design)), "input_hold": hold}
    tt = np.arange(N + 1) * 1e-3
    acc_s = 3.0 * np.sin(2 * np.pi * 2.0 * tt)
    acc_us = 20.0 * np.sin(2 * np.pi * (5.0 * tt + 20.0 * tt * tt))
    out = np.empty((N + 1, 2))
    with slave(fmu, tmp, name) as (s, vr):
        ins = [vr["acc_s"], vr["acc_us"], vr["u"]]
        s.setupExperiment(startTime=0.0)
        for key, value in params.items():
            (s.setInteger if isinstance(value, int) else s.setReal)([vr[key]], [value])
        s.enterInitializationMode()
        s.setReal(ins, [acc_s[0], acc_us[0], 0.2])
        s.exitInitializationMode()
        out[0] = s.getReal([vr["F_D_hat"], vr["xhat_F_ER"]])
        for k in range(N):
            j = k + 1 if hold == 1 else k
            s.setReal(ins, [acc_s[j], acc_us[j], 0.2])
            s.doStep(float(t[k]), float(h[k]))
            out[k + 1] = s.getReal([vr["F_D_hat"], vr["xhat_F_ER"]])
    return out


@pytest.fixture(scope="module", params=[0, 1], ids=["hold", "interpolate"])
def runs(request: pytest.FixtureRequest, fmus: dict[str, Path],
         tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    tmp = tmp_path_factory.mktemp("tol")
    return {name: _run(fmus["observer"], tmp, t, h, request.param, f"{name}-{request.param}")
            for name, (t, h) in _time_bases().items()}


def test_the_time_bases_do_jitter() -> None:
    bases = _time_bases()
    for name in ("libcosim-ns", "rig k*1e-3"):
        h = bases[name][1]
        assert np.count_nonzero(h != 1e-3) > N // 4, name  # h wanders in its last bits
        assert np.abs(h / 1e-3 - 1).max() < 1e-12, name


@pytest.mark.parametrize("base", ["libcosim-ns", "rig k*1e-3"])
def test_jittering_steps_stay_within_1e_12_of_constant_steps(
        runs: dict[str, np.ndarray], base: str) -> None:
    ref = runs["constant"]
    scale = np.abs(ref).max(axis=0)
    assert np.all(np.abs(runs[base] - ref).max(axis=0) <= 1e-12 * scale)


@pytest.mark.parametrize("base", ["libcosim-ns", "rig k*1e-3"])
def test_jittering_steps_do_not_rediscretise(runs: dict[str, np.ndarray], base: str) -> None:
    """Within the tolerance the observer keeps the matrices of its first step: the run is
    then bit for bit the constant-step run (whose h equals that first step)."""
    assert _time_bases()[base][1][0] == 1e-3
    assert runs[base].tobytes() == runs["constant"].tobytes()
