"""The 4-FMU system (road, pwm, plant, observer) run by three masters: ours, libcosim, fmpy SSP.

Run: PYTHONPATH=src python benchmarks/master.py [--repeats N] [--ssp-repeats N] [--duration S]

Scenarios test1 (bumps) and test2 (ISO 8608 road), 20 s at 1 ms, exported once with
``cosim.master.ssp`` (all three masters run the same FMUs with the same parameter values):

- ours: ``cosim.master.CoSimulation`` under Gauss-Seidel and Jacobi;
- libcosim: ``libcosimpy`` ``CosimExecution.from_ssp_file`` (Jacobi), no observer attached.
  It instantiates FMUs with loggingOn = true; our FMUs then log status messages only (no
  per-call trace), so its cost here is its own. It varies a lot from run to run (one FMU
  alone: 3-50 us per step in a quick probe); we have not profiled where it goes;
- fmpy: ``fmpy.ssp.simulation.simulate_ssp`` (Jacobi) with a ParameterSet.

Setup (load, instantiate, bind parameters) and stepping (initialise + every macro step) are
timed separately; the ratios and targets compare *stepping* wall time (the CPU column is the
process CPU time of the stepping, all threads). Ours: setup = CoSimulation(), stepping =
run(). libcosim: setup = from_ssp_file(), stepping = simulate_until(stop). simulate_ssp is
one call: its setup is estimated by a one-step call, and its stepping is the full call minus
that. Medians over the repeats, every master fresh in each repeat, the masters interleaved
round robin. Targets (issue 4): ours <= 1.0 x libcosim, <= 0.5 x simulate_ssp, <= 2 us
per FMU-step.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import header
from cosim.experiments.experiment import design_for, ensure_fmus, scenario_system
from cosim.experiments.scenario import load_scenario
from cosim.master import CoSimulation, System
from cosim.master.ssp import export_ssp, fmpy_parameter_set

SCENARIOS = (("test1", "bumps"), ("test2", "ISO road"))
N_FMUS = 4


Times = tuple[float, float, float]  # setup wall s, stepping wall s, stepping CPU s


def ours(system: System, algorithm: str) -> Times:
    """Times of one fresh run of our master."""
    t0 = time.perf_counter()
    cs = CoSimulation(system, algorithm)
    t1, c1 = time.perf_counter(), time.process_time()
    try:
        cs.run(progress=False)
        t2, c2 = time.perf_counter(), time.process_time()
    finally:
        cs.close()
    return t1 - t0, t2 - t1, c2 - c1


def libcosim(system: System, ssp: Path) -> Times:
    """Times of one fresh libcosim execution of the .ssp (CPU time of all its threads)."""
    from libcosimpy.CosimExecution import CosimExecution

    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=round(system.step * 1e9))
    t1, c1 = time.perf_counter(), time.process_time()
    assert ex.simulate_until(round(system.stop * 1e9))
    t2, c2 = time.perf_counter(), time.process_time()
    del ex
    return t1 - t0, t2 - t1, c2 - c1


def fmpy_ssp(system: System, ssp: Path) -> Times:
    """Times of simulate_ssp: setup from a one-step call, the rest of a full call stepping."""
    from fmpy.ssp.simulation import simulate_ssp

    pset = fmpy_parameter_set(system)
    t0, c0 = time.perf_counter(), time.process_time()
    simulate_ssp(str(ssp), stop_time=system.step, step_size=system.step, parameter_set=pset)
    t1, c1 = time.perf_counter(), time.process_time()
    simulate_ssp(str(ssp), stop_time=system.stop, step_size=system.step, parameter_set=pset)
    t2, c2 = time.perf_counter(), time.process_time()
    return t1 - t0, (t2 - t1) - (t1 - t0), (c2 - c1) - (c1 - c0)


def measure(system: System, ssp: Path, repeats: int, ssp_repeats: int
            ) -> dict[str, tuple[float, float, float, int]]:
    """{master: (median setup, stepping, stepping CPU s, repeats)}, masters round robin."""
    runners: dict[str, tuple[Callable[[], Times], int]] = {
        "ours gauss-seidel": (lambda: ours(system, "gauss-seidel"), repeats),
        "ours jacobi": (lambda: ours(system, "jacobi"), repeats),
        "libcosim (libcosimpy)": (lambda: libcosim(system, ssp), repeats),
        "fmpy simulate_ssp": (lambda: fmpy_ssp(system, ssp), ssp_repeats),
    }
    times: dict[str, list[Times]] = {k: [] for k in runners}
    for r in range(max(repeats, ssp_repeats)):
        for name, (fn, n) in runners.items():
            if r < n:
                times[name].append(fn())
    return {k: (*(statistics.median(x[i] for x in v) for i in range(3)), len(v))
            for k, v in times.items()}


def report(label: str, system: System, res: dict[str, tuple[float, float, float, int]]
           ) -> list[str]:
    """Rows of one scenario, the ratios and the targets."""
    n = system.n_steps
    lines = [f"\n## {label}: {N_FMUS} FMUs, {system.stop:g} s at {system.step * 1e3:g} ms "
             f"= {n} macro steps",
             f"{'master':<24}{'setup ms':>10}{'stepping s':>12}{'us/step':>10}"
             f"{'us/FMU-step':>13}{'CPU us/step':>13}{'repeats':>9}"]
    for name, (setup, step, cpu, reps) in res.items():
        us = step / n * 1e6
        lines.append(f"{name:<24}{setup * 1e3:>10.1f}{step:>12.3f}{us:>10.2f}"
                     f"{us / N_FMUS:>13.2f}{cpu / n * 1e6:>13.2f}{reps:>9}")
    lc = res["libcosim (libcosimpy)"][1]
    fm = res["fmpy simulate_ssp"][1]
    lines.append("ratios and targets (stepping):")
    for name in ("ours gauss-seidel", "ours jacobi"):
        mine = res[name][1]
        per_fmu = mine / n * 1e6 / N_FMUS
        lines.append(
            f"  {name:<18} ours/libcosim {mine / lc:5.2f} (<= 1.0 {_verdict(mine / lc <= 1.0)})"
            f"   ours/simulate_ssp {mine / fm:5.3f} (<= 0.5 {_verdict(mine / fm <= 0.5)})"
            f"   {per_fmu:.2f} us/FMU-step (<= 2 {_verdict(per_fmu <= 2.0)})")
    return lines


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats of ours and libcosim")
    ap.add_argument("--ssp-repeats", type=int, default=3, help="repeats of simulate_ssp")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    args = ap.parse_args()
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    fmus = ensure_fmus()
    print(header("co-simulation masters: ours vs libcosim vs fmpy simulate_ssp"))
    print("# stepping = initialise + all macro steps; setup = load + instantiate (not compared)")
    print(f"# load average at start {_load()} (2 cores shared: wall times vary with it)")
    print("# libcosim varies a lot between runs on this VM: read its ratio as an order of size")
    with tempfile.TemporaryDirectory() as tmp:
        for name, label in SCENARIOS:
            sc = dataclasses.replace(load_scenario(name), duration=args.duration)
            system = scenario_system(sc, design_for(sc.params, sc.design), fmus, "jacobi")
            ssp = export_ssp(system, Path(tmp) / f"{name}.ssp", name=name)
            res = measure(system, ssp, args.repeats, args.ssp_repeats)
            print("\n".join(report(f"{name} ({label})", system, res)), flush=True)
    print(f"\n# load average at end {_load()}")
    return 0


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


if __name__ == "__main__":
    sys.exit(main())
