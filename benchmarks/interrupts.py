"""Signals at random moments: every command ends with exit 130 (or 0, when it finished
first), no traceback, no temporary file in its output folder and no folder left in TMPDIR.

Run: python benchmarks/interrupts.py [--trials N] [--commands run,table2,...]

Each trial starts a command in a fresh output folder and its own TMPDIR, sends SIGINT or
SIGTERM (alternately) at a uniformly random moment within the command's measured run time
(a first, undisturbed run of each command measures it), then checks:

- the exit status is 130 (interrupted) or 0 (it had finished);
- stderr holds no "Traceback";
- the output folder holds no temporary file (``.*.tmp``) and every file in it is complete
  (a CSV ends with a newline, a PNG with its IEND chunk);
- TMPDIR is empty again.

It prints the counts per command and the failing trials' stderr tails. A signal that arrives
while the interpreter itself starts, before the console script has installed its handlers
(the time of ``python -c "import cosim.console"``, measured here), takes Python's default
action (143 for SIGTERM, a KeyboardInterrupt traceback for SIGINT): such trials are counted
apart, as "pre-start". The
FMUs and designs are built once beforehand into a cache of the run's own, so the trials time
the commands, not their first build.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, __file__.rsplit("/", 1)[0])

from _common import header

#: The commands tried, each with its output folder option.
COMMANDS = {
    "run": ["run", "test2", "--out", "{out}"],
    "table2": ["table2", "--out", "{out}"],
    "robustness": ["robustness", "--cases", "rough, skyhook duty, 5 ms", "--no-ablations",
                   "--out", "{out}"],
    "fullcar": ["fullcar", "car_pitch", "--out", "{out}"],
    "sweep": ["sweep", "robustness_tau", "--out", "{out}", "--overwrite"],
    "replay": ["replay", "example_recording", "--out", "{out}"],
}


#: The console script a user runs (beside this Python), else the module.
SCRIPT = ([str(Path(sys.executable).with_name("cosim"))]
          if Path(sys.executable).with_name("cosim").is_file()
          else [sys.executable, "-m", "cosim.cli"])


def _cosim(argv: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen([*SCRIPT, *argv], env=env, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


def _problems(out: Path, tmp: Path, status: int, err: str) -> list[str]:
    found = []
    if status not in (0, 130):
        found.append(f"exit {status}")
    if "Traceback" in err:
        found.append("traceback")
    for path in out.rglob("*") if out.exists() else []:
        if path.is_file() and path.name.endswith(".tmp"):
            found.append(f"temporary file {path.name}")
        elif path.suffix == ".csv" and path.stat().st_size and \
                not path.read_bytes().endswith(b"\n"):
            found.append(f"truncated {path.name}")
        elif path.suffix == ".png" and not path.read_bytes().endswith(b"IEND\xaeB`\x82"):
            found.append(f"truncated {path.name}")
    left = list(tmp.iterdir())
    if left:
        found.append(f"left in TMPDIR: {', '.join(p.name for p in left)}")
    return found


def trial(argv: list[str], env: dict[str, str], base: Path, delay: float | None,
          sig: int) -> tuple[int, str, list[str], float]:
    """One run, signalled after ``delay`` s (None: undisturbed); status, stderr, problems,
    its wall time."""
    out = Path(tempfile.mkdtemp(dir=base, prefix="out-"))
    tmp = Path(tempfile.mkdtemp(dir=base, prefix="tmp-"))
    args = [a.format(out=out) for a in argv]
    start = time.monotonic()
    proc = _cosim(args, {**env, "TMPDIR": str(tmp)})
    if delay is not None:
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        err += "\n(hung: killed after 120 s)"
    wall = time.monotonic() - start
    status = proc.returncode if proc.returncode >= 0 else 128 - proc.returncode
    problems = _problems(out, tmp, status, err)
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(tmp, ignore_errors=True)
    return status, err, problems, wall


def interpreter_start(repeats: int = 7) -> float:
    """s, the shortest time this Python takes to start and import the console script's
    module, whose first lines install the signal handlers."""
    times = []
    for _ in range(repeats):
        t0 = time.monotonic()
        subprocess.run([sys.executable, "-c", "import cosim.console"], check=True)
        times.append(time.monotonic() - t0)
    return min(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=50, help="signalled runs per command")
    ap.add_argument("--commands", default=",".join(COMMANDS),
                    help=f"comma-separated, of {', '.join(COMMANDS)}")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    names = [n.strip() for n in args.commands.split(",") if n.strip()]
    unknown = [n for n in names if n not in COMMANDS]
    if unknown:
        ap.error(f"unknown command(s) {unknown}; known: {', '.join(COMMANDS)}")
    print(header("cosim interrupts: SIGINT/SIGTERM at random moments of each command"))
    start = interpreter_start()
    print(f"# {args.trials} signalled runs per command, seed {args.seed}; the interpreter "
          f"starts in {1e3 * start:.0f} ms")
    failures = 0
    with tempfile.TemporaryDirectory(prefix="cosim-interrupts-") as base_dir:
        base = Path(base_dir)
        env = {**os.environ, "COSIM_CACHE_DIR": str(base / "cache"), "MPLBACKEND": "agg"}
        print(f"{'command':<11} {'run s':>6} {'130':>5} {'0':>5} {'pre-start':>9} {'bad':>5}")
        for name in names:
            argv = COMMANDS[name]
            status, err, problems, wall = trial(argv, env, base, None, signal.SIGINT)
            if status != 0 or problems:  # the first, undisturbed run must be clean
                print(f"{name:<11} undisturbed run failed ({status}): {problems}\n{err[-800:]}")
                failures += 1
                continue
            _, _, _, wall = trial(argv, env, base, None, signal.SIGINT)  # warm
            counts = {130: 0, 0: 0, "pre": 0, "bad": 0}
            bad: list[str] = []
            for k in range(args.trials):
                delay = rng.uniform(0.0, wall * 1.05)
                sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
                status, err, problems, _ = trial(argv, env, base, delay, sig)
                if problems and delay < start:
                    counts["pre"] += 1
                elif problems:
                    counts["bad"] += 1
                    bad.append(f"  {name} {signal.Signals(sig).name} at {delay:.2f} s: "
                               f"{'; '.join(problems)}\n    " + "\n    ".join(
                                   err.strip().splitlines()[-4:]))
                else:
                    counts[status] += 1
            failures += counts["bad"]
            print(f"{name:<11} {wall:6.2f} {counts[130]:5d} {counts[0]:5d} {counts['pre']:9d} "
                  f"{counts['bad']:5d}")
            for line in bad:
                print(line)
    print(f"# {failures} bad trial(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
