"""``cosim robustness``: rig-like plants, every estimator on the same samples."""

from __future__ import annotations

import argparse
import fnmatch
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from cosim.cli.options import add_fmu_dir, add_no_figures, fmus_of
from cosim.data.output import write_text
from cosim.errors import UsageError

if TYPE_CHECKING:
    from cosim.robustness.spec import Case, Suite

HELP = "rig-like plants, every estimator on the same samples: the robustness report"
DESCRIPTION = """\
Run the robustness suite: rig-like plants that are not the observer's model (hysteretic
damper, parameter errors, tyre lift-off, a fading damper, sensor chains and miscalibrated
sensors, 1 to 10 ms sampling, the duty fixed, over the whole range, switched on and off, or
a controller's), each case's physics once and every estimator (the package's designs and the
Kalman baselines) on the same samples; write robustness.md, robustness.csv,
robustness_duty.csv (the error by duty) and figures. --tune runs the one-time grid search of
the estimators' noise settings on the suite's tuning cases instead.
"""


def arguments(p: argparse.ArgumentParser) -> None:
    """The suite, the output folder, the case selection, the ablations, --tune, the FMUs."""
    p.add_argument("--suite", metavar="TOML", default=None,
                   help="a suite spec (default: the shipped one)")
    p.add_argument("--out", metavar="DIR", default="results/robustness",
                   help="output folder (default: results/robustness)")
    p.add_argument("--cases", metavar="PATTERN", default=None,
                   help="run only the cases (and ablations) whose name matches this "
                   "shell-style pattern, e.g. 'rough*', or numbers in the report's order, "
                   "e.g. 1 or 1-4,9")
    p.add_argument("--no-ablations", action="store_true", help="skip the ablation rows")
    add_no_figures(p)
    p.add_argument("--tune", metavar="NAME", nargs="*", default=None,
                   help="tune the noise settings of these estimators (default: every "
                   "estimator with noise settings) on the tuning cases, print the grid")
    add_fmu_dir(p)


def select_cases(cases: tuple[Case, ...], wanted: str) -> tuple[Case, ...]:
    """The cases named by a shell-style pattern, or by numbers (1-based, the report's
    order): ``3``, ``1-4,9``."""
    if not re.fullmatch(r"\s*\d+(\s*-\s*\d+)?(\s*,\s*\d+(\s*-\s*\d+)?)*\s*", wanted):
        return tuple(c for c in cases if fnmatch.fnmatch(c.name, wanted))
    chosen: set[int] = set()
    for part in wanted.split(","):
        lo, _, hi = part.partition("-")
        first, last = int(lo), int(hi or lo)
        if not 1 <= first <= last <= len(cases):
            raise UsageError(f"--cases {wanted!r}: {part.strip()} is not within 1-{len(cases)} "
                             "(the cases in the report's order)")
        chosen.update(range(first, last + 1))
    return tuple(c for k, c in enumerate(cases, start=1) if k in chosen)


def run(args: argparse.Namespace) -> int:
    """Run the suite (or tune its estimators) and write the report."""
    from cosim.robustness.report import format_report, write_report
    from cosim.robustness.run import run_suite
    from cosim.robustness.spec import load_suite

    suite = load_suite(args.suite)
    fmus = fmus_of(args)
    out = Path(args.out)

    def progress(msg: str) -> None:
        print(f"  running {msg}", file=sys.stderr, flush=True)

    if args.tune is not None:
        return _tune(suite, fmus, args.tune, out, progress)
    cases = suite.cases + (() if args.no_ablations else suite.ablations)
    if args.cases:
        cases = select_cases(cases, args.cases)
        if not cases:
            raise UsageError(f"--cases {args.cases!r} matches no case; cases: "
                                 f"{[c.name for c in suite.cases]}")
    results = run_suite(suite, fmus, cases, progress)
    written = write_report(suite, results, out, figures=args.figures)
    print(format_report(suite, results))
    for path in written:
        print(f"  wrote {path}")
    return 0


def _tune(suite: Suite, fmus: dict[str, Path], names: list[str], out: Path,
          progress: Callable[[str], None]) -> int:
    from cosim.robustness.tune import best, format_tuning, keeps_table2, tune

    tunable = [e.name for e in suite.estimators
               if not e.designed or e.settings.get("time") == "discrete"
               or e.name == suite.default]
    names = names or tunable
    for n in names:
        if n not in [e.name for e in suite.estimators]:
            raise UsageError(f"--tune: no estimator {n!r}; estimators: "
                                 f"{[e.name for e in suite.estimators]}")
    points = tune(suite, fmus, names, progress=progress)

    def table2(p: object) -> bool:
        ok = keeps_table2(p.road, p.model_error, fmus)  # type: ignore[attr-defined]
        print(f"  {p.estimator} at road {p.road:g}, model error {p.model_error:g}: "  # type: ignore[attr-defined]
              f"Table 2 {'at or below the paper' if ok else 'above the paper'}",
              file=sys.stderr, flush=True)
        return ok

    winners = {n: best(points, n, table2 if n == suite.default else None) for n in names}
    text = format_tuning(suite, points, winners)
    write_text(out / "tuning.md", text + "\n", what="tuning table")
    print(text)
    for n, b in winners.items():
        print(f"{n}: road {b.road:g} m^2/s, model error {b.model_error:g} N^2/s "
              f"(ESR {b.esr:.5f})")
    print(f"  wrote {out / 'tuning.md'}")
    return 0
