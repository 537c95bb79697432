"""Sweep specifications: base scenarios, parameters to vary, and the expansion into rows.

A spec is a TOML file::

    [sweep]
    description = "plant tau against an observer designed for 50 ms"
    scenarios = ["test2", "test4"]      # shipped names, or scenario files (relative to the spec)
    duration = 5.0                      # optional, s: replaces every base scenario's duration
    algorithm = "gauss-seidel"          # optional: or "jacobi"

    [set]                               # optional: fixed values for every row (not columns)
    "design.radius" = 300.0

    [grid]                              # Cartesian product, in declaration order
    "plant.tau" = [0.03, 0.05, 0.08]                      # explicit values
    "design.alpha" = { start = 1, stop = 50, num = 8, log = true }   # linspace / geomspace

    [random]                            # `samples` seeded draws at every grid point
    samples = 4
    seed = 2026
    "plant.noise_seed" = { integers = [0, 1000000] }      # low inclusive, high exclusive
    "plant.m_s" = { normal = [4.5, 0.2] }                 # also uniform, loguniform

A parameter is ``group.name``:

- ``plant.X``: a QoVPlant parameter of the base scenario. Table 1 names (``tau``, ``m_s``,
  ``c_0``, ``f_c`` ...) move the plant only; the observer keeps its nominal model. Also
  ``noise_seed``, ``noise_std_s``, ``noise_std_us``, ``n_substeps``, ``x0_*``.
- ``road.X`` / ``pwm.X``: a field of the base scenario's road profile or PWM signal
  (``road.iso_seed``, ``road.iso_class`` as a letter, ``pwm.seed``, ``pwm.duty`` ...).
- ``observer.X``: the observer's initial state ``xhat0_*``.
- ``design.X``: any design setting of ``cosim design`` (``alpha``, ``time``, ``method``,
  ``model_error_weight``, ``bias_states``, ...).
- ``model.X``: a Table 1 value of the *nominal* model: the observer's design and its model,
  and the plant, move together.

Rows are expanded scenario by scenario, then grid point by grid point, then draw by draw.
Every value of a row is fixed here, in the main process: draw ``k`` of parameter ``p`` comes
from ``numpy.random.default_rng([seed, k, crc32(p)])``, so a row never depends on a worker,
on the order of execution or on the other parameters, and draw ``k`` is the same at every
grid point and in every scenario (common random numbers).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cosim.data import sweep_dir
from cosim.data.fields import FieldReader, is_finite, is_whole
from cosim.data.tomlfile import read_toml
from cosim.errors import CosimUserError
from cosim.experiments.scenario import (
    INT32,
    ISO_CLASSES,
    SEED_MAX,
    Scenario,
    fmu_limits,
    load_scenario,
)
from cosim.vehicle.design_settings import FIELDS, check_value
from cosim.vehicle.params import MODEL_PARAMETERS, PLAUSIBLE

Value = float | int | str
GROUPS = ("plant", "road", "pwm", "observer", "design", "model")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers")
ALGORITHMS = ("gauss-seidel", "jacobi")
_FIXED_FIELDS = {"road": ("profile",), "pwm": ("mode",), "plant": ("noise_dt", "road_input")}
_MAX_ROWS = 1_000_000


class SweepSpecError(CosimUserError, ValueError):
    """A sweep spec is invalid; the message names the file and the field."""


@dataclass(frozen=True)
class Axis:
    """One varied parameter: grid values, or a distribution for the random draws."""

    name: str  # "plant.tau"
    kind: str  # "float", "int", "str" or "bool"
    values: tuple[Value, ...] = ()  # grid values
    dist: tuple[str, float, float] | None = None  # (distribution, a, b) of the random draws


@dataclass(frozen=True)
class Task:
    """One row of a sweep: everything a worker needs, nothing it must look up."""

    row: int
    key: str  # digest of everything that determines the row's result
    scenario_id: str  # digest of the base scenario (files, duration, step)
    scenario: Scenario  # base scenario, duration already applied
    values: Mapping[str, Value]  # set + grid + random values by parameter name
    sample: int  # draw index (0 without random parameters)
    algorithm: str


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec."""

    path: Path
    description: str
    scenarios: tuple[Scenario, ...]
    algorithm: str
    duration: float | None
    fixed: Mapping[str, Value]
    grid: tuple[Axis, ...]
    random: tuple[Axis, ...]
    samples: int
    seed: int

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def axes(self) -> tuple[Axis, ...]:
        return self.grid + self.random

    @property
    def n_rows(self) -> int:
        return len(self.scenarios) * math.prod(len(a.values) for a in self.grid) * self.samples


