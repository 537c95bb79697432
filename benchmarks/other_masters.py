"""Agreement with fmusim and the FMU Compliance Checker: each FMU of the package's default set
run alone in the other tool, on the inputs it saw in a Jacobi run of the package's master.

Run: python benchmarks/other_masters.py [--fmusim PATH] [--fmu-check PATH] [--fmi 2,3]

Neither tool is on PyPI or Debian; both are built from source (docs/master.md says which
versions; CI cannot fetch them, so no test depends on them). Every FMU of the set is an
instance of one of SYSTEMS, run with `cosim.master.CoSimulation` under Jacobi with every
input and output recorded. In a Jacobi step each input is its source's output at the start
of the step, which is what both tools give an FMU from an input file: the value at the
step's start time, interpolated (exactly the row's value on the grid). So the FMU alone on
its recorded inputs, with its parameters as start values, must reproduce the master's run.

- fmusim (Reference FMUs v0.0.39): `fmusim --interface-type cs --stop-time T
  --output-interval h --input-file IN --start-value NAME VALUE ... FMU`, FMI 2.0 and 3.0
  (an FMI 3.0 array is one column, its values separated by spaces). Its CSV keeps 16
  digits (%.16g): ours are printed so before they are compared. It steps from t_k = k h
  to t_k+1 with a step of t_k+1 - t_k, which is a few ulp off h for most k, where the
  master passes h itself: a plant integrating over the step sees that.
- fmuCheck (FMUComplianceChecker with FMIL 2.0.3, FMI 1.0 and 2.0 only): `fmuCheck.linux64
  -h h -s T -n 0 -i IN FMU`. It sets no start values, so it runs the FMU at its defaults on
  the same inputs, compared with fmpy's `simulate_fmu` doing the same (fmpy steps as fmusim
  does). Its CSV keeps 17 digits. It reports its own and the FMU's warnings and errors. It
  sums its time step by step (t += h), so its FMUs see times off k h (3.4e-12 s after 20 s
  of 1 ms) and it interpolates their inputs there.

Each row: the FMU, the largest difference over every output and step (the output where it
is), that difference relative to the output's largest magnitude, the points differing, and
("as it steps") the points differing from the same FMU stepped alone in the package
(`cosim.master.standalone.StandaloneFmu`) at the tool's times and step sizes with the
tool's inputs: 0 says the tool's stepping is the whole difference.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import re
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import header

#: One Jacobi co-simulation a scenario: together they hold every FMU of the default set
#: (test2: road, PWM, plant, observer; rig_bumps: the sensor chain; loop_rough: the
#: controller; car_bumps_left: the full-vehicle plant and observer). The first instance of
#: each FMU is the one run alone.
SYSTEMS = ("test2", "rig_bumps", "loop_rough", "car_bumps_left")
#: fmuCheck's summary lines, in its log (-e).
CHECKER_SUMMARY = re.compile(r"(\d+) warning\(s\) and error\(s\)|(\d+) (Warning|Error)\(s\)")


@dataclasses.dataclass(frozen=True)
class Case:
    """One FMU alone: the instance of a system it is, its inputs' sources ({input: column}),
    its outputs (FMI 2.0 names) and the master's run of it (the structured result)."""

    system: str
    comp: Any
    sources: Mapping[str, str]
    outputs: tuple[str, ...]
    ours: np.ndarray
    step: float
    stop: float


def jacobi_system(name: str, fmus: dict[str, Path]) -> Any:
    """Scenario ``name``'s co-simulation wired for Jacobi (the observers hold their samples):
    a four-corner one with its designs, a sampled or closed-loop one its physics, the others
    with the observer (as `cosim export-ssp` writes them)."""
    from cosim.experiments import experiment as ex
    from cosim.experiments.scenario import load_scenario
    from cosim.fullcar.scenario import is_car_scenario, load_car_scenario

    if is_car_scenario(name):
        from cosim.fullcar.experiment import car_designs, car_system, scenario_car_design

        car = load_car_scenario(name)
        return car_system(car, car_designs(car), fmus, algorithm="jacobi",
                          car_design=scenario_car_design(car))
    sc = load_scenario(name)
    if sc.sampled or sc.controller is not None:
        return ex.physics_system(sc, fmus)
    return ex.scenario_system(sc, ex.scenario_design(sc), fmus, algorithm="jacobi")


