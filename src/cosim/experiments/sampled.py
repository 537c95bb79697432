"""The observer FMU alone on sampled measurements, stepped sample by sample.

:class:`ObserverStepper` runs the HinfObserver FMU (FMI 2.0 or 3.0) through fmpy, stepping
from one sample's time to the next (variable communication step). Each sample's measurements
are given before the step that ends at its time, as a rig delivers them (``input_hold`` 1:
first-order hold between samples for a continuous gain; the a posteriori correction with the
sample of t+h for a discrete one), what the offline Gauss-Seidel master does. The UDP bridge,
``cosim replay`` and the sampled experiments (an observer sample time longer than the
simulation step) use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.errors import CosimUserError, FmuError

if TYPE_CHECKING:
    from cosim.design import ObserverDesign

#: The observer's initial-state parameters, in state order.
XHAT0 = ("xhat0_z_def", "xhat0_dz_s", "xhat0_t_def", "xhat0_dz_us", "xhat0_F_ER")
#: The observer FMU's inputs.
INPUTS = ("acc_s", "acc_us", "u")


class ObserverStepper:
    """The observer FMU stepped sample by sample: ``start`` at the first, ``step`` after.

    ``input_hold`` 1 (the default) interpolates between the samples for a continuous gain;
    0 holds each sample over the step that ends at it (a measured alternative for a sensor
    chain that delays the signal; see the README's guidance for rigs).
    """

    def __init__(self, fmu: str | Path, design: ObserverDesign,
                 xhat0: tuple[float, ...] | None = None, input_hold: int = 1) -> None:
        from fmpy.fmi1 import FMICallException

        from cosim.master.standalone import StandaloneFmu

        self.params = {**_observer_parameters(design, xhat0), "input_hold": input_hold}
        self.t = math.nan
        self._fmi_error = FMICallException  # imported once: _call is on the per-sample path
        self._host = StandaloneFmu(fmu, "observer", role="observer", error=FmuError,
                                   required=("acc_s", "acc_us", "u", "F_D_hat"),
                                   status_logging=True, log_lines=5, versions=("2.0", "3.0"))
        self.path, self.md, self.vars = self._host.path, self._host.md, self._host.vars
        self.log = self._host.log  # the FMU's last warnings and errors
        #: {input: (min, max)}: the FMU's declared limits of its inputs
        self.limits = {n: _limits(self.vars[n]) for n in INPUTS}
        self._in = [self.vars[n].valueReference for n in INPUTS]
        self._out = [self.vars["F_D_hat"].valueReference]
        self._fmu = self._host.binding  # FMI 2.0 or 3.0 (cosim.master.fmi_versions)

    def start(self, t0: float, acc_s: float, acc_us: float, u: float) -> float:
        """(Re)initialise at the first sample's time with its inputs; return F_D_hat(t0)."""
        fmu = self._fmu
        if self._host.started:
            self._call("reset", fmu.fmu.reset)
        self._call("setup", fmu.setup, t0, None)
        for v, values, _ in fmu.parameter_sets(self.params, self._value):
            self._set(v, values)
        self._call("enter_init", fmu.enter_init)
        self._call("set_real", fmu.set_real, self._in, [acc_s, acc_us, u])
        self._call("exit_init", fmu.fmu.exitInitializationMode)
        self._host.started = True
        self.t = t0
        return self._call("get_real", fmu.get_real, self._out)[0]

    def step(self, t: float, acc_s: float, acc_us: float, u: float) -> float:
        """Step from the previous sample's time to ``t`` with this sample; return F_D_hat(t)."""
        fmu = self._fmu
        self._call("set_real", fmu.set_real, self._in, [acc_s, acc_us, u])
        self._call("do_step", fmu.do_step, self.t, t - self.t)
        self.t = t
        return self._call("get_real", fmu.get_real, self._out)[0]

    def close(self) -> None:
        """Terminate and free the instance, remove the extracted files (safe twice)."""
        self._fmu = None  # a call after this is an error, never one into a freed library
        self._host.close()

    def __enter__(self) -> ObserverStepper:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _value(self, kind: str | None, value: float, name: str) -> float | int:
        """A parameter value as its variable's type takes it (``name`` in the error)."""
        from cosim.master.system import fmi_integer, fmi_real

        what = f"{self.path.name}: {name}"
        return fmi_integer(value, what) if kind == "integer" else fmi_real(value, what)

    def _set(self, v: Any, values: list[float | int]) -> None:
        """Set variable ``v`` (an FMI 3.0 array: all its elements) to ``values``."""
        if self._fmu.KINDS.get(v.type) == "integer":
            self._call("set_integer", self._fmu.set_integer, [v.valueReference], values)
        else:
            self._call("set_real", self._fmu.set_real, [v.valueReference], values)

    def _call(self, role: str, fn: Any, *args: Any) -> Any:
        """``fn(*args)``, the call of the FMI function of ``role`` ("set_real")."""
        try:
            return fn(*args)
        except self._fmi_error:
            why = self.log[-1] if self.log else "no log message"
            self.log.clear()
            raise FmuError(f"{self.path.name}: {self._fmu.name(role)} failed at "
                           f"t = {self.t:.6g} s: {why}") from None


def _limits(v: Any) -> tuple[float, float]:
    """(min, max) of a model-description variable (fmpy keeps them as text)."""
    return (-math.inf if v.min is None else float(v.min),
            math.inf if v.max is None else float(v.max))


def input_limits() -> dict[str, tuple[float, float]]:
    """{input: (min, max)} of the shipped observer's declaration (``variables.toml``)."""
    from cosim.experiments.scenario import fmu_limits

    return {n: fmu_limits("observer")[n] for n in INPUTS}


def observer_parameters(design: ObserverDesign, algorithm: str = "gauss-seidel"
                        ) -> dict[str, float | int]:
    """HinfObserver parameters of a design: its model (Table 1), gain, structure and design
    step, and the input hold.

    ``algorithm`` "gauss-seidel" (or a rig: each sample arrives before its step) takes the
    first-order hold (input_hold = 1); "jacobi" holds each sample over its step (0).
    """
    return {**design.params.model_values(), **design.fmu_parameters(),
            "input_hold": 1 if algorithm == "gauss-seidel" else 0}


def _observer_parameters(design: ObserverDesign, xhat0: tuple[float, ...] | None
                         ) -> dict[str, float | int]:
    # samples arrive at the end of each step, as under Gauss-Seidel: first-order hold
    out = observer_parameters(design, "gauss-seidel")
    if xhat0 is not None:
        out.update(zip(XHAT0, (float(x) for x in xhat0), strict=True))
    return out


def estimate(stepper: ObserverStepper, time: np.ndarray, acc_s: np.ndarray,
             acc_us: np.ndarray, u: np.ndarray,
             where: Callable[[int], str] | None = None) -> np.ndarray:
    """F_D_hat at every sample: start at the first, then one step per sample's dt.

    ``where(k)`` names sample k (file and row) in the error of an FMU call that fails on it;
    the error is then a :class:`CosimUserError` starting with that name.
    """
    out = np.empty(len(time))
    k = 0
    try:
        out[0] = stepper.start(time[0], acc_s[0], acc_us[0], u[0])
        for k in range(1, len(time)):
            out[k] = stepper.step(time[k], acc_s[k], acc_us[k], u[k])
    except CosimUserError as exc:
        if where is None:
            raise
        raise CosimUserError(f"{where(k)}: {exc}") from None
    return out
