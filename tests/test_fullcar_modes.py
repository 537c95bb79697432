"""The car's modal split of four corner signals, and the rig-like car report that shows it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.fullcar.modes import MODES, format_modes, modal_rms, modal_split
from cosim.fullcar.rig import ESTIMATORS, RigRun, format_rig, write_rig
from cosim.fullcar.scenario import load_car_scenario
from cosim.vehicle.car import CORNERS


def _signals(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {c: rng.normal(size=500) for c in CORNERS}


def test_the_modes_add_up_to_the_corners() -> None:
    """Orthonormal patterns: the modes' mean squares sum to the corners' summed mean square."""
    s = _signals(1)
    rms = modal_rms(s)
    assert sum(v**2 for v in rms.values()) == pytest.approx(
        sum(float(np.mean(x**2)) for x in s.values()), rel=1e-12)


@pytest.mark.parametrize("mode", list(MODES))
def test_a_pure_pattern_is_its_own_mode(mode: str) -> None:
    """±m/2 at the corners in a mode's signs is that mode's component m, and no other's."""
    m = np.sin(np.linspace(0.0, 20.0, 400))
    s = {c: sign * m / 2.0 for c, sign in zip(CORNERS, MODES[mode], strict=True)}
    rms = modal_rms(s)
    assert rms[mode] == pytest.approx(math.sqrt(float(np.mean(m**2))), rel=1e-12)
    assert all(v < 1e-15 for k, v in rms.items() if k != mode)


def test_the_split_pairs_error_and_force() -> None:
    true, est = _signals(2), _signals(3)
    split = modal_split(est, true)
    err = modal_rms({c: est[c] - true[c] for c in CORNERS})
    assert split == {m: (err[m], modal_rms(true)[m]) for m in MODES}


def test_a_missing_corner_is_named() -> None:
    s = _signals(4)
    del s["rl"]
    with pytest.raises(ValueError, match="no samples for the corners rl"):
        modal_rms(s)


def _rig_run() -> RigRun:
    sc = load_car_scenario("car_rig_bumps")
    per = {n: dict.fromkeys(CORNERS, 0.1) for n in ESTIMATORS}
    modes = {n: {m: (0.1 * (i + 1), 1.0) for i, m in enumerate(MODES)} for n in ESTIMATORS}
    return RigRun(scenario=sc, esr=per, nrmse=per, level=("fr", "rr"), wall=0.0, modes=modes)


def test_the_rig_report_shows_each_estimators_modes(tmp_path: Path) -> None:
    run = _rig_run()
    text = format_rig([run])
    for n in ESTIMATORS:
        assert f"| car_rig_bumps | {n} | 0.100 / 1.000 | 0.200 / 1.000 | 0.300 / 1.000 | " \
               "0.400 / 1.000 |" in text
    header = format_modes([]).splitlines()
    assert header[0].startswith("| case | estimator | heave: RMS error / force [N] |")
    assert all(line in text.splitlines() for line in header)
    md, table, modes = write_rig([run], tmp_path)
    assert (md.name, table.name, modes.name) == ("fullcar_rig.md", "fullcar_rig.csv",
                                                 "fullcar_rig_modes.csv")
    rows = modes.read_text(encoding="utf-8").splitlines()
    assert rows[0] == "case,estimator,mode,rms_error_N,rms_force_N"
    assert rows[1:5] == ["car_rig_bumps,per-corner,heave,0.1,1.0",
                         "car_rig_bumps,per-corner,pitch,0.2,1.0",
                         "car_rig_bumps,per-corner,roll,0.30000000000000004,1.0",
                         "car_rig_bumps,per-corner,warp,0.4,1.0"]
    assert len(rows) == 1 + 4 * len(ESTIMATORS)