def scalars(fmu: Path, causality: str) -> tuple[str, ...]:
    """The FMI 2.0 names of an FMU's variables of ``causality``: an FMI 3.0 array's elements
    (`cosim.master.fmi_versions.array_elements`) in its place."""
    md, elements = fmu_layout(fmu)
    by_array: dict[str, list[str]] = {}
    for element, (array, _) in elements.items():
        by_array.setdefault(array.name, []).append(element)
    return tuple(n for v in md.modelVariables if v.causality == causality
                 for n in by_array.get(v.name, [v.name]))


def cases(names: Iterable[str], fmus: dict[str, Path]) -> list[Case]:
    """The first instance of each FMU in the systems ``names``, with the master's Jacobi run
    of its system (every output of every instance recorded)."""
    from cosim.master import CoSimulation

    out: list[Case] = []
    for name in names:
        system = jacobi_system(name, fmus)
        outputs = {c.name: scalars(c.path, "output") for c in system.components}
        record = tuple(f"{c}.{v}" for c, vs in outputs.items() for v in vs)
        with CoSimulation(dataclasses.replace(system, record=record), "jacobi") as cosim:
            ours = cosim.run(progress=False).data
        for comp in system.components:
            if any(c.comp.path == comp.path for c in out):
                continue
            sources = {w.dst_var: f"{w.src}.{w.src_var}" for w in system.connections
                       if w.dst == comp.name}
            out.append(Case(name, comp, sources, outputs[comp.name], ours, system.step,
                            system.stop))
    return out


@functools.cache
def fmu_layout(fmu: Path) -> tuple[Any, dict[str, tuple[Any, int]]]:
    """An FMU's model description and its arrays' elements ({element: (array, index)}),
    read once per FMU."""
    from fmpy import read_model_description

    from cosim.master.fmi_versions import array_elements

    md = read_model_description(str(fmu), validate=False)
    return md, array_elements(md, fmu)


def write_inputs(case: Case, path: Path) -> None:
    """The input file both tools read: time, then one column an input variable (an FMI 3.0
    array's values separated by spaces, an element not wired at its start), every step."""
    from cosim.master.fmi_versions import array_start

    elements = fmu_layout(case.comp.path)[1]
    columns: dict[str, list[np.ndarray]] = {}
    for name, col in case.sources.items():
        if name not in elements:
            columns[name] = [case.ours[col]]
            continue
        array, k = elements[name]
        if array.name not in columns:
            columns[array.name] = [np.full(len(case.ours), x) for x in array_start(array)]
        columns[array.name][k] = case.ours[col]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *columns])
        for k, t in enumerate(case.ours["time"]):
            w.writerow([repr(float(t)), *(" ".join(repr(float(a[k])) for a in arrays)
                                          for arrays in columns.values())])


def start_values(case: Case) -> list[str]:
    """fmusim's ``--start-value NAME VALUE`` arguments of the instance's parameters (an FMI
    3.0 array set whole, `cosim.master.fmi_versions.parameter_sets`)."""
    from cosim.master.fmi_versions import parameter_sets

    md, elements = fmu_layout(case.comp.path)
    variables = {v.name: v for v in md.modelVariables}
    args: list[str] = []
    for v, values, _ in parameter_sets(variables, elements, case.comp.parameters,
                                       lambda v, x, n: x):
        args += ["--start-value", v.name, " ".join(_literal(v.type, x) for x in values)]
    return args


def _literal(kind: str, value: Any) -> str:
    """``value`` as fmusim parses a value of FMI type ``kind``."""
    if kind == "Boolean":
        return "true" if value else "false"
    if kind.startswith("Int") or kind == "Integer":
        return str(int(value))
    return repr(float(value))


