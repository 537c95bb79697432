"""The verified observer design record and its exact JSON round trip.

A design is made by :mod:`cosim.design.lmi` (continuous time) or :mod:`cosim.design.discrete`
(a discrete-time a posteriori gain at a sample time). Either way the record holds the gain
``L`` as the HinfObserver FMU takes it (its ``L_*`` parameters): the continuous gain, or the
discrete gain K divided by the sample time (K = Ts L), so that L keeps the units of a
continuous gain. A discrete design with a duty schedule also holds the gain of every point
(``schedule_L``, ``L`` being the first) and their duties. A record read back is verified
again; one that fails is refused. :class:`JsonRecord` is that round trip, which the
full-vehicle record (:mod:`cosim.design.car_record`) shares.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np

from cosim.data.output import write_text
from cosim.data.shape import read_json
from cosim.design.observer_model import (
    all_gain_names,
    gain_names,
    point_gain_names,
    schedule_gain_names,
)
from cosim.design.settings import MAX_SCHEDULE_POINTS, DesignSettings, settings_from
from cosim.errors import RecordError
from cosim.forwarding import forwarded
from cosim.vehicle.params import Parameters

RECORD_VERSION = 3


class JsonRecord:
    """The JSON round trip of a verified design record (:class:`ObserverDesign`,
    :class:`cosim.design.car_record.CarObserverDesign`): written with full precision (the
    round trip is exact), read back and verified again. A record class names what it is
    (``WHAT``, for messages) and gives ``to_dict``, ``_read`` (the record of a JSON value,
    not verified) and ``_check`` (verify it, or raise)."""

    WHAT = "design record"

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def to_json(self, path: str | Path | None = None) -> str:
        """Serialise to JSON (floats written with full precision: the round trip is exact)."""
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            write_text(path, text + "\n", what=self.WHAT)
        return text

    @classmethod
    def _read(cls, data: Any, source: str) -> Self:
        raise NotImplementedError

    def _check(self) -> None:
        raise NotImplementedError

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>", *, reverify: bool = True) -> Self:
        """Rebuild a record and verify it again (a record that fails is refused).

        ``reverify=False`` is for a record this package verified itself and kept with a
        digest of its content (the design caches, :mod:`cosim.design.cache`)."""
        design = cls._read(data, source)
        if reverify:
            design._check()
        return design

    @classmethod
    def from_json(cls, path: str | Path) -> Self:
        """Read a record written by :meth:`to_json` (re-verified)."""
        return cls.from_dict(read_json(path, cls.WHAT, RecordError), str(path))


@dataclass(frozen=True)
class ObserverDesign(JsonRecord):
    """A verified observer design. Arrays are read-only; build new designs, never edit one."""

    L: np.ndarray  # n x 2 gain (FMU convention: continuous L, or K / sample_time)
    P: np.ndarray  # n x n Lyapunov matrix of the LMIs, physical coordinates
    gamma: float  # H-infinity bound of the LMIs (nan when the method bounds none)
    poles: np.ndarray  # eigenvalues of A - L C (continuous) or (I - K C) e^(A Ts) (discrete)
    hinf_norm: float  # H-infinity norm from w to the design's own performance output
    hinf_force: float  # H-infinity norm from w to the damper-force error F_D_hat - F_D
    solver: str  # solver name
    solver_status: str  # cvxpy status
    solve_time: float  # s, wall time of the solve (compile included)
    params: Parameters  # parameter set the design was made for
    settings: DesignSettings = field(default_factory=DesignSettings)  # sample_time resolved
    h2_force: float = math.nan  # N, RMS force error for the design's noise model (discrete)
    verified: bool = field(default=True)  # always True: unverified designs are never returned
    #: a duty schedule (schedule_points >= 2): the duties of its points, their gains (FMU
    #: convention, point 0 is L) and their H-infinity bounds (hinf, mixed); empty otherwise
    schedule_duty: np.ndarray = field(default_factory=lambda: np.zeros(0))
    schedule_L: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    schedule_gamma: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        for name in ("L", "P", "poles", "schedule_duty", "schedule_L", "schedule_gamma"):
            arr = np.array(getattr(self, name), copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    # the settings most reports name
    alpha = forwarded("settings.alpha")
    radius = forwarded("settings.radius")
    formulation = forwarded("settings.formulation")
    performance = forwarded("settings.performance")

    @property
    def discrete(self) -> bool:
        return self.settings.time == "discrete"

    @property
    def sample_time(self) -> float:
        """s, the sample time of a discrete design; 0 for a continuous one."""
        return self.settings.sample_time if self.discrete else 0.0

    def label(self) -> str:
        """A short name: 'continuous separate/force, alpha 10, radius 300' or 'discrete hinf
        at 5 ms' (with the structure's additions to eq 7)."""
        s = self.settings
        st = s.structure
        extra = [n for n, on in (("field lag", st.damper_lag == "field"),
                                 (f"{st.filter_cutoff:g} Hz filter", st.filter),
                                 ("offsets", st.bias_states)) if on]
        tail = f" (+ {', '.join(extra)})" if extra else ""
        if not self.discrete:
            return (f"continuous {s.formulation}/{s.performance}, alpha {s.alpha:g}, radius "
                    f"{s.radius:g}{tail}")
        sched = (f", scheduled on {s.schedule_points} duties" if s.schedule_points >= 2
                 else "")
        return f"discrete {s.method} at {1e3 * s.sample_time:g} ms{sched}{tail}"

    @property
    def scheduled(self) -> bool:
        """True for a discrete design with a duty schedule (several gains)."""
        return self.discrete and self.settings.schedule_points >= 2

    def gains(self) -> np.ndarray:
        """The gains of the schedule's points (k x n x 2; one point: L)."""
        return self.schedule_L if self.scheduled else self.L[None, :, :]

    def fmu_parameters(self) -> dict[str, float | int]:
        """The HinfObserver parameters of this design: every gain (absent rows and points 0),
        the structure, the design step, the prediction's sub-step and the duty schedule
        (without the Table 1 values and initial states)."""
        names = gain_names(self.settings.structure)
        gains = dict.fromkeys(all_gain_names(), 0.0)
        gains.update(dict.fromkeys(schedule_gain_names(), 0.0))
        gains.update(zip(names, self.L.ravel().tolist(), strict=True))
        duties = [0.0] * MAX_SCHEDULE_POINTS
        if self.scheduled:
            for k, gain in enumerate(self.schedule_L[1:], start=2):
                gains.update(zip(point_gain_names(names, k), gain.ravel().tolist(),
                                 strict=True))
            duties[:len(self.schedule_duty)] = self.schedule_duty.tolist()
        discrete = self.discrete
        return {**gains, **self.settings.structure.fmu_parameters(),
                "design_step": float(self.sample_time),
                "predict_substep": float(self.settings.predict_substep) if discrete else 0.0,
                "schedule_points": len(self.schedule_duty) if self.scheduled else 1,
                **{f"schedule_u{k}": u for k, u in enumerate(duties, start=1)},
                "bank_size": 1}

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": RECORD_VERSION,
            "L": self.L.tolist(),
            "P": self.P.tolist(),
            "gamma": _number_or_none(self.gamma),
            "poles": [[float(z.real), float(z.imag)] for z in self.poles],
            "hinf_norm": self.hinf_norm,
            "hinf_force": self.hinf_force,
            "h2_force": _number_or_none(self.h2_force),
            "solver": self.solver,
            "solver_status": self.solver_status,
            "solve_time": self.solve_time,
            "settings": self.settings.to_dict(),
            "params": self.params.to_dict(),
            "verified": self.verified,
            **({"schedule": {"duty": self.schedule_duty.tolist(),
                             "L": self.schedule_L.tolist(),
                             "gamma": self.schedule_gamma.tolist()}} if self.scheduled else {}),
        }

    @classmethod
    def _read(cls, data: Any, source: str) -> ObserverDesign:
        """The record of ``data`` (versions 1 to 3), not verified yet."""
        if not isinstance(data, dict):
            raise RecordError(f"{source}: not a design record: expected a JSON object, got "
                              f"a {type(data).__name__}")
        return _parse(data, source)

    def _check(self) -> None:
        from cosim.design.verify import verify

        verify(self)


