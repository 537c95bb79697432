"""Wall and CPU time of whole commands: `cosim run test2` and `cosim table2`, with and without
figures.

Run: python benchmarks/startup.py [--repeats N] [--instructions]

Each command runs as a fresh process (``<this python> -m cosim.cli ...``) into a temporary
folder, after one warm-up that builds the FMUs and keeps the designs (what a user's second
command finds). Medians of the repeats, the commands taking turns. Besides the commands, the
time of a bare interpreter and of importing what a run needs, to show where the time goes.
The commands run with Python's bytecode cache on, in the benchmark's temporary folder, as
a user's Python keeps one (see ``bytecode_env``).
CPU is the child's user + system time (getrusage). Targets (issue 11): `cosim table2` <= 3 s
and `cosim run test2` <= 1.5 s wall on this machine; (issue 26) `cosim run test2 --no-figures`
<= 0.25 s CPU, printed both whole and beyond the interpreter and the imports of a run without
figures (the command's own work).

``--baseline PYTHON`` also runs `cosim run test2 --no-figures` with another installation's
interpreter (a virtual environment holding another commit of the package, e.g. issue 26's
4790ecb), taking turns with the others, and prints this tree's ratio to it: issue 26's target
of 0.25 s CPU was set against 0.45 s for that commit, so in the same run on a shared machine
it reads as at most 0.25 / 0.45 = 0.56 times that commit's CPU.

``--instructions`` also counts, with valgrind's callgrind, the user-space instructions of one
run of each command without figures, whole process: they do not move with the machine's load
(system calls and page faults are not in them), so they show what a change saves where the
CPU seconds of a shared machine cannot.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import header
from cosim.cli import BLAS_THREADS

IMPORTS = ("import numpy, fmpy.fmi2, matplotlib.figure, "
           "matplotlib.backends.backend_agg, cosim.experiments.experiment")
#: What a run without figures imports (no matplotlib): the base of its own work's CPU.
IMPORTS_NO_FIGURES = "import numpy, fmpy.fmi2, cosim.cli, cosim.experiments.experiment"


#: The row of --baseline, and issue 26's target as a ratio to it (0.25 s against 0.45 s).
BASELINE = "baseline: cosim run test2 --no-figures"
TARGET_RATIO = 0.25 / 0.45


def commands(out: Path, baseline: str | None = None) -> dict[str, list[str]]:
    py = [sys.executable]
    extra = ({BASELINE: [baseline, "-m", "cosim.cli", "run", "test2", "--out", str(out / "b"),
                         "--no-figures"]} if baseline else {})
    return {**extra,
        "python -c pass": [*py, "-c", "pass"],
        "imports of a run": [*py, "-c", IMPORTS],
        "imports of a run, no figures": [*py, "-c", IMPORTS_NO_FIGURES],
        "cosim run test2": [*py, "-m", "cosim.cli", "run", "test2", "--out", str(out / "r")],
        "cosim run test2 --no-figures": [*py, "-m", "cosim.cli", "run", "test2", "--out",
                                         str(out / "rn"), "--no-figures"],
        "... --format npz": [*py, "-m", "cosim.cli", "run", "test2", "--out", str(out / "rz"),
                             "--no-figures", "--format", "npz"],
        "cosim table2": [*py, "-m", "cosim.cli", "table2", "--out", str(out / "t")],
        "cosim table2 --no-figures": [*py, "-m", "cosim.cli", "table2", "--out",
                                      str(out / "tn"), "--no-figures"],
    }


def bytecode_env(tmp: Path) -> dict[str, str]:
    """The commands' environment: Python's bytecode cache on, in ``tmp``. A user's Python
    writes the bytecode of what it imports on the first run and reads it afterwards; a
    machine with PYTHONDONTWRITEBYTECODE set (this VM has it) would compile every module of
    the checkout that has no up-to-date bytecode on every command instead. Here the warm-up
    fills a cache of the benchmark's own (PYTHONPYCACHEPREFIX), so nothing is written into
    the checkout or the environment. OpenBLAS runs on the threads a command's process
    takes (:data:`cosim.cli.BLAS_THREADS` unless the environment says otherwise)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    # OpenBLAS's threads as a command's process has them (cosim.cli.single_threaded_blas),
    # so that the rows of bare imports are the base of the commands' own CPU
    env.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    return env


def own_env(cmd: list[str], env: dict[str, str]) -> dict[str, str]:
    """``env`` for ``cmd``: another installation's interpreter (--baseline) without
    PYTHONPATH, which would import this tree's package into it."""
    if cmd[0] == sys.executable:
        return env
    return {k: v for k, v in env.items() if k != "PYTHONPATH"}