def run_fmusim(tool: Path, case: Case, inputs: Path, work: Path) -> np.ndarray:
    """fmusim's run of the case's FMU on ``inputs``, the instance's parameters as start
    values: its outputs by FMI 2.0 name."""
    elements = fmu_layout(case.comp.path)[1]
    out = work / f"fmusim-{case.comp.name}.csv"
    names = sorted({elements[n][0].name if n in elements else n for n in case.outputs})
    cmd = [str(tool), "--interface-type", "cs", "--stop-time", repr(case.stop),
           "--output-interval", repr(case.step), "--output-file", str(out),
           *(a for n in names for a in ("--output-variable", n)),
           *(["--input-file", str(inputs)] if case.sources else []),
           *start_values(case), str(case.comp.path)]
    _run(cmd, work)
    return _read_csv(out, elements)


def run_checker(tool: Path, case: Case, inputs: Path, work: Path) -> tuple[np.ndarray, str]:
    """fmuCheck's run of the case's FMU on ``inputs`` at its default start values, and its
    summary (its own and the FMU's warnings and errors)."""
    out, log = work / f"check-{case.comp.name}.csv", work / f"check-{case.comp.name}.log"
    cmd = [str(tool), "-h", repr(case.step), "-s", repr(case.stop), "-n", "0", "-l", "3",
           "-o", str(out), "-e", str(log), "-t", str(work),
           *(["-i", str(inputs)] if case.sources else []), str(case.comp.path)]
    _run(cmd, work)
    counts = [int(a or b) for a, b, _ in CHECKER_SUMMARY.findall(log.read_text())]
    summary = "FMU {} warnings+errors, checker {} warnings, {} errors".format(*counts)
    return _read_csv(out, {}), summary


def reference_defaults(case: Case, inputs: Path) -> np.ndarray:
    """fmpy's `simulate_fmu` of the case's FMU at its default start values on ``inputs``,
    stepped as fmusim steps (t = k h, the inputs applied at each step's start)."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv

    signal = read_csv(str(inputs)) if case.sources else None
    return simulate_fmu(str(case.comp.path), stop_time=case.stop, step_size=case.step,
                        output_interval=case.step, input=signal, output=list(case.outputs),
                        fmi_type="CoSimulation")


def stepped(case: Case, times: np.ndarray, steps: np.ndarray, inputs: np.ndarray,
            params: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The case's FMU (FMI 2.0) alone in the package (`cosim.master.standalone`), ``params``
    set, stepped fmi2DoStep(times[k], steps[k]) with row k of ``inputs`` (a column an input
    of the case) set before it and row 0 in initialization: its outputs at times[0] and
    after each step."""
    from cosim.errors import FmuError
    from cosim.master.standalone import StandaloneFmu
    from cosim.master.system import fmi_integer

    host = StandaloneFmu(case.comp.path, "alone", role=case.comp.name, error=FmuError)
    try:
        b = host.binding
        ins = [host.vars[n].valueReference for n in case.sources]
        outs = [host.vars[n].valueReference for n in case.outputs]
        b.setup(float(times[0]), None)
        for v, values, _ in b.parameter_sets(
                params, lambda kind, x, n: fmi_integer(x, n) if kind == "integer" else x):
            getattr(b, f"set_{b.KINDS[v.type]}")([v.valueReference], values)
        b.enter_init()
        if ins:
            b.set_real(ins, list(inputs[0]))
        b.fmu.exitInitializationMode()
        host.started = True
        rows = [b.get_real(outs)]
        for k, (t, h) in enumerate(zip(times, steps, strict=False)):
            if ins:
                b.set_real(ins, list(inputs[k]))
            b.do_step(float(t), float(h))
            rows.append(b.get_real(outs))
    finally:
        host.close()
    return dict(zip(case.outputs, np.array(rows).T, strict=True))


def as_fmusim(case: Case) -> dict[str, np.ndarray]:
    """The case's FMU stepped as fmusim steps: at t_k = k h, each step the difference of two
    such points (t_k+1 - t_k, a few ulp off h), each input its row's value."""
    n = round(case.stop / case.step)
    times = 0.0 + np.arange(n + 1) * case.step
    inputs = np.column_stack([case.ours[c] for c in case.sources.values()] or [np.zeros(n + 1)])
    return stepped(case, times[:-1], np.diff(times), inputs, case.comp.parameters)


