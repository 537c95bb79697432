"""Scenario files (the shipped ``scenarios/*.toml``): the experiments of section 4.1, validated.

A scenario holds the road profile and its parameters, the PWM mode, the duration and step,
sensor noise and seeds, the plant's and the observer's initial states, optional plant
parameter deviations, the design settings and the metric window. Every field is checked;
an error names the file, the field and what was expected.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from cosim.data import scenario_dir
from cosim.data.tomlfile import read_toml
from cosim.errors import CosimUserError
from cosim.vehicle.params import (
    DEFAULT_PARAMS_FILE,
    FORMULATIONS,
    MODEL_PARAMETERS,
    PERFORMANCES,
    DesignSettings,
    Parameters,
    check_plausible,
    load_parameter_file,
)

#: Folder of the shipped scenarios.
SCENARIO_DIR = scenario_dir()

#: Seeds (sensor noise, ISO road, PWM sequence) are FMI Integers, 32 bits: every seed that
#: enters an FMU, from a scenario, a sweep or the API, must be in [0, SEED_MAX].
SEED_MAX = 2**31 - 1
#: The range of an FMI Integer.
INT32 = (-(2**31), 2**31 - 1)
#: At most this many communication steps in one run (the master records every one).
MAX_STEPS = 10**8

ROAD_PROFILES = {"bumps": 1, "iso": 2, "chirp": 3}
ISO_CLASSES = "ABCDEFGH"
PWM_MODES = {"fixed": 0, "random": 1}

# Road fields per profile: name -> (kind, minimum or None, strict, maximum or None).
# "int" / "float" / "class". The maxima are plausibility limits (SI units): beyond them a
# road is absurd, and its run would only overflow.
_ROAD_FIELDS: dict[str, dict[str, tuple[str, float | None, bool, float | None]]] = {
    "bumps": {
        "bump_height": ("float", 0.0, True, 1.0),
        "bump_length": ("float", 0.0, True, 1e4),
        "bump_count": ("int", 1, False, 1_000_000),
        "bump_spacing": ("float", 0.0, True, 1e6),
        "bump_start": ("float", 0.0, False, 1e6),
    },
    "iso": {
        "iso_class": ("class", None, False, None),
        "speed": ("float", 0.0, True, 1e3),
        "iso_seed": ("int", 0, False, SEED_MAX),
        "iso_scale": ("float", 0.0, True, 1e3),
        "n_min": ("float", 0.0, True, 1e3),
        "n_max": ("float", 0.0, True, 1e3),
        "iso_count": ("int", 1, False, 2000),
    },
    "chirp": {
        "chirp_f0": ("float", 0.0, True, 1e4),
        "chirp_f1": ("float", 0.0, True, 1e4),
        "chirp_amplitude": ("float", 0.0, True, 1.0),
        "chirp_duration": ("float", 0.0, True, 1e6),
        "chirp_start": ("float", 0.0, False, 1e6),
    },
}
_NOISE_STD_MAX = 100.0  # m/s2, sensor noise std
_HOLD_MAX = 1e6  # s, PWM hold period


@functools.cache
def fmu_limits(model: str) -> dict[str, tuple[float, float]]:
    """{variable: (min, max)} of an FMU's declaration (``variables.toml``): the plausibility
    limits that the FMU itself enforces, checked here first to name the file and field."""
    from cosim.fmu.declaration import load_declaration

    return {v.name: (-math.inf if v.min is None else v.min, math.inf if v.max is None
                     else v.max) for v in load_declaration(model).variables}
# Section 4.1 bounds of the random PWM sequence (defaults when a file omits them).
_PWM_RANDOM_DEFAULTS = {"rand_low": 0.05, "rand_high": 0.40, "sat_low": 0.10, "sat_high": 0.35}


class ScenarioError(CosimUserError, ValueError):
    """A scenario file is invalid; the message names the file, the field and the expectation."""


@dataclass(frozen=True)
class Scenario:
    """One validated experiment. FMU parameter dicts use the FMUs' variable names."""

    name: str
    path: Path
    description: str
    test: int  # 1..6 for the paper's tests, 0 otherwise
    duration: float  # s
    step: float  # s, communication step
    metric_start: float  # s, start of the ESR/NRMSE window (transient excluded)
    road: dict[str, float | int]  # RoadProfile parameters (profile as its integer code)
    pwm: dict[str, float | int]  # PwmSignal parameters
    plant: dict[str, float | int]  # QoVPlant parameters (initial state, noise, overrides)
    observer: dict[str, float]  # HinfObserver initial state xhat0_*
    design: DesignSettings
    params: Parameters  # nominal parameter set (the observer's model)
    params_file: Path
    plant_params: Parameters  # the plant's parameters: nominal plus the scenario's deviations

    @property
    def road_profile(self) -> str:
        code = self.road["profile"]
        return next(k for k, v in ROAD_PROFILES.items() if v == code)

    @property
    def pwm_mode(self) -> str:
        code = self.pwm["mode"]
        return next(k for k, v in PWM_MODES.items() if v == code)


def scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario by name (``test2``) or any path to a scenario TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return SCENARIO_DIR / f"{name_or_path}.toml"


def shipped_scenarios() -> list[Path]:
    """The six scenario files of section 4.1, in test order."""
    return [SCENARIO_DIR / f"test{k}.toml" for k in range(1, 7)]


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario file; raises :class:`ScenarioError` naming the field."""
    path = scenario_path(name_or_path)
    raw = read_toml(path, "scenario file", ScenarioError, lambda: " (shipped: " + ", ".join(
        p.stem for p in sorted(SCENARIO_DIR.glob("*.toml"))) + ")")
    return _Reader(path, raw).scenario()


class _Reader:
    """Reads one scenario table by table, naming file and field in every error."""

    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        self.path = path
        self.raw = raw
        known = {"scenario", "road", "pwm", "plant", "observer", "design"}
        for key in raw:
            if key not in known:
                self.fail(key, f"a known section ({', '.join(sorted(known))})")

    def fail(self, field_: str, expected: str, got: Any = ...) -> None:
        tail = "" if got is ... else f", got {got!r}"
        raise ScenarioError(f"{self.path}: field {field_}: expected {expected}{tail}")

    def section(self, name: str, required: bool = True) -> dict[str, Any]:
        sec = self.raw.get(name)
        if sec is None and not required:
            return {}
        if not isinstance(sec, dict):
            self.fail(name, "a [" + name + "] table")
        return sec

    def number(self, sec: dict[str, Any], where: str, key: str, *, minimum: float | None = None,
               strict: bool = False, default: Any = ..., integer: bool = False,
               maximum: float | None = None) -> Any:
        fld = f"{where}.{key}"
        if key not in sec:
            if default is ...:
                self.fail(fld, "a value (field is missing)")
            return default
        v = sec[key]
        kind = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, int | float) or (
                integer and not isinstance(v, int)):
            self.fail(fld, kind, v)
        if not math.isfinite(v):
            self.fail(fld, "a finite number", v)
        if minimum is not None and (v <= minimum if strict else v < minimum):
            self.fail(fld, f"{kind} {'>' if strict else '>='} {minimum:g}", v)
        if integer and maximum is None:
            maximum = INT32[1]  # an FMI Integer
        if maximum is not None and v > maximum:
            if integer:
                self.fail(fld, f"{kind} <= {maximum} (an FMI Integer has 32 bits)", v)
            self.fail(fld, f"{kind} <= {maximum:g} (plausibility limit)", v)
        return int(v) if integer else float(v)

    def choice(self, sec: dict[str, Any], where: str, key: str, allowed: Any,
               default: Any = ...) -> str:
        fld = f"{where}.{key}"
        if key not in sec:
            if default is ...:
                self.fail(fld, f"one of {list(allowed)} (field is missing)")
            return default
        if sec[key] not in allowed:
            self.fail(fld, f"one of {list(allowed)}", sec[key])
        return str(sec[key])

    def vector(self, sec: dict[str, Any], where: str, key: str,
               limits: list[tuple[float, float]]) -> list[float]:
        """A state [z_def, dz_s, t_def, dz_us, F_ER], each inside its FMU's limits."""
        fld = f"{where}.{key}"
        v = sec.get(key)
        if not isinstance(v, list) or len(v) != 5:
            self.fail(fld, "a list of 5 numbers [z_def m, dz_s m/s, t_def m, dz_us m/s, "
                      "F_ER N]", v)
        out = [self.number({key: x}, where, key) for x in v]
        for k, (x, (lo, hi)) in enumerate(zip(out, limits, strict=True)):
            if not lo <= x <= hi:
                self.fail(f"{fld}[{k}]", f"a value in [{lo:g}, {hi:g}] (plausibility limit)", x)
        return out

    def unknown(self, sec: dict[str, Any], where: str, allowed: set[str]) -> None:
        for key in sec:
            if key not in allowed:
                self.fail(f"{where}.{key}", f"one of the known fields {sorted(allowed)}")

    def scenario(self) -> Scenario:
        sc = self.section("scenario")
        self.unknown(sc, "scenario", {"description", "test", "duration", "step",
                                      "metric_start", "params"})
        desc = sc.get("description")
        if not isinstance(desc, str) or not desc.strip():
            self.fail("scenario.description", "a non-empty string", desc)
        duration = self.number(sc, "scenario", "duration", minimum=0.0, strict=True)
        step = self.number(sc, "scenario", "step", minimum=0.0, strict=True)
        if not 1e-4 - 1e-15 <= step <= 1e-2 + 1e-15:
            self.fail("scenario.step", "a communication step in [0.0001, 0.01] s", step)
        n = duration / step
        if n > MAX_STEPS:
            self.fail("scenario.duration", f"at most {MAX_STEPS:.0e} steps of {step:g} s "
                      f"({MAX_STEPS * step:g} s)", duration)
        if abs(n - round(n)) > 1e-9 * n:
            self.fail("scenario.duration", f"a whole number of steps of {step:g} s", duration)
        metric_start = self.number(sc, "scenario", "metric_start", minimum=0.0)
        if metric_start >= duration - 10 * step:
            self.fail("scenario.metric_start", f"a time well before the end ({duration:g} s)",
                      metric_start)
        test = self.number(sc, "scenario", "test", minimum=0, default=0, integer=True)
        pfile = self._params_file(sc)
        pf = load_parameter_file(pfile)
        plant, plant_params = self.plant(pf.params, step)
        return Scenario(
            name=self.path.stem, path=self.path, description=desc.strip(), test=test,
            duration=duration, step=step, metric_start=metric_start, road=self.road(),
            pwm=self.pwm(), plant=plant, observer=self.observer(), design=self.design(pf.design),
            params=pf.params, params_file=pf.path, plant_params=plant_params)

    def _params_file(self, sc: dict[str, Any]) -> Path:
        if "params" not in sc:
            return DEFAULT_PARAMS_FILE
        v = sc["params"]
        if not isinstance(v, str):
            self.fail("scenario.params", "a path to a parameter file", v)
        p = Path(v)
        return p if p.is_absolute() else (self.path.parent / p)

    def road(self) -> dict[str, float | int]:
        sec = self.section("road")
        profile = self.choice(sec, "road", "profile", ROAD_PROFILES)
        fields_ = _ROAD_FIELDS[profile]
        self.unknown(sec, "road", {"profile", *fields_})
        out: dict[str, float | int] = {"profile": ROAD_PROFILES[profile]}
        for key, (kind, minimum, strict, maximum) in fields_.items():
            if kind == "class":
                out[key] = ISO_CLASSES.index(self.choice(sec, "road", key, ISO_CLASSES)) + 1
            else:
                out[key] = self.number(sec, "road", key, minimum=minimum, strict=strict,
                                       integer=kind == "int", maximum=maximum)
        if profile == "iso" and out["n_min"] >= out["n_max"]:
            self.fail("road.n_max", f"a value > road.n_min = {out['n_min']:g}", out["n_max"])
        if profile == "bumps" and out["bump_spacing"] < out["bump_length"] / 1000:
            self.fail("road.bump_spacing", "at least bump_length / 1000 (at most 1000 bumps "
                      "overlap)", out["bump_spacing"])
        if profile == "chirp" and out["chirp_f1"] <= out["chirp_f0"]:
            self.fail("road.chirp_f1", f"a value > road.chirp_f0 = {out['chirp_f0']:g}",
                      out["chirp_f1"])
        return out

    def pwm(self) -> dict[str, float | int]:
        sec = self.section("pwm")
        mode = self.choice(sec, "pwm", "mode", PWM_MODES)
        if mode == "fixed":
            self.unknown(sec, "pwm", {"mode", "duty"})
            duty = self.number(sec, "pwm", "duty", minimum=0.0)
            if duty > 1.0:
                self.fail("pwm.duty", "a duty cycle in [0, 1]", duty)
            return {"mode": 0, "duty": duty}
        self.unknown(sec, "pwm", {"mode", "seed", "hold", *_PWM_RANDOM_DEFAULTS})
        out: dict[str, float | int] = {"mode": 1}
        out["seed"] = self.number(sec, "pwm", "seed", minimum=0, integer=True, maximum=SEED_MAX)
        out["hold"] = self.number(sec, "pwm", "hold", minimum=0.0, strict=True,
                                  maximum=_HOLD_MAX)
        for key, dflt in _PWM_RANDOM_DEFAULTS.items():
            out[key] = self.number(sec, "pwm", key, minimum=0.0, default=dflt)
            if out[key] > 1.0:
                self.fail(f"pwm.{key}", "a duty cycle in [0, 1]", out[key])
        if not (out["rand_low"] < out["rand_high"] and out["sat_low"] <= out["sat_high"]):
            self.fail("pwm", "rand_low < rand_high and sat_low <= sat_high")
        return out

    def plant(self, nominal: Parameters, step: float) -> tuple[dict[str, float | int],
                                                               Parameters]:
        sec = self.section("plant")
        self.unknown(sec, "plant", {"x0", "noise_std_s", "noise_std_us", "noise_seed",
                                    "n_substeps", "params"})
        out: dict[str, float | int] = {}
        names = ("x0_z_def", "x0_dz_s", "x0_t_def", "x0_dz_us", "x0_F_ER")
        limits = fmu_limits("qov")
        out.update(zip(names, self.vector(sec, "plant", "x0", [limits[n] for n in names]),
                       strict=True))
        for key in ("noise_std_s", "noise_std_us"):
            out[key] = self.number(sec, "plant", key, minimum=0.0, maximum=_NOISE_STD_MAX)
        out["noise_seed"] = self.number(sec, "plant", "noise_seed", minimum=0, integer=True,
                                        maximum=SEED_MAX)
        out["noise_dt"] = step  # white noise at the sample rate (decision 5)
        out["n_substeps"] = self.number(sec, "plant", "n_substeps", minimum=1, default=1,
                                        integer=True, maximum=100_000)
        # n_substeps is a minimum; QoVPlant's max_substep decides
        out["road_input"] = 1  # continuous road integrated from road.dz_r (see QoVPlant)
        overrides = sec.get("params", {})
        if not isinstance(overrides, dict):
            self.fail("plant.params", "a table of Table 1 parameter values", overrides)
        values = {}
        for key in overrides:
            if key not in MODEL_PARAMETERS:
                self.fail(f"plant.params.{key}", f"one of {list(MODEL_PARAMETERS)}")
            positive = key in ("m_s", "m_us", "k_s", "k_t", "tau")
            values[key] = self.number(overrides, "plant.params", key, minimum=0.0,
                                      strict=positive)
            check_plausible(values[key], str(self.path), f"plant.params.{key}", key)
        plant_params = replace(nominal, **values)
        out.update(plant_params.model_values())
        return out, plant_params

    def observer(self) -> dict[str, float]:
        sec = self.section("observer")
        self.unknown(sec, "observer", {"xhat0"})
        names = ("xhat0_z_def", "xhat0_dz_s", "xhat0_t_def", "xhat0_dz_us", "xhat0_F_ER")
        limits = fmu_limits("observer")
        return dict(zip(names, self.vector(sec, "observer", "xhat0", [limits[n] for n in names]),
                        strict=True))

    def design(self, defaults: DesignSettings) -> DesignSettings:
        sec = self.section("design", required=False)
        self.unknown(sec, "design", {"alpha", "radius", "formulation", "performance"})
        return DesignSettings(
            alpha=self.number(sec, "design", "alpha", minimum=0.0, strict=True,
                              default=defaults.alpha),
            radius=self.number(sec, "design", "radius", minimum=0.0, strict=True,
                               default=defaults.radius),
            formulation=self.choice(sec, "design", "formulation", FORMULATIONS,
                                    default=defaults.formulation),
            performance=self.choice(sec, "design", "performance", PERFORMANCES,
                                    default=defaults.performance),
        )
