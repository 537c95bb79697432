"""The robustness suite's spec (``robustness/suite.toml``): cases, ablations, estimators.

A case is a rig-like scenario with a duty variant and a sample time (and optionally more
scenario overrides, named by a label); an ablation is a base case with one effect removed (a
set of scenario overrides by dotted name). The duty variants are "fixed" (the scenario's
own), "scenario" (whatever the file says) and the suite's ``[pwm.<name>]`` tables: a PWM
signal (the scenario's [pwm] fields) or a closed-loop duty (``controller = {...}``: the
scenario's [controller] on the plant's true force). Estimators are designs
of the package (settings over each scenario's ``[design]``), or a Kalman baseline with frozen
noise settings. Every field is checked; an error names the file and the field.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.data import robustness_dir
from cosim.data.fields import FieldReader
from cosim.data.tomlfile import read_toml
from cosim.design.settings import FIELDS, settings_from
from cosim.errors import CosimUserError
from cosim.estimators import KINDS, NoiseSettings
from cosim.experiments.scenario import ScenarioError, load_scenario

#: The duty variants every suite has: "fixed", the scenario's own (fixed) duty; "scenario",
#: whatever the scenario file says. The suite's [pwm.<name>] tables add the others.
PWM_VARIANTS = ("fixed", "scenario")
_TABLE = "a table"  # the suite's error for a value that is no table (it shows the value)


class SuiteError(CosimUserError, ValueError):
    """The suite spec is invalid; the message names the file and the field."""


@dataclass(frozen=True)
class Case:
    """One row of the suite: a scenario with overrides."""

    name: str  # e.g. "rig_rough, random PWM, 5 ms"
    scenario: str
    overrides: dict[str, Any] = field(default_factory=dict)
    base: str = ""  # for an ablation: the name of the case it changes
    removed: str = ""  # for an ablation: the effect removed


@dataclass(frozen=True)
class EstimatorSpec:
    """One column of the suite: a design of the package or a Kalman baseline."""

    name: str
    label: str
    kind: str  # a key of cosim.estimators.KINDS: "design", "kalman" or "ekf"
    settings: dict[str, Any] = field(default_factory=dict)  # design: over the scenario's
    noise: NoiseSettings | None = None  # kalman, ekf: the frozen noise settings
    baseline: bool = False  # one of the baselines the default design must beat
    input_hold: int = 1  # design: the FMU's input_hold (1: interpolate, 0: hold the sample)

    @property
    def designed(self) -> bool:
        """True for the observer FMU with a design (its kind has no filter class)."""
        return KINDS[self.kind].designed


@dataclass(frozen=True)
class Suite:
    path: Path
    description: str
    target_esr: float  # the ESR every case should reach with the default design
    stretch_esr: float
    default: str  # name of the default design's estimator
    tuning_cases: tuple[Case, ...]
    cases: tuple[Case, ...]
    ablations: tuple[Case, ...]
    estimators: tuple[EstimatorSpec, ...]
    figure_cases: tuple[str, ...]
    duty_bins: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)  # the per-duty table's

    def estimator(self, name: str) -> EstimatorSpec:
        return next(e for e in self.estimators if e.name == name)

    @property
    def baselines(self) -> tuple[EstimatorSpec, ...]:
        return tuple(e for e in self.estimators if e.baseline)


def replace_estimators(suite: Suite, names: list[str]) -> Suite:
    """The suite with only the estimators ``names`` (in that order)."""
    from dataclasses import replace

    return replace(suite, estimators=tuple(suite.estimator(n) for n in names))


def suite_path(name_or_path: str | Path | None) -> Path:
    """A shipped suite by name (``suite``) or any path to a suite TOML file."""
    if name_or_path is None:
        return robustness_dir() / "suite.toml"
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return robustness_dir() / f"{name_or_path}.toml"


def load_suite(name_or_path: str | Path | None = None) -> Suite:
    """Load and validate a suite spec (default: the shipped one).

    Every case, ablation and tuning case is loaded as the scenario it runs (its overrides
    and [pwm.<name>] fields applied), so a bad value fails here, naming the case, not when
    that case's turn comes in a long run (about 0.1 s for the shipped suite's 83)."""
    path = suite_path(name_or_path)
    raw = read_toml(path, "robustness suite", SuiteError)
    suite = _Reader(path, raw).suite()
    for case in suite.tuning_cases + suite.cases + suite.ablations:
        try:
            load_scenario(case.scenario, case.overrides)
        except ScenarioError as exc:
            raise SuiteError(f"{path}: case {case.name!r} (its scenario with this suite's "
                             f"duty and overrides): {exc}") from None
    return suite


class _Reader(FieldReader):
    """Reads the suite table by table; every error names the file and the field."""

    path: Path

    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        super().__init__(path, raw, SuiteError)
        self.known(raw, "", {"suite", "pwm", "case", "ablation", "estimator"})

    def known(self, sec: dict[str, Any], where: str, allowed: set[str]) -> None:
        """Every key of ``sec`` one of ``allowed`` (the suite's wording of the error)."""
        self.unknown(sec, where, allowed, what="one of")

    def entries(self, name: str, allowed: set[str]) -> Iterator[tuple[str, dict[str, Any]]]:
        """(``name[i]``, its table) of every [[name]] entry, its keys checked as it comes."""
        entries = self.listed(self.raw.get(name, []), name, f"a list of [[{name}]] tables")
        for i, sec in enumerate(entries):
            where = f"{name}[{i}]"
            sec = self.table(sec, where, _TABLE)
            self.known(sec, where, allowed)
            yield where, sec

    def pwm_overrides(self) -> dict[str, tuple[str, dict[str, Any]]]:
        """{variant: (its name in case names, its scenario overrides)}."""
        sec = self.table(self.raw.get("pwm", {}), "pwm", _TABLE)
        out: dict[str, tuple[str, dict[str, Any]]] = {"fixed": ("fixed PWM", {}),
                                                      "scenario": ("scenario PWM", {})}
        for variant, table in sec.items():
            where = f"pwm.{variant}"
            table = dict(self.table(table, where, _TABLE))
            name = self.text(table, where, "name", f"{variant} PWM", pop=True)
            if "controller" in table:
                self.known(table, where, {"controller"})
                ctrl = self.table(table["controller"], f"{where}.controller", _TABLE)
                out[variant] = (name, {"controller": {**ctrl, "force": "true"}})
            else:
                out[variant] = (name, {"pwm": {"mode": "random", **table}})
        return out

    def case(self, sec: dict[str, Any], where: str, pwm: str, ts: float,
             label: str = "", overrides: dict[str, Any] | None = None) -> Case:
        scenario = self.text(sec, where, "scenario")
        variants = self.pwm_overrides()
        pname, pov = variants[self.choice({"pwm": pwm}, where, "pwm", variants)]
        extra = dict(overrides or {})
        name = f"{scenario.removeprefix('rig_')}, {pname}, {1e3 * ts:g} ms"
        return Case(name=name + (f", {label}" if label else ""), scenario=scenario,
                    overrides={**pov, **extra, "scenario.sample_time": ts})

    def tuning_case(self, sec: Any, where: str) -> Case:
        sec = self.table(sec, where, _TABLE)
        self.known(sec, where, {"scenario", "pwm", "sample_time"})
        return self.case(sec, where, sec.get("pwm", "scenario"),
                         self.positive(sec, where, "sample_time"))

    def cases(self) -> tuple[Case, ...]:
        out = []
        for where, sec in self.entries("case", {"scenario", "pwm", "sample_time", "label",
                                                 "overrides"}):
            pwms = sec.get("pwm", ["fixed"])
            times = sec.get("sample_time", [0.005])
            if not isinstance(pwms, list) or not isinstance(times, list):
                self.fail(where, "pwm and sample_time as lists")
            label = self.text(sec, where, "label", "", empty=True)
            overrides = self.table(sec.get("overrides", {}), f"{where}.overrides", _TABLE)
            for pwm, ts in itertools.product(pwms, times):
                out.append(self.case(sec, where, pwm, self.positive({"t": ts}, where, "t"),
                                     label, overrides))
        if not out:
            self.fail("case", "at least one [[case]]")
        names = [c.name for c in out]
        if len(set(names)) != len(names):
            self.fail("case", "cases of distinct names (give a label)",
                      sorted({n for n in names if names.count(n) > 1}))
        return tuple(out)

    def ablations(self) -> tuple[Case, ...]:
        out = []
        for where, sec in self.entries("ablation", {"scenario", "pwm", "sample_time", "remove"}):
            base = self.case(sec, where, sec.get("pwm", "fixed"),
                             self.positive(sec, where, "sample_time", 0.005))
            remove = self.table(sec.get("remove"), where + ".remove", _TABLE)
            for effect, overrides in remove.items():
                overrides = self.table(overrides, f"{where}.remove.{effect}", _TABLE)
                out.append(Case(name=f"{base.name} without {effect}", scenario=base.scenario,
                                overrides={**base.overrides, **overrides}, base=base.name,
                                removed=effect))
        return tuple(out)

    def estimators(self) -> tuple[EstimatorSpec, ...]:
        out = []
        for where, sec in self.entries("estimator", {"name", "label", "kind", "settings", "road",
                                                      "model_error", "baseline", "input_hold"}):
            kind = self.choice(sec, where, "kind", KINDS, default=None)
            settings = self.table(sec.get("settings", {}), f"{where}.settings", _TABLE)
            self.unknown(settings, f"{where}.settings", FIELDS, what="a design setting")
            settings_from(dict(settings), fail=lambda name, expected, got, w=where:
                          self.fail(f"{w}.settings.{name}", expected, got))
            noise = None
            if not KINDS[kind].designed:
                noise = NoiseSettings(road=self.positive(sec, where, "road"),
                                      model_error=self.positive(sec, where, "model_error"))
            baseline = self.boolean(sec, where, "baseline", False)
            hold = sec.get("input_hold", 1)
            if hold not in (0, 1) or isinstance(hold, bool):
                self.fail(f"{where}.input_hold", "0 or 1", hold)
            out.append(EstimatorSpec(name=self.text(sec, where, "name"),
                                     label=self.text(sec, where, "label"), kind=kind,
                                     settings=dict(settings), noise=noise, baseline=baseline,
                                     input_hold=hold))
        names = [e.name for e in out]
        if len(set(names)) != len(names):
            self.fail("estimator", "unique names", names)
        return tuple(out)

    def suite(self) -> Suite:
        sec = self.table(self.raw.get("suite"), "suite", _TABLE)
        self.known(sec, "suite", {"description", "target_esr", "stretch_esr", "default",
                                   "tuning_cases", "figure_cases", "duty_bins"})
        bins = sec.get("duty_bins", [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
        if (not isinstance(bins, list) or len(bins) < 2
                or any(isinstance(b, bool) or not isinstance(b, int | float) for b in bins)
                or bins[0] != 0.0 or bins[-1] != 1.0
                or any(b <= a for a, b in itertools.pairwise(bins))):
            self.fail("suite.duty_bins", "increasing duties from 0 to 1", bins)
        estimators = self.estimators()
        default = self.text(sec, "suite", "default")
        if default not in {e.name for e in estimators}:
            self.fail("suite.default", f"one of the estimators {[e.name for e in estimators]}",
                      default)
        tuning = sec.get("tuning_cases")
        if not isinstance(tuning, list) or not tuning:
            self.fail("suite.tuning_cases", "a list of cases {scenario, pwm, sample_time}",
                      tuning)
        cases = self.cases()
        figures = sec.get("figure_cases", [])
        names = [c.name for c in cases]  # a list: a figure case may be unhashable
        if not isinstance(figures, list) or any(f not in names for f in figures):
            self.fail("suite.figure_cases", f"names of cases {[c.name for c in cases]}",
                      figures)
        return Suite(
            path=self.path, description=self.text(sec, "suite", "description"),
            target_esr=self.positive(sec, "suite", "target_esr"),
            stretch_esr=self.positive(sec, "suite", "stretch_esr"), default=default,
            tuning_cases=tuple(self.tuning_case(t, f"suite.tuning_cases[{i}]")
                               for i, t in enumerate(tuning)),
            cases=cases, ablations=self.ablations(), estimators=estimators,
            figure_cases=tuple(figures), duty_bins=tuple(float(b) for b in bins))