def as_checker(case: Case) -> dict[str, np.ndarray]:
    """The case's FMU at its default start values stepped as fmuCheck steps: its time summed
    (t += h, the last step cut to end at the stop), each step of h, the inputs interpolated
    at its time as FMIL does (v1 (1 - l) + v2 l)."""
    times, steps, t = [0.0], [], 0.0
    while t < case.stop:  # its fmi2_cs_sim.c: a step ending within 1e-3 h of the stop ends there
        h = case.step if t + case.step <= case.stop - 1e-3 * case.step else case.stop - t
        t = t + h if h == case.step else case.stop
        times.append(t)
        steps.append(h)
    grid = case.ours["time"]
    at = np.asarray(times[:-1])
    i2 = np.clip(np.searchsorted(grid, at), 1, len(grid) - 1)
    lam = np.clip((at - grid[i2 - 1]) / (grid[i2] - grid[i2 - 1]), 0.0, 1.0)[:, None]
    cols = np.column_stack([case.ours[c] for c in case.sources.values()] or [np.zeros(len(grid))])
    inputs = cols[i2 - 1] * (1.0 - lam) + cols[i2] * lam
    return stepped(case, at, np.asarray(steps), inputs, {})


def _run(cmd: list[str], work: Path) -> None:
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=work)
    if done.returncode:
        raise RuntimeError(f"{Path(cmd[0]).name} failed ({done.returncode}): "
                           f"{(done.stderr or done.stdout).strip()[-400:]}")


