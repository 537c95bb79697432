"""RoadProfile for four wheels: the right track against its reference, its PSD and its
coherence with the left track (Welch), and the rear wheels' delay on every profile."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu
from scipy.signal import csd, welch

from oracles import reference as ref


def _road(fmu: Path, stop: float, h: float, **params: float | int) -> np.ndarray:
    return simulate_fmu(str(fmu), stop_time=stop, step_size=h, output_interval=h,
                        start_values=params, fmi_type="CoSimulation")


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_right_track_matches_reference(fmus: dict[str, Path]) -> None:
    res = _road(fmus["road"], 10.0, 5e-3, profile=2, track=1, iso_seed=4,
                coherence_decay=3.0, track_width=0.25)
    table = ref.iso_table(seed=4, track=1, coherence_decay=3.0, track_width=0.25)
    z, dz = ref.iso_road(res["time"], table)
    assert _rel(res["z_r"], z) < 1e-12 and _rel(res["dz_r"], dz) < 1e-11
    left = _road(fmus["road"], 10.0, 5e-3, profile=2, iso_seed=4)
    assert 0.2 < np.std(res["z_r"]) / np.std(left["z_r"]) < 5.0
    # no coherence decay (or no track width): the right track is the left one, bit for bit
    same = _road(fmus["road"], 10.0, 5e-3, profile=2, track=1, iso_seed=4, track_width=0.0)
    assert np.array_equal(same["z_r"], left["z_r"])


def test_two_tracks_have_the_iso_psd_and_the_documented_coherence(
        fmus: dict[str, Path]) -> None:
    h, stop, speed = 5e-3, 400.0, 10.0
    left = _road(fmus["road"], stop, h, profile=2)["z_r"][1:]
    right = _road(fmus["road"], stop, h, profile=2, track=1)["z_r"][1:]
    fs = 1.0 / (speed * h)  # samples per metre
    n, p_ll = welch(left, fs=fs, nperseg=4096)
    _, p_rr = welch(right, fs=fs, nperseg=4096)
    _, p_lr = csd(left, right, fs=fs, nperseg=4096)
    for lo, hi in itertools.pairwise(np.geomspace(0.05, 4.0, 9)):
        sel = (n >= lo) & (n < hi)
        target = ref.iso_psd(n[sel])
        assert abs(p_rr[sel].mean() / target.mean() - 1.0) < 0.10, (lo, hi)
        # the band's coherence, |sum S_lr|^2 / (sum S_ll sum S_rr), against the model's
        # (sum S g)^2 / (sum S)^2 with g^2 = exp(-coherence_decay n track_width)
        got = abs(p_lr[sel].sum()) ** 2 / (p_ll[sel].sum() * p_rr[sel].sum())
        g = np.sqrt(ref.iso_coherence(n[sel]))
        want = (target * g).sum() ** 2 / target.sum() ** 2
        print(f"coherence [{lo:.3f}, {hi:.3f}] cycles/m: {got:.3f}, model {want:.3f}")
        assert abs(got - want) < 0.06, (lo, hi, got, want)


def test_delay_shifts_every_profile(fmus: dict[str, Path]) -> None:
    """A rear wheel's road: the profile at t - delay (the ISO road extends before t = 0)."""
    h, delay = 1e-3, 0.052
    shift = round(delay / h)
    for params in ({"profile": 1, "bump_start": 0.1}, {"profile": 2},
                   {"profile": 3, "chirp_duration": 2.0}):
        front = _road(fmus["road"], 2.0, h, **params)
        rear = _road(fmus["road"], 2.0, h, **params, delay=delay)
        for name in ("z_r", "dz_r"):
            np.testing.assert_allclose(rear[name][shift:], front[name][:-shift], rtol=1e-9,
                                       atol=1e-12 * np.max(np.abs(front[name])))
    iso = _road(fmus["road"], 0.1, h, profile=2, delay=delay)
    z, _ = ref.iso_road(iso["time"] - delay, ref.iso_table())
    assert _rel(iso["z_r"], z) < 1e-12