def wall(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run of cmd."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=own_env(cmd, env))
    w = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return w, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


#: The rows counted by --instructions (the figures' worker processes are not followed).
COUNTED = ("python -c pass", "imports of a run, no figures", "cosim run test2 --no-figures",
           "... --format npz", BASELINE)


def instructions(cmd: list[str], env: dict[str, str]) -> int:
    """User-space instructions of one run of ``cmd`` (callgrind, whole process)."""
    proc = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                           *cmd], env={**own_env(cmd, env), "PYTHONHASHSEED": "0"}, check=True,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    found = re.search(r"Collected : (\d+)", proc.stderr)
    if found is None:
        raise SystemExit(f"callgrind printed no count for {cmd[2:]}: {proc.stderr[-300:]}")
    return int(found.group(1))


def print_instructions(counts: dict[str, int]) -> None:
    base = counts["imports of a run, no figures"]
    print(f"\n{'command (callgrind, one run)':<40}{'instructions':>14}{'beyond imports':>16}")
    for name, n in counts.items():
        beyond = f"{(n - base) / 1e6:>14,.0f} M" if name.startswith(("cosim", "...")) else ""
        print(f"{name:<40}{n / 1e6:>12,.0f} M{beyond}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", metavar="PYTHON",
                    help="also run cosim run test2 --no-figures with this interpreter (another "
                    "installation of the package) and print the ratio to it")
    ap.add_argument("--instructions", action="store_true",
                    help="also count each command's instructions with callgrind (needs "
                    "valgrind)")
    args = ap.parse_args()
    if args.instructions and shutil.which("valgrind") is None:
        raise SystemExit("--instructions needs valgrind (Debian: apt-get install valgrind)")
    print(header("whole commands, fresh processes, warm caches"))
    with tempfile.TemporaryDirectory() as tmp:
        cmds = commands(Path(tmp), args.baseline)
        env = bytecode_env(Path(tmp))
        print("# bytecode cache: on, in the benchmark's temporary folder (PYTHONPYCACHEPREFIX)"
              + ("; this environment sets PYTHONDONTWRITEBYTECODE, which the commands do not "
                 "inherit" if os.environ.get("PYTHONDONTWRITEBYTECODE") else ""))
        for cmd in cmds.values():  # warm-up: FMUs built, designs kept, stepping loop and
            wall(cmd, env)         # bytecode compiled
        before = os.getloadavg()
        times: dict[str, list[float]] = {k: [] for k in cmds}
        cpus: dict[str, list[float]] = {k: [] for k in cmds}
        for _ in range(args.repeats):
            for name, cmd in cmds.items():
                w, c = wall(cmd, env)
                times[name].append(w)
                cpus[name].append(c)
        after = os.getloadavg()
        counts = ({name: instructions(cmds[name], env) for name in COUNTED if name in cmds}
                  if args.instructions else None)
    print(f"# load average before {before[0]:.2f} {before[1]:.2f}, "
          f"after {after[0]:.2f} {after[1]:.2f}")
    print(f"{'command':<40}{'median s':>10}{'min':>8}{'max':>8}{'CPU s':>8}")
    for name, ts in times.items():
        print(f"{name:<40}{statistics.median(ts):>10.2f}{min(ts):>8.2f}{max(ts):>8.2f}"
              f"{statistics.median(cpus[name]):>8.2f}")
    for name, target in (("cosim run test2", 1.5), ("cosim table2", 3.0)):
        med = statistics.median(times[name])
        print(f"target {name} <= {target:g} s: {med:.2f} s, "
              f"{'met' if med <= target else 'MISSED'}")
    imports = statistics.median(cpus["imports of a run, no figures"])
    for name in ("cosim run test2 --no-figures", "... --format npz"):
        cpu = statistics.median(cpus[name])
        print(f"target {name} <= 0.25 s CPU (issue 26): {cpu:.2f} s whole, "
              f"{cpu - imports:.2f} s beyond its imports ({imports:.2f} s), "
              f"{'met' if cpu <= 0.25 else 'MISSED'} whole, "
              f"{'met' if cpu - imports <= 0.25 else 'MISSED'} beyond the imports")
    if args.baseline:
        print_baseline(cpus, counts)
    if counts is not None:
        print_instructions(counts)
    return 0


def print_baseline(cpus: dict[str, list[float]], counts: dict[str, int] | None) -> None:
    """This tree's CPU (and instructions) for a run without figures as a ratio to the
    baseline's, against issue 26's target read as a ratio (:data:`TARGET_RATIO`)."""
    ours = statistics.median(cpus["cosim run test2 --no-figures"])
    theirs = statistics.median(cpus[BASELINE])
    ratio = ours / theirs
    print(f"target cosim run test2 --no-figures <= {TARGET_RATIO:.3f}x the baseline's CPU "
          f"(issue 26: 0.25 s against 0.45 s): {ours:.3f} s against {theirs:.3f} s, "
          f"{ratio:.3f}x, {'met' if ratio <= TARGET_RATIO else 'MISSED'}")
    if counts is not None:
        n = counts["cosim run test2 --no-figures"] / counts[BASELINE]
        print(f"  in instructions: {n:.3f}x the baseline's")


if __name__ == "__main__":
    sys.exit(main())
