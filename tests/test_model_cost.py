"""What makes the models cheap keeps their values: the ISO road's fixed-step blocks, the
plant's exponential sub-steps (their evaluations counted), the observer's kept structure and
the models' tanh."""

from __future__ import annotations

import itertools
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cosim.fmu import FMU_SRC
from cosim.vehicle.params import load_parameters
from fmu_host import rel_error, slave, start
from oracles import reference as ref


def _road(fmu: Path, tmp: Path, times: np.ndarray, name: str, ints: dict[str, int],
          reals: dict[str, float] | None = None) -> np.ndarray:
    """(z_r, dz_r) of RoadProfile at times[1:], stepped from times[0] to each in turn."""
    with slave(fmu, tmp, name) as (s, vr):
        start(s, vr, reals=reals, ints={"profile": 2, **ints})
        out = []
        for t0, t1 in itertools.pairwise(times):
            s.doStep(t0, t1 - t0)
            out.append(s.getReal([vr["z_r"], vr["dz_r"]]))
    return np.array(out)


@pytest.mark.parametrize("master", ["k h", "accumulated", "jittered"])
def test_iso_road_blocks_are_the_sum_to_rounding(fmus: dict[str, Path], tmp_path: Path,
                                                 master: str) -> None:
    """A fixed step (t0 + k h, as the package's master and fmpy; or t += h, as OMSimulator)
    takes the FFT blocks, a jittered one Horner: both are the term-by-term sum within 1e-12
    of its peak, over four blocks, on the second track with a delay."""
    h, n = 1e-3, 6500
    if master == "k h":
        times = h * np.arange(n + 1)
    elif master == "accumulated":
        times = np.concatenate([[0.0], np.cumsum(np.full(n, h))])
    else:
        times = np.concatenate([[0.0], np.cumsum(h * (1.0 + 0.01 * np.random.default_rng(
            5).standard_normal(n)))])
    got = _road(fmus["road"], tmp_path, times, master.replace(" ", ""),
                ints={"track": 1, "iso_seed": 9}, reals={"delay": 0.0137})
    table = ref.iso_table(seed=9, track=1)
    z, dz = ref.iso_road(times[1:] - 0.0137, table)
    assert rel_error(got[:, 0], z) < 1e-12
    assert rel_error(got[:, 1], dz) < 1e-12


def test_iso_road_instances_keep_their_own_blocks(fmus: dict[str, Path],
                                                  tmp_path: Path) -> None:
    """Two roads of other seeds and steps stepped in turn in one process: each its own
    road (the blocks are per instance, keyed on its parameters)."""
    with slave(fmus["road"], tmp_path, "a") as (a, vr), slave(fmus["road"], tmp_path, "b") as (
            b, _):
        start(a, vr, ints={"profile": 2, "iso_seed": 1})
        start(b, vr, ints={"profile": 2, "iso_seed": 2})
        za, zb = [], []
        for k in range(2000):
            a.doStep(k * 1e-3, 1e-3)
            b.doStep(k * 2e-3, 2e-3)
            za.append(a.getReal([vr["z_r"]])[0])
            zb.append(b.getReal([vr["z_r"]])[0])
    ta, tb = 1e-3 * np.arange(1, 2001), 2e-3 * np.arange(1, 2001)
    assert rel_error(za, ref.iso_road(ta, ref.iso_table(seed=1))[0]) < 1e-12
    assert rel_error(zb, ref.iso_road(tb, ref.iso_table(seed=2))[0]) < 1e-12


def _plant(fmu: Path, tmp: Path, ints: dict[str, int]) -> tuple[dict[str, np.ndarray], int]:
    """QoVPlant under a bump road and a random duty, 1 ms steps for 1 s: the outputs beside
    the reference's inputs, and the evaluations of the last step."""
    h, n = 1e-3, 1000
    times = h * np.arange(n + 1)
    z_r = np.array([ref.bumps(t, height=0.01, length=0.2, count=2, spacing=0.5,
                              start=0.1)[0] for t in times])
    u = np.array([ref.pwm(t, mode=1, hold=0.1, seed=3) for t in times])
    names = ["z_def", "dz_us", "F_ER", "F_D", "acc_us_clean"]
    got: dict[str, list[float]] = {k: [] for k in names}
    with slave(fmu, tmp, "plant" + "".join(map(str, ints.values()))) as (s, vr):
        start(s, vr, ints=ints, reals={"z_r": z_r[0], "u": u[0]})
        for k in range(n):
            s.doStep(times[k], h)
            s.setReal([vr["z_r"], vr["u"]], [z_r[k + 1], u[k + 1]])
            for name, v in zip(names, s.getReal([vr[m] for m in names]), strict=True):
                got[name].append(v)
        evaluations = s.getInteger([vr["rhs_evaluations"]])[0]
    want = ref.run_plant(load_parameters(), times, z_r, u)
    return {k: rel_error(np.array(v), want[k][1:]) for k, v in got.items()}, evaluations


