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
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.data import robustness_dir
from cosim.data.tomlfile import read_toml
from cosim.errors import CosimUserError
from cosim.estimators import KINDS, NoiseSettings
from cosim.vehicle.design_settings import FIELDS

#: The duty variants every suite has: "fixed", the scenario's own (fixed) duty; "scenario",
#: whatever the scenario file says. The suite's [pwm.<name>] tables add the others.
PWM_VARIANTS = ("fixed", "scenario")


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
    """Load and validate a suite spec (default: the shipped one)."""
    path = suite_path(name_or_path)
    raw = read_toml(path, "robustness suite", SuiteError)
    return _Reader(path, raw).suite()


class _Reader:
    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        self.path, self.raw = path, raw
        self.known(raw, "", {"suite", "pwm", "case", "ablation", "estimator"})

    def fail(self, where: str, expected: str, got: Any = ...) -> None:
        tail = "" if got is ... else f", got {got!r}"
        raise SuiteError(f"{self.path}: field {where}: expected {expected}{tail}")

    def known(self, sec: dict[str, Any], where: str, allowed: set[str]) -> None:
        for key in sec:
            if key not in allowed:
                self.fail(f"{where}{key}", f"one of {sorted(allowed)}")

    def table(self, sec: Any, where: str) -> dict[str, Any]:
        if not isinstance(sec, dict):
            self.fail(where, "a table", sec)
        return sec

    def number(self, sec: dict[str, Any], where: str, key: str, default: Any = ...) -> float:
        v = sec.get(key, default)
        if v is ...:
            self.fail(f"{where}.{key}", "a value (field is missing)")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or v <= 0:
            self.fail(f"{where}.{key}", "a finite number > 0", v)
        return float(v)

    def text(self, sec: dict[str, Any], where: str, key: str) -> str:
        v = sec.get(key)
        if not isinstance(v, str) or not v.strip():
            self.fail(f"{where}.{key}", "a non-empty string", v)
        return v

    def pwm_overrides(self) -> dict[str, tuple[str, dict[str, Any]]]:
        """{variant: (its name in case names, its scenario overrides)}."""
        sec = self.table(self.raw.get("pwm", {}), "pwm")
        out: dict[str, tuple[str, dict[str, Any]]] = {"fixed": ("fixed PWM", {}),
                                                      "scenario": ("scenario PWM", {})}
        for variant, table in sec.items():
            where = f"pwm.{variant}"
            table = dict(self.table(table, where))
            name = table.pop("name", f"{variant} PWM")
            if not isinstance(name, str) or not name.strip():
                self.fail(f"{where}.name", "a non-empty string", name)
            if "controller" in table:
                self.known(table, where + ".", {"controller"})
                ctrl = self.table(table["controller"], f"{where}.controller")
                out[variant] = (name, {"controller": {**ctrl, "force": "true"}})
            else:
                out[variant] = (name, {"pwm": {"mode": "random", **table}})
        return out

    def case(self, sec: dict[str, Any], where: str, pwm: str, ts: float,
             label: str = "", overrides: dict[str, Any] | None = None) -> Case:
        scenario = self.text(sec, where, "scenario")
        variants = self.pwm_overrides()
        if pwm not in variants:
            self.fail(f"{where}.pwm", f"one of {list(variants)}", pwm)
        pname, pov = variants[pwm]
        extra = dict(overrides or {})
        name = f"{scenario.removeprefix('rig_')}, {pname}, {1e3 * ts:g} ms"
        return Case(name=name + (f", {label}" if label else ""), scenario=scenario,
                    overrides={**pov, **extra, "scenario.sample_time": ts})

    def tuning_case(self, sec: Any, where: str) -> Case:
        sec = self.table(sec, where)
        self.known(sec, where + ".", {"scenario", "pwm", "sample_time"})
        return self.case(sec, where, sec.get("pwm", "scenario"),
                         self.number(sec, where, "sample_time"))

    def cases(self) -> tuple[Case, ...]:
        out = []
        for i, sec in enumerate(self.raw.get("case", [])):
            where = f"case[{i}]"
            sec = self.table(sec, where)
            self.known(sec, where + ".", {"scenario", "pwm", "sample_time", "label",
                                          "overrides"})
            pwms = sec.get("pwm", ["fixed"])
            times = sec.get("sample_time", [0.005])
            if not isinstance(pwms, list) or not isinstance(times, list):
                self.fail(where, "pwm and sample_time as lists")
            label = sec.get("label", "")
            if not isinstance(label, str):
                self.fail(f"{where}.label", "a string", label)
            overrides = self.table(sec.get("overrides", {}), f"{where}.overrides")
            for pwm, ts in itertools.product(pwms, times):
                out.append(self.case(sec, where, pwm, self.number({"t": ts}, where, "t"),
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
        for i, sec in enumerate(self.raw.get("ablation", [])):
            where = f"ablation[{i}]"
            sec = self.table(sec, where)
            self.known(sec, where + ".", {"scenario", "pwm", "sample_time", "remove"})
            base = self.case(sec, where, sec.get("pwm", "fixed"),
                             self.number(sec, where, "sample_time", 0.005))
            remove = self.table(sec.get("remove"), where + ".remove")
            for effect, overrides in remove.items():
                overrides = self.table(overrides, f"{where}.remove.{effect}")
                out.append(Case(name=f"{base.name} without {effect}", scenario=base.scenario,
                                overrides={**base.overrides, **overrides}, base=base.name,
                                removed=effect))
        return tuple(out)

    def estimators(self) -> tuple[EstimatorSpec, ...]:
        out = []
        for i, sec in enumerate(self.raw.get("estimator", [])):
            where = f"estimator[{i}]"
            sec = self.table(sec, where)
            self.known(sec, where + ".", {"name", "label", "kind", "settings", "road",
                                          "model_error", "baseline", "input_hold"})
            kind = sec.get("kind")
            if kind not in KINDS:
                self.fail(f"{where}.kind", f"one of {list(KINDS)}", kind)
            settings = self.table(sec.get("settings", {}), f"{where}.settings")
            for key in settings:
                if key not in FIELDS:
                    self.fail(f"{where}.settings.{key}", f"a design setting {sorted(FIELDS)}")
            noise = None
            if not KINDS[kind].designed:
                noise = NoiseSettings(road=self.number(sec, where, "road"),
                                      model_error=self.number(sec, where, "model_error"))
            baseline = sec.get("baseline", False)
            if not isinstance(baseline, bool):
                self.fail(f"{where}.baseline", "true or false", baseline)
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
        sec = self.table(self.raw.get("suite"), "suite")
        self.known(sec, "suite.", {"description", "target_esr", "stretch_esr", "default",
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
        if not isinstance(figures, list) or any(f not in {c.name for c in cases}
                                                for f in figures):
            self.fail("suite.figure_cases", f"names of cases {[c.name for c in cases]}",
                      figures)
        return Suite(
            path=self.path, description=self.text(sec, "suite", "description"),
            target_esr=self.number(sec, "suite", "target_esr"),
            stretch_esr=self.number(sec, "suite", "stretch_esr"), default=default,
            tuning_cases=tuple(self.tuning_case(t, f"suite.tuning_cases[{i}]")
                               for i, t in enumerate(tuning)),
            cases=cases, ablations=self.ablations(), estimators=estimators,
            figure_cases=tuple(figures), duty_bins=tuple(float(b) for b in bins))
