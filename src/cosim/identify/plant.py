"""The package's own plant (the QoVPlant FMU) stepped over a recording's road and duty.

The identification simulates the quarter car as the rig moves it: the road displacement under
the wheel (the rig actuator's position) and the duty drive the QoVPlant FMU, and its damper
force, deflection and accelerations are compared with the measured ones. The FMU integrates its
road from the road velocity held over each step (``road_input`` 1), so the recorded road,
linear between samples, is reproduced exactly by the velocity (z_r[k] - z_r[k-1]) / dt held
over the step that ends at sample k; the duty of sample k is held over that step too, as the
co-simulation master's Gauss-Seidel order gives it (the sample at the end of each step).

One FMU instance is loaded once and reset for every simulation; its fmi2SetReal, fmi2DoStep and
fmi2GetReal are called through ctypes with ready-made arguments (about 6 us a sample for the
tanh damper, 30 us for the stiff hysteretic ones).
"""

from __future__ import annotations

import ctypes
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import CosimUserError

#: The plant outputs a simulation returns, in column order (the clean accelerations: the
#: measured ones are compared with the model's without noise).
OUTPUTS = ("F_D", "z_def", "acc_s_clean", "acc_us_clean")

_SETTER = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                           ctypes.c_void_p)
_STEPPER = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                            ctypes.c_int)


class SimulationError(CosimUserError):
    """The plant FMU refused a parameter set or failed during a step."""


class PlantSimulator:
    """QoVPlant over given samples: ``run(parameters, time, z_r, u)`` -> outputs (n x 4)."""

    def __init__(self, fmu: str | Path) -> None:
        from fmpy import extract, read_model_description

        from cosim.master.cosimulation import fmu_callbacks, unzip_folder
        from cosim.master.slave import FMU2Instance

        self.path = Path(fmu)
        try:
            md = read_model_description(str(self.path), validate=False)
            self._dir = extract(str(self.path), unzipdir=unzip_folder())
        except Exception as exc:  # fmpy raises bare Exceptions for bad archives
            raise SimulationError(f"{self.path}: cannot read the plant FMU ({exc})") from None
        self.vars = {v.name: v for v in md.modelVariables}
        self._fmu: Any = FMU2Instance(guid=md.guid, unzipDirectory=self._dir,
                                   modelIdentifier=md.coSimulation.modelIdentifier,
                                   instanceName="identify")
        # the FMU's messages (a refused parameter set) go to this log, not the terminal: the
        # fit tries such sets and steps back; an error quotes the last one
        self.log: deque[str] = deque(maxlen=20)
        self._callbacks, self._log_id = fmu_callbacks(self.log)
        self._fmu.instantiate(callbacks=self._callbacks, loggingOn=False)
        fns = {k: ctypes.cast(v, ctypes.c_void_p).value for k, v in self._fmu._functions.items()}
        self._set = _SETTER(fns["fmi2SetReal"])
        self._get = _SETTER(fns["fmi2GetReal"])
        self._step = _STEPPER(fns["fmi2DoStep"])
        self._in = (ctypes.c_uint * 2)(*(self.vars[n].valueReference for n in ("dz_r", "u")))
        self._out = (ctypes.c_uint * len(OUTPUTS))(*(self.vars[n].valueReference
                                                     for n in OUTPUTS))
        self._started = False

    def run(self, parameters: Mapping[str, float | int], time: np.ndarray, z_r: np.ndarray,
            u: np.ndarray) -> np.ndarray:
        """The plant at rest at the first sample (on its road height), then stepped to every
        sample; returns the :data:`OUTPUTS` at each sample. Raises
        :class:`SimulationError` when the FMU refuses the parameters or fails."""
        from fmpy.fmi1 import FMICallException

        fmu = self._fmu
        n = len(time)
        dz_r = np.zeros(n)
        dz_r[1:] = np.diff(z_r) / np.diff(time)
        out = np.empty((n, len(OUTPUTS)))
        try:
            if self._started:
                fmu.reset()
            fmu.setupExperiment(startTime=float(time[0]))
            for name, value in {"road_input": 1, **parameters}.items():
                v = self.vars[name]
                if v.type == "Integer":
                    fmu.setInteger([v.valueReference], [int(value)])
                else:
                    fmu.setReal([v.valueReference], [float(value)])
            fmu.enterInitializationMode()
            fmu.setReal([self.vars["z_r"].valueReference, self._in[0], self._in[1]],
                        [float(z_r[0]), 0.0, float(u[0])])
            fmu.exitInitializationMode()
            self._started = True
        except FMICallException as exc:
            raise SimulationError(f"{self.path.name}: the plant refused the parameters "
                                  f"({self._last(exc)})") from None
        self._loop(out, time, dz_r, np.asarray(u, dtype=float))
        return out

    def _loop(self, out: np.ndarray, time: np.ndarray, dz_r: np.ndarray, u: np.ndarray) -> None:
        c = ctypes.c_void_p(self._fmu.component)
        setr, getr, step = self._set, self._get, self._step
        ivr, ovr, no = self._in, self._out, len(OUTPUTS)
        inbuf = (ctypes.c_double * 2)()
        base = out.ctypes.data
        t = time.tolist()
        if getr(c, ovr, no, base):
            raise SimulationError(f"{self.path.name}: fmi2GetReal failed at t = {t[0]:.6g} s")
        for k, (dz, uk) in enumerate(zip(dz_r.tolist(), u.tolist(), strict=True)):
            if k == 0:
                continue
            inbuf[0], inbuf[1] = dz, uk
            if (setr(c, ivr, 2, inbuf) or step(c, t[k - 1], t[k] - t[k - 1], 1)
                    or getr(c, ovr, no, base + 8 * no * k)):
                why = self._last("no message")
                hint = ("; dz_r is the recording's z_r differentiated: check the z_r column "
                        "there") if "dz_r" in why else ""
                raise SimulationError(f"{self.path.name}: the plant failed in the step to "
                                      f"t = {t[k]:.6g} s ({why}){hint}")

    def _last(self, default: object) -> str:
        """The FMU's last error message (or ``default``)."""
        from cosim.master.cosimulation import last_error

        return last_error(self.log, str(default))

    def close(self) -> None:
        """Free the instance and remove the extracted files (safe twice)."""
        from cosim.master.cosimulation import free_instance

        if self._fmu is None:
            return
        fmu, self._fmu = self._fmu, None
        free_instance(fmu, started=self._started, log_id=self._log_id, extracted=self._dir)

    def __enter__(self) -> PlantSimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