def _read_csv(path: Path, elements: Mapping[str, tuple[Any, int]]) -> np.ndarray:
    """A tool's CSV (quoted names; an FMI 3.0 array's values in one cell) as a structured
    array of FMI 2.0 names."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], rows[1:]
    split = [[cell.split() for cell in row] for row in body]
    names: list[str] = []
    for j, name in enumerate(head):
        n = len(split[0][j]) if split else 1
        names += [name] if n == 1 else _element_names(name, n, elements)
    values = np.array([[float(x) for cells in row for x in cells] for row in split])
    return np.rec.fromarrays(values.T, names=names) if len(values) else np.array([])


def _element_names(array: str, n: int, elements: Mapping[str, tuple[Any, int]]) -> list[str]:
    by_index = {k: e for e, (a, k) in elements.items() if a.name == array}
    return [by_index.get(k, f"{array}[{k}]") for k in range(n)]


def compare(case: Case, theirs: np.ndarray, ours: Mapping[str, np.ndarray], digits: int,
            prefix: str = "") -> tuple[str, float, float, int, int]:
    """The largest difference over the case's outputs and steps, the output where it is, that
    difference relative to the output's largest magnitude, the points differing and the
    points compared: ours printed to ``digits`` significant digits as the tool prints them
    (0: as they are), named ``prefix`` + the output."""
    n = min(len(theirs), len(ours[prefix + case.outputs[0]]))
    worst, where, rel, differ = 0.0, "-", 0.0, 0
    for name in case.outputs:
        a, b = np.asarray(theirs[name][:n], float), np.asarray(ours[prefix + name][:n], float)
        printed = np.array([float(f"{x:.{digits}g}") for x in b]) if digits else b
        differ += int(np.sum(a != printed))
        gap = float(np.max(np.abs(a - printed))) if n else 0.0
        if gap > worst or where == "-":
            worst, where = gap, name
            rel = gap / (float(np.max(np.abs(b))) or 1.0)
    return where, worst, rel, differ, n * len(case.outputs)


def row(case: Case, against: tuple[str, float, float, int, int], alike: int | None) -> str:
    """A table row: the FMU, its system, the comparison ``against`` the package's run, and
    the points differing from the FMU stepped as the tool steps (``alike``; None: not run)."""
    where, worst, rel, differ, total = against
    return (f"{case.comp.path.stem:<22} {case.system:<15} {where:<16} {worst:>10.3g} "
            f"{rel:>10.3g} {differ:>8}/{total:<8} {'-' if alike is None else alike:>11}")


TABLE = (f"{'FMU':<22} {'system':<15} {'worst output':<16} {'max |d|':>10} {'relative':>10} "
         f"{'points differing':>17} {'as it steps':>11}")


def fmusim_rows(tool: Path, fmi: int, work: Path) -> None:
    """fmusim against the master, each FMU of the FMI ``fmi``.0 set."""
    from cosim.experiments.experiment import ensure_fmus

    version = subprocess.run([str(tool), "--version"], capture_output=True, text=True)
    print(f"\n## {version.stdout.strip()}, FMI {fmi}.0 set, against cosim's Jacobi run "
          "(differing: beyond its 16 printed digits; as it steps: from the FMU stepped "
          f"alone as fmusim steps{', FMI 2.0 only' if fmi != 2 else ''})\n{TABLE}")
    for case in cases(SYSTEMS, ensure_fmus(fmi=fmi)):
        inputs = work / f"in-{case.comp.name}.csv"
        write_inputs(case, inputs)
        theirs = run_fmusim(tool, case, inputs, work)
        alike = compare(case, theirs, as_fmusim(case), 16)[3] if fmi == 2 else None
        print(row(case, compare(case, theirs, case.ours, 16, f"{case.comp.name}."), alike),
              flush=True)


def checker_rows(tool: Path, work: Path) -> None:
    """fmuCheck against fmpy at the default start values, each FMU of the FMI 2.0 set."""
    from cosim.experiments.experiment import ensure_fmus

    print("\n## fmuCheck, FMI 2.0 set, default start values, against fmpy simulate_fmu on "
          "the same inputs (as it steps: from the FMU stepped alone as fmuCheck steps; "
          f"drift: its time's largest distance from k h, s)\n{TABLE} {'drift':>9}  summary")
    for case in cases(SYSTEMS, ensure_fmus(fmi=2)):
        inputs = work / f"in-{case.comp.name}.csv"
        write_inputs(case, inputs)
        theirs, summary = run_checker(tool, case, inputs, work)
        n = min(len(theirs), len(case.ours))
        drift = float(np.max(np.abs(theirs["time"][:n] - case.ours["time"][:n])))
        against = compare(case, theirs, reference_defaults(case, inputs), 0)
        alike = compare(case, theirs, as_checker(case), 0)[3]
        print(f"{row(case, against, alike)} {drift:>9.2g}  {summary}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmusim", type=Path, help="Reference FMUs' fmusim (v0.0.39)")
    ap.add_argument("--fmu-check", type=Path, help="the checker's fmuCheck.linux64")
    ap.add_argument("--fmi", default="2,3", help="fmusim's FMU sets (default: both)")
    args = ap.parse_args()
    problem = _missing({"--fmusim": args.fmusim, "--fmu-check": args.fmu_check})
    if problem:
        print(f"other_masters.py: {problem}", file=sys.stderr)
        return 2
    print(header("fmusim and the FMU Compliance Checker against cosim's master"))
    try:
        with tempfile.TemporaryDirectory(prefix="cosim-others-") as tmp:
            for fmi in (int(x) for x in args.fmi.split(",")) if args.fmusim else ():
                fmusim_rows(args.fmusim.resolve(), fmi, Path(tmp))
            if args.fmu_check:
                checker_rows(args.fmu_check.resolve(), Path(tmp))
    except RuntimeError as exc:  # a tool that failed (_run), in one line
        print(f"other_masters.py: {exc}", file=sys.stderr)
        return 1
    return 0


def _missing(tools: Mapping[str, Path | None]) -> str:
    """Why the tools given cannot run, in one line ("" when they can)."""
    if not any(tools.values()):
        return ("give --fmusim PATH, --fmu-check PATH or both (docs/master.md: what they "
                "are built from)")
    for flag, path in tools.items():
        if path is not None and not path.is_file():
            return f"{flag}: {path} not found (docs/master.md: what it is built from)"
    return ""


if __name__ == "__main__":
    raise SystemExit(main())
