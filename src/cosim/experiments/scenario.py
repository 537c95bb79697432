"""Scenario files (the shipped ``scenarios/*.toml``): the experiments of section 4.1, validated.

A scenario holds the road profile and its parameters, the PWM mode, the duration and step,
sensor noise and seeds, the plant's and the observer's initial states, optional plant
parameter deviations, the design settings and the metric window. A rig-like scenario adds
the plant's realism (``[plant]`` damper model, where its lag acts, tyre lift-off), a sensor
chain per accelerometer (``[sensors]``: anti-alias filter, delay, bias, noise, ADC) and an
observer sample time longer than the simulation step (``scenario.sample_time``). Every field
is checked; an error names the file, the field and what was expected.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from cosim.data import scenario_dir
from cosim.data.fields import FieldReader
from cosim.data.tomlfile import read_toml
from cosim.design.parameter_file import load_parameter_file
from cosim.design.settings import DesignSettings, settings_from
from cosim.design.structure import BUTTERWORTH
from cosim.errors import CosimUserError
from cosim.vehicle.dampers import plant_defaults
from cosim.vehicle.params import (
    DEFAULT_PARAMS_FILE,
    MODEL_PARAMETERS,
    POSITIVE,
    Parameters,
    check_plausible,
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

ROAD_PROFILES = {"bumps": 1, "iso": 2, "chirp": 3, "potholes": 1}
DAMPER_MODELS = {"tanh": 0, "bouc-wen": 1, "spencer": 2}
DAMPER_LAGS = {"force": 0, "field": 1}
ISO_CLASSES = "ABCDEFGH"
PWM_MODES = {"fixed": 0, "random": 1, "onoff": 2}
#: The SemiActiveController's laws (its law parameter) and the force it is fed.
CONTROLLER_LAWS = {"fixed": 0, "skyhook": 1, "groundhook": 2, "tracking": 3}
FEEDBACK = ("true", "estimated")
#: Its numeric parameters a scenario may set, with their plausibility limits.
_CONTROLLER_NUMBERS = {"duty": 1.0, "c_sky": 1e7, "c_gnd": 1e7, "k_f": 1e3, "u_min": 1.0,
                       "u_max": 1.0, "f_full_sky": 1e5, "f_full_gnd": 1e5, "tanh_min": 1.0}

# Road fields per profile: name -> (kind, minimum or None, strict, maximum or None).
# "int" / "float" / "class". The maxima are plausibility limits (SI units): beyond them a
# road is absurd, and its run would only overflow.
_RoadField = tuple[str, float | None, bool, float | None]
#: The fields bumps and potholes share, after the height (bumps) or the depth (potholes).
_BUMP_FIELDS: dict[str, _RoadField] = {
    "bump_length": ("float", 0.0, True, 1e4),
    "bump_count": ("int", 1, False, 1_000_000),
    "bump_spacing": ("float", 0.0, True, 1e6),
    "bump_start": ("float", 0.0, False, 1e6),
}
_ROAD_FIELDS: dict[str, dict[str, _RoadField]] = {
    "bumps": {"bump_height": ("float", 0.0, True, 1.0), **_BUMP_FIELDS},
    "iso": {
        "iso_class": ("class", None, False, None),
        "speed": ("float", 0.0, True, 1e3),
        "iso_seed": ("int", 0, False, SEED_MAX),
        "iso_scale": ("float", 0.0, True, 1e3),
        "n_min": ("float", 0.0, True, 1e3),
        "n_max": ("float", 0.0, True, 1e3),
        "iso_count": ("int", 1, False, 2000),
    },
    # one-sided dips: RoadProfile bumps of negative height
    "potholes": {"pothole_depth": ("float", 0.0, True, 1.0), **_BUMP_FIELDS},
    "chirp": {
        "chirp_f0": ("float", 0.0, True, 1e4),
        "chirp_f1": ("float", 0.0, True, 1e4),
        "chirp_amplitude": ("float", 0.0, True, 1.0),
        "chirp_duration": ("float", 0.0, True, 1e6),
        "chirp_start": ("float", 0.0, False, 1e6),
    },
}
#: The [sensors] fields, their defaults, and whether they are per channel [acc_s, acc_us].
_SENSOR_FIELDS: dict[str, tuple[Any, bool]] = {
    "filter": (True, False), "cutoff": (200.0, False), "damping": (BUTTERWORTH, False),
    "delay": (0.0, False), "bias": ([0.0, 0.0], True), "noise_std": ([0.0, 0.0], True),
    "noise_seed": (1, False), "adc": (False, False), "adc_bits": (16, False),
    "adc_range": ([20.0, 200.0], True), "scale": ([1.0, 1.0], True),
}
#: The sensor chain instances, in channel order.
SENSORS = ("sensor_s", "sensor_us")
_NOISE_STD_MAX = 100.0  # m/s2, sensor noise std
_HOLD_MAX = 1e6  # s, PWM hold period
_SCALE_MAX = 10.0  # 1, a sensor's scale factor (SensorChain's declared limit)


@functools.cache
def fmu_limits(model: str) -> dict[str, tuple[float, float]]:
    """{variable: (min, max)} of an FMU's declaration (``variables.toml``): the plausibility
    limits that the FMU itself enforces, checked here first to name the file and field
    (kept per user: :mod:`cosim.fmu.limits`)."""
    from cosim.fmu.limits import declared_limits

    return declared_limits(model)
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
    sample_time: float = 0.0  # s, the observer's sample period (a multiple of step)
    sensors: dict[str, dict[str, float | int]] | None = None  # SensorChain parameters per
    # instance (SENSORS), or None: the observer reads the plant's noisy accelerations
    controller: dict[str, float | int] | None = None  # SemiActiveController parameters: the
    # duty comes from a controller instead of the PWM signal (a [controller] section)
    feedback: str = "true"  # the controller's force: the plant's "true" F_D or "estimated"

    @property
    def sampled(self) -> bool:
        """True when the observer samples more slowly than the simulation steps."""
        return self.sample_time > self.step * (1.0 + 1e-9)

    @property
    def duty(self) -> str:
        """The recorded column of the duty: the PWM signal's, or the controller's."""
        return "controller.u" if self.controller is not None else "pwm.u"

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


def load_scenario(name_or_path: str | Path,
                  overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario file; raises :class:`ScenarioError` naming the field.

    ``overrides`` sets fields before validation, by dotted name: ``{"plant.damper": "tanh",
    "plant.params": {}}`` (a table value replaces the whole table).
    """
    path = scenario_path(name_or_path)
    raw = read_toml(path, "scenario file", ScenarioError, lambda: " (shipped: " + ", ".join(
        p.stem for p in sorted(SCENARIO_DIR.glob("*.toml"))) + ")")
    apply_overrides(raw, overrides, path)
    return _Reader(path, raw).scenario()


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any] | None,
                    path: Path) -> None:
    """Set the fields of ``overrides`` ({dotted name: value}) in the raw scenario tables of
    the file ``path``, creating tables as needed (a table value replaces the whole table)."""
    for dotted, value in (overrides or {}).items():
        *tables, key = dotted.split(".")
        node = raw
        for t in tables:
            node = node.setdefault(t, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"{path}: override {dotted}: {t} is not a table")
        node[key] = value