def spec_path(name_or_path: str | Path) -> Path:
    """A shipped sweep spec by name (``robustness_tau``) or any path to a spec TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return sweep_dir() / f"{name_or_path}.toml"


def shipped_specs() -> list[str]:
    """Names of the shipped sweep specs."""
    return sorted(p.stem for p in sweep_dir().glob("*.toml"))


def load_spec(name_or_path: str | Path) -> SweepSpec:
    """Load and validate a sweep spec, shipped (by name) or any file; raises
    :class:`SweepSpecError` naming the field."""
    path = spec_path(name_or_path)
    raw = read_toml(path, "sweep spec", SweepSpecError,
                    lambda: " (shipped: " + ", ".join(shipped_specs()) + ")")
    spec = _SpecReader(path, raw).spec()
    _check_given(spec)
    return spec


def _check_given(spec: SweepSpec) -> None:
    """A set or grid value beyond its limits (:func:`implausible`) is a bad spec; a random
    draw beyond them fails its row only."""
    given = [*spec.fixed.items(), *((a.name, v) for a in spec.grid for v in a.values)]
    for name, value in given:
        bad = implausible({name: value})
        if bad is not None:
            raise SweepSpecError(f"{spec.path}: field {bad[0]}: {bad[1]}")


#: The FMU (its declaration's limits) that a group's parameters go to.
GROUP_FMUS = {"plant": "qov", "road": "road", "pwm": "pwm", "observer": "observer"}


def implausible(values: Mapping[str, Value]) -> tuple[str, str] | None:
    """(name, why) of the first value beyond the limits a scenario or parameter file would
    hold it to (Table 1's plausibility, the FMUs' declared ranges, the design settings'
    rules), else None: a sweep value is no way around them."""
    for name, v in values.items():
        group, _, p = name.partition(".")
        if group == "design":
            try:
                check_value(p, v, _refuse)
            except ValueError as exc:
                return name, str(exc)
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            continue
        if group in ("model", "plant") and p in PLAUSIBLE:
            lo, hi = PLAUSIBLE[p]
        elif group in GROUP_FMUS:
            lo, hi = fmu_limits(GROUP_FMUS[group]).get(p, (-math.inf, math.inf))
        else:
            continue
        if not lo <= v <= hi:
            return name, f"{v!r} is implausible: outside [{lo:g}, {hi:g}]"
    return None


def _refuse(expected: str, got: Any) -> None:
    raise ValueError(f"expected {expected}, got {got!r}")


def expand(spec: SweepSpec) -> list[Task]:
    """Every row of the sweep, in order: scenario, grid point, draw."""
    tasks: list[Task] = []
    draws = [_draws(spec, k) for k in range(spec.samples)]
    for sc in spec.scenarios:
        ident = scenario_identity(sc)
        sc_id = row_key(ident, {}, spec.algorithm)
        for combo in itertools.product(*(a.values for a in spec.grid)):
            point = dict(zip((a.name for a in spec.grid), combo, strict=True))
            for k in range(spec.samples):
                values = {**spec.fixed, **point, **draws[k]}
                key = row_key(ident, values, spec.algorithm)
                tasks.append(Task(len(tasks), key, sc_id, sc, values, k, spec.algorithm))
    return tasks


def scenario_identity(sc: Scenario) -> dict[str, Any]:
    """What identifies a base scenario: name, file contents, parameter file, time grid."""
    def digest(p: Path) -> str:
        try:
            return hashlib.sha256(p.read_bytes()).hexdigest()[:16]
        except OSError:
            return "unreadable"

    return {"scenario": sc.name, "file": digest(sc.path), "params": digest(sc.params_file),
            "duration": sc.duration, "step": sc.step}


def row_key(ident: Mapping[str, Any], values: Mapping[str, Value], algorithm: str) -> str:
    """A digest of everything that determines a row's result (the resume key)."""
    text = json.dumps({**ident, "algorithm": algorithm, "values": dict(sorted(values.items()))},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _draws(spec: SweepSpec, k: int) -> dict[str, Value]:
    return {a.name: draw(spec.seed, k, a) for a in spec.random}


def draw(seed: int, k: int, axis: Axis) -> Value:
    """Draw ``k`` of a random parameter: a function of (seed, k, name) only."""
    assert axis.dist is not None
    kind, a, b = axis.dist
    rng = np.random.default_rng([seed, k, zlib.crc32(axis.name.encode())])
    if kind == "integers":
        return int(rng.integers(int(a), int(b)))
    if kind == "normal":
        return float(rng.normal(a, b))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(a), math.log(b))))
    return float(rng.uniform(a, b))


