"""The observer design settings a parameter file or a scenario carries (its ``[design]``).

One table (:data:`FIELDS`) declares every setting once: its unit, its rule and its default.
The parameter file gives each as ``{ value, unit, description }`` (the unit is checked); a
scenario's ``[design]`` gives plain values that override the parameter file's.

- ``time = "continuous"``: LMI (19) with the decay rate ``alpha`` and the pole disk
  ``radius``, disturbance channels ``formulation``, performance output ``performance``
  (the paper's design, with the corrections of :mod:`cosim.design.lmi`);
- ``time = "discrete"``: a discrete-time a posteriori design at ``sample_time`` (0: the
  scenario's step), ``method`` ``hinf`` / ``h2`` / ``mixed`` (H2 under an H-infinity bound
  ``mixed_bound`` times the best one), disturbance intensities ``road_weight``,
  ``model_error_weight`` and ``bias_weight``, decay rate ``decay`` (0: stability only), and
  decay at the damper's largest slope up to ``robust_duty`` too (0: not asked); the
  prediction's sub-step ``predict_substep`` (0: one per sample) and the duty schedule
  ``schedule_points`` (1: one gain; N >= 2: a gain at each of N duties over [0, 1], each made
  for the whole range of the damper's slope at its duty, interpolated on the duty);
- the observer's model, for both: ``damper_lag``, ``force_lag``, ``filter_cutoff``,
  ``filter_damping``, ``bias_states`` (:class:`~cosim.design.structure.ObserverStructure`);
- the full-vehicle observer's own intensities ``car_road_weight`` and
  ``car_model_error_weight`` (0: the quarter car's; :meth:`DesignSettings.for_car`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from cosim.data.fields import is_finite
from cosim.design.structure import (
    BUTTERWORTH,
    DAMPER_LAGS,
    DEFAULT_FORCE_LAG,
    ObserverStructure,
)

FORMULATIONS = ("separate", "paper")
PERFORMANCES = ("force", "states")
TIMES = ("continuous", "discrete")
METHODS = ("hinf", "h2", "mixed")
#: The settings only one kind of design reads (the others apply to both).
ONLY_FOR = {
    "continuous": ("alpha", "radius", "formulation", "performance"),
    "discrete": ("sample_time", "method", "mixed_bound", "decay", "robust_duty",
                 "predict_substep", "schedule_points"),
}
#: The sample time a discrete design with sample_time 0 gets outside a scenario (the
#: default FMUs' design_step, `cosim design`), s: the shipped scenarios' communication step.
DEFAULT_SAMPLE_TIME = 0.001
#: Most points of a duty schedule (the HinfObserver FMU declares nine).
MAX_SCHEDULE_POINTS = 9


@dataclass(frozen=True)
class Field:
    """One design setting: its unit in parameter files, the rule its value must meet, and
    what it means (the help text of ``cosim design``)."""

    unit: str
    rule: str  # "pos", "nonneg", "bool", "choice" or "count" (an integer in 1..9)
    help: str
    choices: tuple[str, ...] = ()
    #: the plausible range of a number (beyond it the LMIs' data overflow or lose every digit)
    limits: tuple[float, float] | None = None


#: Every design setting, in the order of DesignSettings.
FIELDS: dict[str, Field] = {
    "alpha": Field("1/s", "pos", "continuous designs: every pole has Re < -alpha (paper: 10)"),
    "radius": Field("rad/s", "pos", "continuous designs: every pole has |s| < radius"),
    "formulation": Field("", "choice", "continuous designs: 'separate' road and sensor noise "
                         "channels, or 'paper', the lumped scalar w of eq 19", FORMULATIONS),
    "performance": Field("", "choice", "continuous designs: 'force', the damper-force error, "
                         "or 'states', the whole error (the I_n of eq 13)", PERFORMANCES),
    "time": Field("", "choice", "'continuous' (LMI 19 with the pole disk, any step) or "
                  "'discrete' (a posteriori at sample_time)", TIMES),
    "sample_time": Field("s", "nonneg", "discrete designs: the sample time (0: the scenario's "
                         "step; 1 ms outside a scenario)"),
    "method": Field("", "choice", "discrete designs: minimise the 'h2' norm (the RMS force "
                    "error), the 'hinf' norm, or 'mixed': H2 under an H-inf bound", METHODS),
    "mixed_bound": Field("1", "pos", "mixed: the H-inf bound as a multiple of the best one"),
    "decay": Field("1/s", "nonneg", "discrete designs: every error mode decays at least as "
                   "e^(-decay t) (0: stable)"),
    "road_weight": Field("m2/s", "pos", "intensity of the road velocity, white noise",
                         limits=(1e-9, 1.0)),  # chosen: 5e-7 to 500 times the default 2e-3
    "model_error_weight": Field("N2/s", "nonneg", "intensity of the damper-model error on the "
                                "F_ER equation, white noise (0: none; a continuous design "
                                "weighs it sqrt(weight / road_weight) beside the paper's unit "
                                "road and its dC noise)",
                                limits=(0.0, 1e6)),  # chosen: 333 times the default 3000
    "bias_weight": Field("m2/s5", "pos", "intensity of each sensor offset's random walk",
                         limits=(1e-12, 1.0)),  # chosen: 1e-8 to 1e4 times the default 1e-4
    "robust_duty": Field("1", "nonneg", "discrete designs with one gain: also decay where "
                         "the damper's slope is largest, for duties up to this (0: not asked)",
                         limits=(0.0, 1.0)),  # a duty
    "predict_substep": Field("s", "nonneg", "discrete designs: the longest sub-step of the "
                             "prediction between samples, the damper's force evaluated anew "
                             "each (0: once per sample)"),
    "schedule_points": Field("", "count", "discrete designs: points of the gain's duty "
                             "schedule over [0, 1], each gain made for every slope of the "
                             "damper at its duty (1: one gain)"),
    "damper_lag": Field("", "choice", "the observer's damper: tau lags the 'force' (eq 4) or "
                        "the 'field' (the duty)", DAMPER_LAGS),
    "force_lag": Field("s", "pos", "the ER force's lag behind F_NL u' with the field lag"),
    "filter_cutoff": Field("Hz", "nonneg", "the anti-alias filter the observer models "
                           "(0: none)"),
    "filter_damping": Field("1", "pos", "its damping ratio (0.7071: Butterworth)"),
    "bias_states": Field("", "bool", "estimate a constant offset of each accelerometer"),
    "car_road_weight": Field("m2/s", "nonneg", "the full-vehicle observer's road_weight, per "
                             "corner (0: road_weight)", limits=(0.0, 1.0)),  # as road_weight
    "car_model_error_weight": Field("N2/s", "nonneg", "the full-vehicle observer's "
                                    "model_error_weight, per corner (0: model_error_weight)",
                                    limits=(0.0, 1e6)),  # as model_error_weight
}


@dataclass(frozen=True)
class DesignSettings:
    """The settings of one observer design; the defaults reproduce the paper-style design."""

    alpha: float = 10.0  # 1/s, decay rate of eqs 17-19 (the paper's 10, section 4.3)
    radius: float = 300.0  # rad/s, pole disk of continuous designs (cosim.design.lmi)
    formulation: str = "separate"  # continuous: road and sensor noise as separate channels
    performance: str = "force"  # continuous: weight the error of F_D_hat
    time: str = "continuous"  # "continuous" or "discrete"
    sample_time: float = 0.0  # s, discrete designs; 0: the scenario's communication step
    method: str = "hinf"  # discrete: "hinf", "h2" or "mixed"
    mixed_bound: float = 1.5  # mixed: H-inf bound as a multiple of the best H-inf norm
    decay: float = 0.0  # 1/s, discrete: every error mode |z| <= e^(-decay Ts); 0: stable
    road_weight: float = 2e-4  # m^2/s, intensity of the road velocity (white)
    model_error_weight: float = 0.0  # N^2/s, intensity of the F_ER model error (white)
    bias_weight: float = 1e-4  # m^2/s^5, intensity of each sensor offset's random walk
    robust_duty: float = 0.0  # 1, one gain: decay also at the damper slope up to this duty
    predict_substep: float = 0.0  # s, prediction sub-step; 0: the nonlinear force held
    schedule_points: int = 1  # duty schedule points over [0, 1]; 1: one gain
    damper_lag: str = "force"  # observer model: "force" (eq 4) or "field"
    force_lag: float = DEFAULT_FORCE_LAG  # s, F_ER lag with damper_lag = "field"
    filter_cutoff: float = 0.0  # Hz, modelled anti-alias filter; 0: none
    filter_damping: float = BUTTERWORTH  # 1, its damping ratio
    bias_states: bool = False  # one offset state per accelerometer
    car_road_weight: float = 0.0  # m^2/s, the full-vehicle observer's; 0: road_weight
    car_model_error_weight: float = 0.0  # N^2/s, the full-vehicle observer's; 0: the above

    @property
    def structure(self) -> ObserverStructure:
        """The observer's model these settings ask for."""
        return ObserverStructure(damper_lag=self.damper_lag, force_lag=self.force_lag,
                                 filter_cutoff=self.filter_cutoff,
                                 filter_damping=self.filter_damping,
                                 bias_states=self.bias_states)

    def for_step(self, step: float) -> DesignSettings:
        """The settings with a discrete sample_time of 0 resolved to the given step."""
        if self.time == "discrete" and self.sample_time == 0.0:
            return replace(self, sample_time=float(step))
        return self

    def for_car(self) -> DesignSettings:
        """The settings the full-vehicle observer is designed with: its own weights where
        they are given (car_road_weight, car_model_error_weight > 0)."""
        return replace(self, road_weight=self.car_road_weight or self.road_weight,
                       model_error_weight=self.car_model_error_weight
                       or self.model_error_weight, car_road_weight=0.0,
                       car_model_error_weight=0.0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def check_value(name: str, value: Any, fail: Callable[[str, Any], None]) -> Any:
    """``value`` of setting ``name`` as its type, or ``fail(expected, value)``."""
    f = FIELDS[name]
    if f.rule == "choice":
        if value not in f.choices:
            fail(f"one of {list(f.choices)}", value)
        return str(value)
    if f.rule == "bool":
        if not isinstance(value, bool):
            fail("true or false", value)
        return value
    if f.rule == "count":
        if (not is_finite(value) or value != int(value)
                or not 1 <= value <= MAX_SCHEDULE_POINTS):
            fail(f"an integer in [1, {MAX_SCHEDULE_POINTS}]", value)
        return int(value)
    if not is_finite(value):
        fail("a finite number", value)
    if f.rule == "pos" and value <= 0.0:
        fail("a number > 0", value)
    if f.rule == "nonneg" and value < 0.0:
        fail("a number >= 0", value)
    if f.limits is not None and not f.limits[0] <= value <= f.limits[1]:
        fail(f"a number in [{f.limits[0]:g}, {f.limits[1]:g}]", value)
    return float(value)


def settings_from(values: dict[str, Any], base: DesignSettings | None = None,
                  fail: Callable[[str, str, Any], None] | None = None) -> DesignSettings:
    """DesignSettings from checked ``values`` over ``base`` (default: the defaults).

    ``fail(name, expected, got)`` raises the caller's error; the default raises ValueError.
    """
    def _fail(name: str) -> Callable[[str, Any], None]:
        def inner(expected: str, got: Any) -> None:
            if fail is not None:
                fail(name, expected, got)
            raise ValueError(f"design setting {name}: expected {expected}, got {got!r}")
        return inner

    out = dict(asdict(base or DesignSettings()))
    for name, value in values.items():
        if name not in FIELDS:
            _fail(name)(f"one of the known settings {sorted(FIELDS)}", name)
        out[name] = check_value(name, value, _fail(name))
    settings = DesignSettings(**out)
    if settings.time == "discrete" and settings.formulation == "paper":
        _fail("formulation")("'separate' with time = 'discrete' (the lumped w of eq 19 is a "
                             "continuous-time form)", settings.formulation)
    return settings


assert tuple(FIELDS) == tuple(f.name for f in fields(DesignSettings))
