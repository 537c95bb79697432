"""SemiActiveController: its laws against the Python reference, its own clock, its refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tests.fmu_host import slave, start

from cosim.vehicle.params import load_parameters
from oracles import reference as ref

INPUTS = ("F", "dz_s", "dz_us", "z_def", "dz_def")


def _signals(n: int, seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    return np.column_stack([
        20.0 * np.sin(2 * np.pi * 7 * t) + rng.normal(0, 3, n),
        0.2 * np.sin(2 * np.pi * 2 * t + 1.0),
        0.4 * np.sin(2 * np.pi * 15 * t),
        0.004 * np.sin(2 * np.pi * 3 * t),
        0.1 * np.sin(2 * np.pi * 9 * t) + rng.normal(0, 0.01, n)])


@pytest.mark.parametrize("law", [0, 1, 2, 3])
def test_laws_match_reference(fmus: dict[str, Path], tmp_path: Path, law: int) -> None:
    """Every step samples the inputs given before it and outputs the law's duty after it."""
    p = load_parameters()
    x = _signals(300)
    got = []
    with slave(fmus["controller"], tmp_path) as (s, vr):
        start(s, vr, dict(zip(INPUTS, x[0], strict=True)), {"law": law})
        got.append(s.getReal([vr["u"], vr["F_des"]]))
        for k in range(1, len(x)):
            s.setReal([vr[n] for n in INPUTS], list(x[k]))
            s.doStep((k - 1) * 1e-3, 1e-3)
            got.append(s.getReal([vr["u"], vr["F_des"]]))
    want = [ref.controller_duty(law, *row, p) for row in x]
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-12, atol=1e-12)
    if law == 1:  # modulated clipped optimal: off, and between (groundhook's f_full is 0.16 N)
        u = np.array(got)[:, 0]
        assert 0.0 in u and np.any((u > 0.0) & (u < 1.0))


@pytest.mark.parametrize(("law", "dz", "full"), [(1, "dz_s", "f_full_sky"),
                                                  (2, "dz_us", "f_full_gnd")])
def test_skyhook_and_groundhook_modulate_the_field(fmus: dict[str, Path], tmp_path: Path,
                                                   law: int, dz: str, full: str) -> None:
    """While the force has the desired sign and falls short of F_des, the duty is the
    shortfall over f_full (from u_min towards u_max), full from f_full on; f_full = 0 is the
    unmodulated clipped-optimal rule; a force of the wrong sign or too large gets u_min."""
    sign = 1.0 if law == 1 else -1.0  # F_des = c_sky dz_s, = -c_gnd dz_us

    runs = iter(range(100))

    def duty(force: float, f_des: float, **params: float) -> float:
        c = 40.0 if law == 1 else 5.0
        with slave(fmus["controller"], tmp_path, f"inst{next(runs)}") as (s, vr):
            start(s, vr, {"F": force, dz: sign * f_des / c, **params}, {"law": law})
            return s.getReal([vr["u"]])[0]

    assert duty(1.0, 2.0, **{full: 4.0}) == pytest.approx(0.25, abs=1e-12)
    assert duty(-1.0, -2.0, **{full: 4.0}) == pytest.approx(0.25, abs=1e-12)
    assert duty(1.0, 2.0, **{full: 4.0, "u_min": 0.2, "u_max": 0.6}) == pytest.approx(
        0.3, abs=1e-12)
    assert duty(1.0, 9.0, **{full: 4.0}) == 1.0  # beyond f_full: full field
    assert duty(1.0, 1.5, **{full: 0.0}) == 1.0  # unmodulated
    assert duty(1.0, 0.5, **{full: 4.0}) == 0.0  # too large a force
    assert duty(-1.0, 2.0, **{full: 4.0}) == 0.0  # the wrong sign


def test_tracking_does_not_invert_the_damper_below_tanh_min(fmus: dict[str, Path],
                                                            tmp_path: Path) -> None:
    """Near a zero of the deflection rate force tracking divides by tanh_min, not by the
    damper's vanishing slope (which asked for full field); tanh_min = 0 is the exact inverse."""
    p = load_parameters()
    x = {"F": 2.0, "dz_s": 0.05, "dz_us": 0.0, "z_def": 0.0, "dz_def": 0.001}  # F = F_des
    runs = iter(range(100))

    def duty(**params: float) -> float:
        with slave(fmus["controller"], tmp_path, f"inst{next(runs)}") as (s, vr):
            start(s, vr, {**x, **params}, {"law": 3})
            return s.getReal([vr["u"]])[0]

    want = (2.0 - p.c_0 * 0.001) / (p.f_c * 0.3)
    assert duty() == pytest.approx(want, rel=1e-12)
    assert duty(tanh_min=0.5) == pytest.approx(want * 0.3 / 0.5, rel=1e-12)
    assert duty(tanh_min=0.0) == 1.0  # the exact inverse: (F_des - c_0 dz) / (f_c tanh) > 1


def test_own_clock_holds_the_duty(fmus: dict[str, Path], tmp_path: Path) -> None:
    """sample_time 5 ms on 1 ms steps: the duty changes only at the steps that start at a
    multiple of 5 ms, from the inputs given before that step."""
    p = load_parameters()
    x = _signals(200, seed=9)
    got = []
    with slave(fmus["controller"], tmp_path) as (s, vr):
        start(s, vr, {**dict(zip(INPUTS, x[0], strict=True)), "sample_time": 5e-3},
              {"law": 3})
        for k in range(len(x) - 1):
            s.setReal([vr[n] for n in INPUTS], list(x[k]))
            s.doStep(k * 1e-3, 1e-3)
            got.append(s.getReal([vr["u"]])[0])
    for k, u in enumerate(got):
        j = 5 * (k // 5)  # the last sample, at the step starting at 5 ms * (k // 5)
        assert u == pytest.approx(ref.controller_duty(3, *x[j], p)[0], abs=1e-12)


def test_non_finite_force_is_refused(fmus: dict[str, Path], tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    with slave(fmus["controller"], tmp_path) as (s, vr):
        start(s, vr)
        for bad in (np.nan, np.inf):
            with pytest.raises(FMICallException):
                s.setReal([vr["F"]], [bad])


def test_non_finite_gains_are_refused_by_name(fmus: dict[str, Path]) -> None:
    from tests.test_fmu_api import ERROR, OK, host

    for name, bad in [*[(n, v) for n in ("c_sky", "c_gnd", "k_f", "f_full_sky", "f_full_gnd",
                                         "tanh_min")
                        for v in (float("nan"), float("inf"), -1.0)], ("tanh_min", 1.5)]:
        with host(fmus["controller"]) as h:
            h.s.setupExperiment(startTime=0.0)
            h.s.enterInitializationMode()
            status = h.set_real([name], [bad])
            if status == OK:  # kept until initialization: refused there
                status = h.raw("fmi2ExitInitializationMode", h.c)
            assert status == ERROR and name in h.errors(), (name, bad, h.errors())
