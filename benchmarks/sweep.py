"""Sweep throughput: 64 runs of test 2, serially, in 2 local workers, on a 2-worker Dask cluster.

    PYTHONPATH=src python benchmarks/sweep.py [--runs 64] [--repeats 3] [--no-dask]

The 64 rows differ by their sensor-noise seed (same design, so every row costs the same).
Each configuration runs the whole sweep (``run_sweep``, results written, no plots) and its
median wall time is reported; the local pool's time includes forking its workers. The Dask
LocalCluster (127.0.0.1, 2 worker processes, 1 thread each) is started once, outside the
timings; its first sweep, on fresh workers (imports, FMU transfer and extraction), is
reported separately. Parallel efficiency = T_serial / (workers x T_parallel); the Dask
per-task overhead = (workers x T_dask - T_serial) / runs. The machine may be shared: the
"run ms" and "busy" columns tell contention (runs get slower) from executor overhead
(workers idle).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import header, median_time

SPEC = """
[sweep]
description = "benchmark: test 2 with {runs} sensor-noise seeds"
scenarios = ["test2"]

[random]
samples = {runs}
seed = 1
"plant.noise_seed" = {{ integers = [0, 1000000] }}
"""


def _rows(res: Any) -> list[str]:
    return [repr({k: v for k, v in r.items() if k not in ("wall_time_s", "worker")})
            for r in res.rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true",
                    help="serial and local pool only (the efficiency target), no Dask cluster")
    args = ap.parse_args()

    from cosim.experiments.experiment import ensure_fmus
    from cosim.sweep import load_spec, run_sweep

    print(header(f"sweep: {args.runs} runs of test 2 (20 s at 1 ms), median of "
                 f"{args.repeats}"))
    print("# load average at start " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    tmp = Path(tempfile.mkdtemp(prefix="cosim-bench-sweep-"))
    try:
        _bench(args.runs, args.repeats, tmp, ensure_fmus(tmp / "fmus"), run_sweep, load_spec,
               dask=not args.no_dask)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print("# load average at end " + " ".join(f"{x:.2f}" for x in os.getloadavg()))


def _bench(runs: int, repeats: int, tmp: Path, fmus: Any, run_sweep: Any, load_spec: Any,
           dask: bool = True) -> None:
    """The three timings; ``fmus`` is a private build (not shared with other runs)."""
    spec_path = tmp / "bench.toml"
    spec_path.write_text(SPEC.format(runs=runs))
    spec = load_spec(spec_path)
    last: dict[str, Any] = {}

    def sweep(name: str, **kw: Any) -> None:
        last[name] = run_sweep(spec, tmp / name, overwrite=True, fmus=fmus, progress=False,
                               plots=False, **kw)

    # serial and pool take turns, so a drift of this shared machine's speed between the two
    # phases does not bias their ratio (the efficiency)
    times: dict[str, list[float]] = {"serial": [], "local pool, 2 workers": []}
    for _ in range(repeats):
        times["serial"].append(median_time(lambda: sweep("serial", workers=1), 1)[0])
        times["local pool, 2 workers"].append(median_time(lambda: sweep("pool", workers=2),
                                                          1)[0])
    results: dict[str, tuple[float, list[float]]] = {
        name: (statistics.median(ts), ts) for name, ts in times.items()}
    cold = math.nan
    if dask:
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            t0 = time.perf_counter()
            sweep("dask", scheduler=cluster.scheduler_address)
            cold = time.perf_counter() - t0
            results["dask LocalCluster, 2 workers"] = median_time(
                lambda: sweep("dask", scheduler=cluster.scheduler_address), repeats)
    _report(runs, results, cold, last)


def _report(runs: int, results: dict[str, tuple[float, list[float]]], cold: float,
            last: dict[str, Any]) -> None:
    t_serial = results["serial"][0]
    print(f"{'executor':<30} {'median s':>9} {'speed-up':>9} {'efficiency':>11} "
          f"{'run ms':>7} {'busy':>7}   times s")
    for (name, (med, times)), key in zip(results.items(), ("serial", "pool", "dask"),
                                         strict=False):
        workers = 1 if name == "serial" else 2
        speed = t_serial / med
        rows = last[key].rows
        run_ms = 1e3 * statistics.mean(r["wall_time_s"] for r in rows)
        busy = sum(r["wall_time_s"] for r in rows) / (workers * last[key].elapsed)
        print(f"{name:<30} {med:>9.2f} {speed:>9.2f} {100 * speed / workers:>10.1f} % "
              f"{run_ms:>7.0f} {100 * busy:>6.1f} %   " + " ".join(f"{t:.2f}" for t in times))
    print("# run ms: mean in-worker time of one run (it grows when the cores are shared);")
    print("# busy: in-worker time / (workers x sweep time) of the last sweep, i.e. the")
    print("#   efficiency the executor would reach with each worker on a core of its own")
    if "dask" in last:
        t_dask = results["dask LocalCluster, 2 workers"][0]
        print(f"dask first sweep on fresh workers: {cold:.2f} s (imports, FMU transfer, "
              "extraction)")
        print(f"dask per-task overhead: {1e3 * (2 * t_dask - t_serial) / runs:.1f} ms "
              f"(= (2 x T_dask - T_serial) / {runs})")
    pool_t = results["local pool, 2 workers"][0]
    print(f"local pool per-task overhead: {1e3 * (2 * pool_t - t_serial) / runs:.1f} ms")
    failed = {k: res.failed for k, res in last.items()}
    print(f"failed rows per executor: {failed}")
    same = all(_rows(res) == _rows(last["serial"]) for res in last.values())
    print(f"rows identical on the {len(last)} executors (all but wall time, worker): {same}")
    target = t_serial / (2 * pool_t) >= 0.9
    print(f"target: local pool efficiency >= 90 % on 2 workers: {'met' if target else 'MISSED'}")


if __name__ == "__main__":
    main()