def test_plant_exponential_substeps_as_accurate_as_rk4_with_fewer_evaluations(
        fmus: dict[str, Path], tmp_path: Path) -> None:
    """The paper's plant takes 4 exponential sub-steps of 4 f_ctrl evaluations and one
    rate evaluation per 1 ms step (17), within 1.5e-7 of solve_ivp. Tyre lift-off (which
    never acts on this road: the same equations) keeps classical RK4 at max_substep, 5 x 4
    full evaluations, and is no more accurate."""
    errors, evaluations = _plant(fmus["qov"], tmp_path, {})
    rk4_errors, rk4_evaluations = _plant(fmus["qov"], tmp_path, {"tyre_liftoff": 1})
    assert (evaluations, rk4_evaluations) == (4 * 4 + 1, 5 * 4)
    assert max(errors.values()) < 1.5e-7, errors
    assert max(errors.values()) <= max(rk4_errors.values()), (errors, rk4_errors)


def test_observer_follows_new_gains_after_reset(fmus: dict[str, Path], tmp_path: Path) -> None:
    """The observer keeps its structure and gains between steps; new gains after fmi2Reset
    are taken (the kept ones are keyed on the parameters' version), as a fresh instance."""
    def run(s: object, vr: dict[str, int], reals: dict[str, float] | None) -> list[float]:
        start(s, vr, reals=reals)
        out = []
        for k in range(200):
            s.setReal([vr["acc_s"], vr["acc_us"], vr["u"]],
                      [math.sin(0.05 * k), math.cos(0.03 * k), 0.3])
            s.doStep(k * 1e-3, 1e-3)
            out.append(s.getReal([vr["F_D_hat"]])[0])
        return out

    names = [f"L_{i}{j}" for i in range(1, 6) for j in (1, 2)]
    with slave(fmus["observer"], tmp_path, "reset") as (s, vr):
        first = run(s, vr, None)
        gains = {n: 0.8 * v for n, v in zip(names, s.getReal([vr[n] for n in names]),
                                            strict=True)}
        s.reset()
        again = run(s, vr, gains)
    with slave(fmus["observer"], tmp_path, "fresh") as (s, vr):
        fresh = run(s, vr, gains)
    assert again == fresh
    assert again != first


def test_tanh_of_the_models_is_within_two_ulp(tmp_path: Path) -> None:
    """cosim_tanh (shared/numerics.h), every model's tanh, against long double tanhl over
    [-40, 40] and down to tiny arguments: within 2.6e-16 relative (libm's expm1-based tanh
    costs three times as much, and its bits differ between platforms' libms)."""
    src = tmp_path / "tanh.c"
    src.write_text(r"""
#include <stdio.h>
#include "numerics.h"
int main(void) {
    double worst = 0.0;
    long i;
    for (i = -4000000; i <= 4000000; i++) {
        double x = i * 1e-5 * (1.0 + 0.3 * sin((double)i)), got = cosim_tanh(x);
        long double t = tanhl((long double)x);
        double rel = t == 0.0L ? fabs(got) : (double)fabsl((got - t) / t);
        if (rel > worst) worst = rel;
    }
    for (i = 1; i < 2000; i++) {
        double x = -ldexp(1.0, -(int)(i / 2));
        long double t = tanhl((long double)x);
        double rel = (double)fabsl((cosim_tanh(x) - t) / t);
        if (rel > worst) worst = rel;
    }
    printf("%.17g %d %d\n", worst, cosim_tanh(1e300) == 1.0, cosim_tanh(-800.0) == -1.0);
    return 0;
}
""")
    exe = tmp_path / "tanh"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                    f"-I{FMU_SRC / 'shared'}", str(src), "-o", str(exe), "-lm"], check=True)
    worst, big, small = subprocess.run([str(exe)], check=True, capture_output=True,
                                       text=True).stdout.split()
    assert float(worst) < 2.6e-16
    assert big == small == "1"