def solved_design(L: np.ndarray, P: np.ndarray, gamma: float, poles: np.ndarray, solver: str,
                  status: str, solve_time: float, params: Parameters, settings: DesignSettings,
                  **schedule: np.ndarray) -> ObserverDesign:
    """A solved design before its verification fills in its norms (NaN until then): the
    record :mod:`cosim.design.lmi` and :mod:`cosim.design.discrete` both make. ``schedule``:
    a duty schedule's ``schedule_duty``, ``schedule_L`` and ``schedule_gamma``."""
    return ObserverDesign(L=L, P=P, gamma=gamma, poles=poles, hinf_norm=math.nan,
                          hinf_force=math.nan, solver=solver, solver_status=status,
                          solve_time=solve_time, params=params, settings=settings, **schedule)


def _parse(data: dict[str, Any], source: str) -> ObserverDesign:
    try:
        version = data.get("version")
        if version not in (1, 2, RECORD_VERSION):
            raise RecordError(f"{source}: unsupported design record version {version!r}")
        if version == 1:  # a continuous paper-structure design of cosim 0.1
            settings = settings_from({k: data[k] for k in ("alpha", "radius", "formulation",
                                                            "performance")})
        else:
            settings = settings_from(dict(data["settings"]))
        n = len(settings.structure.state_names())
        scheduled = settings.time == "discrete" and settings.schedule_points >= 2
        sched = data.get("schedule") if scheduled else None
        if scheduled and not isinstance(sched, dict):
            raise RecordError(f"{source}: design record has no field 'schedule' (its "
                              f"settings ask for {settings.schedule_points} points)")
        k = settings.schedule_points
        extra = {} if sched is None else {
            "schedule_duty": _array(sched["duty"], (k,), source, "schedule.duty"),
            "schedule_L": _array(sched["L"], (k, n, 2), source, "schedule.L"),
            "schedule_gamma": _array(sched["gamma"], (k,) if sched["gamma"] else (0,), source,
                                     "schedule.gamma"),
        }
        return ObserverDesign(
            L=_matrix(data["L"], (n, 2), source, "L"),
            P=_matrix(data["P"], (n, n), source, "P"),
            gamma=_float_or_nan(data["gamma"]),
            poles=np.array([complex(re, im) for re, im in data["poles"]]),
            hinf_norm=float(data["hinf_norm"]),
            hinf_force=float(data["hinf_force"]),
            h2_force=_float_or_nan(data.get("h2_force")),
            solver=str(data["solver"]),
            solver_status=str(data["solver_status"]),
            solve_time=float(data["solve_time"]),
            settings=settings,
            params=Parameters.from_dict(data["params"], source),
            verified=bool(data["verified"]),
            **extra,
        )
    except KeyError as exc:
        raise RecordError(f"{source}: design record has no field {exc}") from None
    except (TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise RecordError(f"{source}: malformed design record ({exc})") from None


def _number_or_none(x: float) -> float | None:
    """JSON has no NaN: a quantity a design does not have is written as null."""
    return None if math.isnan(x) else x


def _float_or_nan(x: Any) -> float:
    return math.nan if x is None else float(x)


def _matrix(value: Any, shape: tuple[int, int], source: str, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise RecordError(f"{source}: field {name} must be a finite {shape[0]}x{shape[1]} matrix")
    return arr


def _array(value: Any, shape: tuple[int, ...], source: str, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise RecordError(f"{source}: field {name} must be finite numbers of shape "
                          f"{'x'.join(map(str, shape))}")
    return arr