class _SpecReader(FieldReader):
    """Reads a spec table by table; every error names the file and the field."""

    path: Path

    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        super().__init__(path, raw, SweepSpecError)
        self.sections(("sweep", "set", "grid", "random"))

    def spec(self) -> SweepSpec:
        sw = self.section("sweep")
        self.unknown(sw, "sweep", {"description", "scenarios", "duration", "algorithm"})
        desc = self.text(sw, "sweep", "description", "", empty=True)
        algorithm = self.choice(sw, "sweep", "algorithm", ALGORITHMS, default="gauss-seidel")
        duration = self.duration(sw)
        scenarios = tuple(self.scenario(ref, duration) for ref in self.scenario_refs(sw))
        rnd = self.section("random", required=False)
        samples, seed = self.samples(rnd)
        fixed = {name: self.fixed_value(name, v, scenarios) for name, v in self.flat("set").items()}
        grid = tuple(self.grid_axis(n, v, scenarios) for n, v in self.flat("grid").items())
        random_ = tuple(self.random_axis(n, v, scenarios) for n, v in self.flat("random").items()
                        if n not in ("samples", "seed"))
        self.check_overlap(fixed, grid, random_)
        spec = SweepSpec(self.path, desc.strip(), scenarios, algorithm, duration, fixed, grid,
                         random_, samples, seed)
        if spec.n_rows > _MAX_ROWS:
            self.fail("grid", f"at most {_MAX_ROWS} rows", spec.n_rows)
        return spec

    def scenario_refs(self, sw: dict[str, Any]) -> list[str]:
        refs = sw.get("scenarios")
        if isinstance(refs, str):
            refs = [refs]
        if not isinstance(refs, list) or not refs or not all(
                isinstance(r, str) and r.strip() for r in refs):  # "": the folder "."
            self.fail("sweep.scenarios", "a non-empty list of scenario names or files", refs)
        if len(set(refs)) != len(refs):
            self.fail("sweep.scenarios", "distinct scenarios", refs)
        return refs

    def scenario(self, ref: str, duration: float | None) -> Scenario:
        p = Path(ref)
        if p.suffix == ".toml" and not p.is_absolute():
            p = self.path.parent / p
        sc = load_scenario(p if p.suffix == ".toml" else ref)
        if duration is None:
            return sc
        n = duration / sc.step
        if abs(n - round(n)) > 1e-9 * n:
            self.fail("sweep.duration", f"a whole number of {sc.name} steps of {sc.step:g} s",
                      duration)
        if sc.metric_start >= duration - 10 * sc.step:
            self.fail("sweep.duration", f"a duration well after {sc.name}'s metric_start "
                      f"({sc.metric_start:g} s)", duration)
        return replace(sc, duration=duration)

    def duration(self, sw: dict[str, Any]) -> float | None:
        d = sw.get("duration")
        if d is None:
            return None
        if not is_finite(d) or not d > 0:
            self.fail("sweep.duration", "a duration > 0 in s", d)
        return float(d)

    def samples(self, rnd: dict[str, Any]) -> tuple[int, int]:
        has_params = any(k not in ("samples", "seed") for k in rnd)
        samples = rnd.get("samples", 1 if not has_params else None)
        if not is_whole(samples, 1) or samples > _MAX_ROWS:
            self.fail("random.samples", f"an integer in [1, {_MAX_ROWS}] (number of draws per "
                      "grid point)", samples)
        seed = rnd.get("seed", 0 if not has_params else None)
        if not is_whole(seed, 0):
            self.fail("random.seed", "an integer >= 0 (seed of the draws)", seed)
        return samples, seed

    def flat(self, section: str) -> dict[str, Any]:
        """``"plant.tau" = ...`` and ``plant.tau = ...`` (a nested table) alike."""
        out: dict[str, Any] = {}
        for key, value in self.section(section, required=False).items():
            if section == "random" and key in ("samples", "seed"):
                out[key] = value
            elif "." in key:
                out[key] = value
            elif key in GROUPS and isinstance(value, dict) and not _is_range(value):
                out.update({f"{key}.{name}": v for name, v in value.items()})
            else:
                self.fail(f"{section}.{key}", "a parameter 'group.name' with group one of "
                          f"{list(GROUPS)}")
        return out

    def kind(self, fld: str, name: str, scenarios: tuple[Scenario, ...]) -> str:
        group, _, pname = name.partition(".")
        if group == "design":
            kinds = {k: {"choice": "str", "bool": "bool"}.get(f.rule, "float")
                     for k, f in FIELDS.items()}
            if pname not in kinds:
                self.fail(fld, f"a design setting {sorted(kinds)}")
            return kinds[pname]
        if group == "model":
            if pname not in MODEL_PARAMETERS:
                self.fail(fld, f"a Table 1 parameter {list(MODEL_PARAMETERS)}")
            return "float"
        if group not in GROUPS:
            self.fail(fld, f"a parameter 'group.name' with group one of {list(GROUPS)}")
        if pname in _FIXED_FIELDS.get(group, ()):
            self.fail(fld, f"a parameter that can vary ({group}.{pname} is fixed by the "
                      "scenario)")
        kinds = set()
        for sc in scenarios:
            fields_ = getattr(sc, group)
            if pname not in fields_:
                known = sorted(k for k in fields_ if k not in _FIXED_FIELDS.get(group, ()))
                self.fail(fld, f"a {group} parameter of scenario {sc.name} ({', '.join(known)})")
            kinds.add("int" if isinstance(fields_[pname], int) else "float")
        return "class" if name == "road.iso_class" else kinds.pop() if len(kinds) == 1 else "float"

    def value(self, fld: str, name: str, kind: str, v: Any) -> Value:
        if kind == "bool":
            if not isinstance(v, bool):
                self.fail(fld, "true or false", v)
            return v
        if kind == "str":
            choices = FIELDS[name.partition(".")[2]].choices
            if v not in choices:
                self.fail(fld, f"one of {list(choices)}", v)
            return str(v)
        if kind == "class":
            if not isinstance(v, str) or v not in ISO_CLASSES or len(v) != 1:
                self.fail(fld, f"an ISO 8608 class letter in {ISO_CLASSES}", v)
            return ISO_CLASSES.index(v) + 1
        if not is_finite(v):
            self.fail(fld, "a finite number", v)
        if kind == "int":
            if float(v) != round(v):
                self.fail(fld, "an integer", v)
            lo, hi = _int_range(name)
            if not lo <= round(v) <= hi:
                self.fail(fld, f"an integer in [{lo}, {hi}] ({_int_why(name)})", v)
            return round(v)
        return float(v)

    def fixed_value(self, name: str, v: Any, scenarios: tuple[Scenario, ...]) -> Value:
        fld = f"set.{name}"
        return self.value(fld, name, self.kind(fld, name, scenarios), v)

    def grid_axis(self, name: str, v: Any, scenarios: tuple[Scenario, ...]) -> Axis:
        fld = f"grid.{name}"
        kind = self.kind(fld, name, scenarios)
        if isinstance(v, dict):
            v = self.grid_range(fld, v)
        if not isinstance(v, list) or not v:
            self.fail(fld, "a non-empty list of values or {start, stop, num[, log]}", v)
        values = tuple(self.value(fld, name, kind, x) for x in v)
        if len(set(values)) != len(values):
            self.fail(fld, "distinct values", v)
        return Axis(name, "int" if kind == "class" else kind, values=values)

    def grid_range(self, fld: str, v: dict[str, Any]) -> list[float]:
        if not _is_range(v) or set(v) - {"start", "stop", "num", "log"}:
            self.fail(fld, "a table {start, stop, num[, log]}", v)
        start, stop, num = v["start"], v["stop"], v["num"]
        for k, x in (("start", start), ("stop", stop)):
            if not is_finite(x):
                self.fail(f"{fld}.{k}", "a finite number", x)
        if not is_whole(num, 1) or num > _MAX_ROWS:
            self.fail(f"{fld}.num", f"an integer in [1, {_MAX_ROWS}] (the rows of a sweep, at "
                      "most)", num)
        log = self.boolean(v, fld, "log", False)
        if log and not (start > 0 and stop > 0):
            self.fail(f"{fld}.start", "start > 0 and stop > 0 for a log grid", start)
        space = np.geomspace if log else np.linspace
        return [float(x) for x in space(start, stop, num)]

    def random_axis(self, name: str, v: Any, scenarios: tuple[Scenario, ...]) -> Axis:
        fld = f"random.{name}"
        kind = self.kind(fld, name, scenarios)
        if not isinstance(v, dict) or len(v) != 1 or next(iter(v)) not in DISTRIBUTIONS:
            self.fail(fld, f"one distribution {{{' | '.join(DISTRIBUTIONS)} = [a, b]}}", v)
        dist, ab = next(iter(v.items()))
        if not isinstance(ab, list) or len(ab) != 2 or not all(is_finite(x) for x in ab):
            self.fail(f"{fld}.{dist}", "two finite numbers [a, b]", ab)
        a, b = float(ab[0]), float(ab[1])
        if (dist == "integers") != (kind == "int"):
            want = "integers" if kind == "int" else "uniform, loguniform or normal"
            self.fail(fld, f"an {want} distribution for this {kind} parameter", dist)
        if (dist == "normal" and b <= 0) or (dist != "normal" and b <= a):
            self.fail(f"{fld}.{dist}", "std > 0" if dist == "normal" else "a < b", ab)
        if dist == "loguniform" and a <= 0:
            self.fail(f"{fld}.{dist}", "a > 0 for a log-uniform draw", ab)
        lo, hi = _int_range(name)
        if dist == "integers" and (a != int(a) or b != int(b) or a < max(lo, 0) or b > hi + 1):
            self.fail(f"{fld}.{dist}", f"integer bounds {max(lo, 0)} <= a < b <= {hi + 1} "
                      f"(b exclusive; {_int_why(name)})", ab)
        return Axis(name, kind, dist=(dist, a, b))

    def check_overlap(self, fixed: Mapping[str, Value], grid: tuple[Axis, ...],
                      random_: tuple[Axis, ...]) -> None:
        seen: dict[str, str] = {name: "set" for name in fixed}
        for section, axes in (("grid", grid), ("random", random_)):
            for a in axes:
                if a.name in seen:
                    self.fail(f"{section}.{a.name}", f"a parameter not already in [{seen[a.name]}]")
                seen[a.name] = section


def _int_range(name: str) -> tuple[int, int]:
    """The values an integer parameter may take: a seed [0, SEED_MAX], else an FMI Integer."""
    return (0, SEED_MAX) if name.endswith("seed") else INT32


def _int_why(name: str) -> str:
    return "a seed" if name.endswith("seed") else "an FMI Integer has 32 bits"


def _is_range(v: dict[str, Any]) -> bool:
    return {"start", "stop", "num"} <= set(v)

