"""Hosts for raw FMI calls on the FMI 3.0 FMUs and their FMI 2.0 twins (fmpy slaves whose
loggers keep every message): test_fmi3's and test_fmi3_arrays' ``host`` fixture
(tests/conftest.py) makes :class:`Host3` instances."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


class _Host:
    """An fmpy slave of an FMU (``cls``: FMU2Slave or FMU3Slave) whose logger keeps every
    message, with its variables' value references by name."""

    def __init__(self, cls: type, fmu: Path, tmp: Path, name: str) -> None:
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.s = cls(guid=self.md.guid, unzipDirectory=extract(str(fmu), str(tmp)),
                     modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)

    def refused(self, call: Any, *args: Any) -> str:
        """The message of a call refused with fmi2Error / fmi3Error."""
        self.log.clear()
        with pytest.raises(FMICallException, match="status 3"):
            call(*args)
        return self.log[-1][1]


class Host3(_Host):
    """An instantiated, initialized FMU3Slave that keeps every logged message."""

    def __init__(self, fmu: Path, tmp: Path, init: bool = True) -> None:
        super().__init__(FMU3Slave, fmu, tmp, "fmi3")

        def log(env: Any, status: int, category: bytes, message: bytes) -> None:
            self.log.append((status, message.decode()))

        self.s.instantiate(logMessage=log)
        if init:
            self.s.enterInitializationMode(startTime=0.0)
            self.s.exitInitializationMode()

    def outputs(self) -> list[float]:
        outs = [v for v in self.md.modelVariables if v.causality == "output"]
        return self.s.getFloat64([v.valueReference for v in outs],
                                 sum(math.prod(v.shape or ()) for v in outs))

    def drive(self, k: int) -> None:
        """Every Real input (an array: each element) at a value of step k inside its limits
        (a varying signal)."""
        ins = [v for v in self.md.modelVariables
               if v.causality == "input" and v.type == "Float64"]
        vals = []
        for v in ins:
            lo = float(v.min) if v.min is not None else -1.0
            hi = float(v.max) if v.max is not None else 1.0
            lo, hi = max(lo, -1.0), min(hi, 1.0)
            for _ in range(math.prod(v.shape or ())):
                vals.append((lo + hi) / 2 + 0.4 * (hi - lo) * np.sin(0.3 * k + len(vals)))
        if ins:
            self.s.setFloat64([v.valueReference for v in ins], vals)

    def steps(self, n: int, k0: int = 0, h: float = 1e-3) -> list[list[float]]:
        """n steps driven from step k0: [time, outputs...] after each."""
        out = []
        for k in range(k0, k0 + n):
            self.drive(k)
            t = self.s.getFloat64([self.vr["time"]])[0]
            self.s.doStep(t, h)
            out.append([self.s.getFloat64([self.vr["time"]])[0], *self.outputs()])
        return out

    def close(self) -> None:
        self.s.freeInstance()


class Host2(_Host):
    """The FMI 2.0 twin, with a capturing logger (for the messages to compare)."""

    def __init__(self, fmu: Path, tmp: Path) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        super().__init__(FMU2Slave, fmu, tmp, "fmi2")

        def log(env: Any, inst: Any, status: int, cat: bytes, msg: bytes) -> None:
            self.log.append((status, msg.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.s.instantiate(callbacks=cb)