class _Reader(FieldReader):
    """Reads one scenario table by table, naming file and field in every error."""

    path: Path

    def __init__(self, path: Path, raw: dict[str, Any]) -> None:
        super().__init__(path, raw, ScenarioError,
                         integers=(INT32, "an FMI Integer has 32 bits"))
        self.sections(sorted({"scenario", "road", "pwm", "plant", "observer", "design",
                              "sensors", "controller"}))

    def vector(self, sec: dict[str, Any], where: str, key: str,
               limits: list[tuple[float, float]]) -> list[float]:
        """A state [z_def, dz_s, t_def, dz_us, F_ER], each inside its FMU's limits."""
        out = self.numbers(sec, where, key, 5, "a list of 5 numbers [z_def m, dz_s m/s, "
                           "t_def m, dz_us m/s, F_ER N]")
        for k, (x, (lo, hi)) in enumerate(zip(out, limits, strict=True)):
            if not lo <= x <= hi:
                self.fail(f"{where}.{key}[{k}]",
                          f"a value in [{lo:g}, {hi:g}] (plausibility limit)", x)
        return out

    def scenario(self) -> Scenario:
        sc = self.section("scenario")
        self.unknown(sc, "scenario", {"description", "test", "duration", "step",
                                      "metric_start", "params", "sample_time"})
        desc = self.text(sc, "scenario", "description")
        if any(ord(c) < 32 or ord(c) == 127 for c in desc):  # it titles figures and tables
            self.fail("scenario.description", "one line of text without control characters",
                      desc)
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
        sample_time = self.sample_time(sc, step, duration)
        pfile = self._params_file(sc)
        pf = load_parameter_file(pfile)
        sensors = self.sensors(step)
        plant, plant_params = self.plant(pf.params, step, sensors is not None, duration)
        return Scenario(
            name=self.path.stem, path=self.path, description=desc.strip(), test=test,
            duration=duration, step=step, metric_start=metric_start, road=self.road(),
            pwm=self.pwm() if "pwm" in self.raw or "controller" not in self.raw else {},
            plant=plant, observer=self.observer(),
            design=self.design(pf.design, sensors).for_step(sample_time), params=pf.params,
            params_file=pf.path, plant_params=plant_params, sample_time=sample_time,
            sensors=sensors, **self.controller(sample_time))

    def controller(self, sample_time: float) -> dict[str, Any]:
        """The [controller] section: the SemiActiveController's parameters and the force it
        is fed (none: the [pwm] signal drives the damper)."""
        sec = self.section("controller", required=False)
        if not sec:
            return {}
        self.unknown(sec, "controller", {"law", "force", *_CONTROLLER_NUMBERS, "sample_time"})
        law = self.choice(sec, "controller", "law", CONTROLLER_LAWS)
        force = self.choice(sec, "controller", "force", FEEDBACK, default="true")
        out: dict[str, float | int] = {"law": CONTROLLER_LAWS[law]}
        for key, maximum in _CONTROLLER_NUMBERS.items():
            if key in sec:
                out[key] = self.number(sec, "controller", key, minimum=0.0, maximum=maximum)
        if out.get("u_min", 0.0) > out.get("u_max", 1.0):
            self.fail("controller.u_min", "a duty <= controller.u_max", out["u_min"])
        out["sample_time"] = self.number(sec, "controller", "sample_time", minimum=0.0,
                                         default=sample_time, maximum=10.0)
        return {"controller": out, "feedback": force}

    def sample_time(self, sc: dict[str, Any], step: float, duration: float) -> float:
        ts = self.number(sc, "scenario", "sample_time", minimum=0.0, strict=True, default=step)
        k = ts / step
        if abs(k - round(k)) > 1e-9 * k or round(k) < 1 or ts > 0.01 + 1e-15:
            self.fail("scenario.sample_time", f"a whole multiple of the step {step:g} s, at "
                      "most 0.01 s", ts)
        if duration / ts < 100:
            self.fail("scenario.sample_time", f"at least 100 samples in {duration:g} s", ts)
        return ts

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
        if profile in ("bumps", "potholes") and out["bump_spacing"] < out["bump_length"] / 1000:
            self.fail("road.bump_spacing", "at least bump_length / 1000 (at most 1000 bumps "
                      "overlap)", out["bump_spacing"])
        if profile == "chirp" and out["chirp_f1"] <= out["chirp_f0"]:
            self.fail("road.chirp_f1", f"a value > road.chirp_f0 = {out['chirp_f0']:g}",
                      out["chirp_f1"])
        if profile == "potholes":
            out["bump_height"] = -out.pop("pothole_depth")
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
        if mode == "onoff":  # either level with equal probability, held (PwmSignal mode 2)
            self.unknown(sec, "pwm", {"mode", "seed", "hold", "off", "on"})
            onoff: dict[str, float | int] = {"mode": 2}
            onoff["seed"] = self.number(sec, "pwm", "seed", minimum=0, integer=True,
                                        maximum=SEED_MAX)
            onoff["hold"] = self.number(sec, "pwm", "hold", minimum=0.0, strict=True,
                                        maximum=_HOLD_MAX)
            for key, level, dflt in (("off", "sat_low", 0.0), ("on", "sat_high", 1.0)):
                onoff[level] = self.number(sec, "pwm", key, minimum=0.0, default=dflt)
                if onoff[level] > 1.0:
                    self.fail(f"pwm.{key}", "a duty cycle in [0, 1]", onoff[level])
            if not onoff["sat_low"] <= onoff["sat_high"]:
                self.fail("pwm", "off <= on")
            return onoff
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

    def plant(self, nominal: Parameters, step: float, sensors: bool, duration: float
              ) -> tuple[dict[str, float | int], Parameters]:
        sec = self.section("plant")
        self.unknown(sec, "plant", {"x0", "noise_std_s", "noise_std_us", "noise_seed",
                                    "n_substeps", "params", "damper", "damper_lag",
                                    "tyre_liftoff", "max_substep", "fade", "fade_time"})
        out: dict[str, float | int] = {}
        # the thermal fade: the fraction of the controllable force lost by fade_time (by
        # default the end of the run)
        out["fade"] = self.number(sec, "plant", "fade", minimum=0.0, maximum=1.0, default=0.0)
        out["fade_time"] = self.number(sec, "plant", "fade_time", minimum=0.0, strict=True,
                                       maximum=1e9, default=duration)
        names = ("x0_z_def", "x0_dz_s", "x0_t_def", "x0_dz_us", "x0_F_ER")
        limits = fmu_limits("qov")
        out.update(zip(names, self.vector(sec, "plant", "x0", [limits[n] for n in names]),
                       strict=True))
        noise = {} if not sensors else {"default": 0.0}
        for key in ("noise_std_s", "noise_std_us"):
            out[key] = self.number(sec, "plant", key, minimum=0.0, maximum=_NOISE_STD_MAX,
                                   **noise)
            if sensors and out[key] != 0.0:
                self.fail(f"plant.{key}", "0 with a [sensors] section (the sensor chains add "
                          "the noise: sensors.noise_std)", out[key])
        out["noise_seed"] = self.number(sec, "plant", "noise_seed", minimum=0, integer=True,
                                        maximum=SEED_MAX,
                                        **({} if not sensors else {"default": 1}))
        out["noise_dt"] = step  # white noise at the sample rate (eq 7 dC w2)
        out["n_substeps"] = self.number(sec, "plant", "n_substeps", minimum=1, default=1,
                                        integer=True, maximum=100_000)
        # n_substeps is a minimum; QoVPlant's max_substep decides
        if "max_substep" in sec:
            out["max_substep"] = self.number(sec, "plant", "max_substep", minimum=0.0,
                                             strict=True)
        out["road_input"] = 1  # continuous road integrated from road.dz_r (see QoVPlant)
        damper = self.choice(sec, "plant", "damper", DAMPER_MODELS, default="tanh")
        out["damper_model"] = DAMPER_MODELS[damper]
        out["damper_lag"] = DAMPER_LAGS[self.choice(sec, "plant", "damper_lag", DAMPER_LAGS,
                                                    default="force")]
        if damper == "spencer" and out["damper_lag"] != 1:
            self.fail("plant.damper_lag", "'field' with damper = 'spencer' (Spencer's model "
                      "lags the field)", "force")
        out["tyre_liftoff"] = int(self.boolean(sec, "plant", "tyre_liftoff", False))
        overrides = self.table(sec.get("params", {}), "plant.params",
                               "a table of Table 1 parameter values")
        values = {}
        for key in overrides:
            if key not in MODEL_PARAMETERS:
                self.fail(f"plant.params.{key}", f"one of {list(MODEL_PARAMETERS)}")
            values[key] = self.number(overrides, "plant.params", key, minimum=0.0,
                                      strict=key in POSITIVE)
            check_plausible(values[key], str(self.path), f"plant.params.{key}", key)
        plant_params = replace(nominal, **values)
        out.update(plant_params.model_values())
        if damper != "tanh":  # Spencer's Table 1 rescaled to the plant's damper
            out.update(plant_defaults(plant_params))
        return out, plant_params

    def sensors(self, step: float) -> dict[str, dict[str, float | int]] | None:
        """SensorChain parameters of the two channels, or None without a [sensors] section."""
        sec = self.section("sensors", required=False)
        if not sec:
            return None
        self.unknown(sec, "sensors", set(_SENSOR_FIELDS))
        chans: list[dict[str, float | int]] = [{}, {}]
        for key, (default, per_channel) in _SENSOR_FIELDS.items():
            if per_channel:
                vals = self.numbers(sec, "sensors", key, 2, "a list of 2 numbers [acc_s, acc_us]",
                                    default, minimum=None if key == "bias" else 0.0,
                                    maximum=(_NOISE_STD_MAX if key == "noise_std" else
                                             _SCALE_MAX if key == "scale" else None),
                                    strict=key == "adc_range")
            elif isinstance(default, bool):
                vals = [int(self.boolean(sec, "sensors", key, default))] * 2
            elif isinstance(default, int):
                # a channel's seed is 2 noise_seed + k, an FMI Integer
                top = (SEED_MAX - 1) // 2 if key == "noise_seed" else None
                vals = [self.number(sec, "sensors", key, minimum=1 if key == "adc_bits" else 0,
                                    maximum=top, default=default, integer=True)] * 2
                if key == "adc_bits" and vals[0] > 32:
                    self.fail("sensors.adc_bits", "an ADC resolution of 1 to 32 bits", vals[0])
            else:
                vals = [self.number(sec, "sensors", key, minimum=0.0,
                                    strict=key != "delay", default=default)] * 2
            for ch, value in zip(chans, vals, strict=True):
                ch[key] = value
        for k, ch in enumerate(chans):
            ch["noise_dt"] = step
            ch["input_hold"] = 1  # the chain steps after the plant: the sample at t+h
            ch["noise_seed"] = int(ch["noise_seed"]) * 2 + k  # independent channels
        return dict(zip(SENSORS, chans, strict=True))

    def observer(self) -> dict[str, float]:
        sec = self.section("observer")
        self.unknown(sec, "observer", {"xhat0"})
        names = ("xhat0_z_def", "xhat0_dz_s", "xhat0_t_def", "xhat0_dz_us", "xhat0_F_ER")
        limits = fmu_limits("observer")
        return dict(zip(names, self.vector(sec, "observer", "xhat0", [limits[n] for n in names]),
                        strict=True))

    def design(self, defaults: DesignSettings,
               sensors: dict[str, dict[str, float | int]] | None = None) -> DesignSettings:
        """The [design] over the parameter file's; the anti-alias filter of the [sensors]
        chains is modelled unless [design] says otherwise (a filter the samples went through
        is one the observer is told about)."""
        sec = self.section("design", required=False)

        def fail(name: str, expected: str, got: Any) -> None:
            self.fail(f"design.{name}", expected, got)

        values = dict(sec)
        chain = next(iter(sensors.values()), None) if sensors else None
        if chain is not None and chain["filter"] and "filter_cutoff" not in values:
            values["filter_cutoff"] = chain["cutoff"]
            values.setdefault("filter_damping", chain["damping"])
        return settings_from(values, base=defaults, fail=fail)


def scenario_from_table(path: str | Path, raw: dict[str, Any]) -> Scenario:
    """Validate a scenario table already read (and perhaps trimmed) by a caller, as
    :func:`load_scenario` validates a file; errors name ``path`` and the field. The
    four-corner scenarios (:mod:`cosim.fullcar.scenario`) validate their quarter-car part
    with it."""
    return _Reader(Path(path), raw).scenario()
