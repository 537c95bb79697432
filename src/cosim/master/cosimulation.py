"""A generic FMI 2.0 co-simulation master on fmpy: fixed step, Gauss-Seidel or Jacobi.

A :class:`System` names FMU instances (path and parameter values), connections by variable
name (``"road.z_r -> plant.z_r"``), the variables to record, and start, stop and step. The
master knows nothing about what the FMUs model.

- **Gauss-Seidel** (default): instances step in the topological order of the connection
  graph; an instance's inputs come from outputs already advanced in this macro step when
  their source stepped before it. A loop through an instance without direct feedthrough (no
  output depends on an input, by its ModelStructure: a sampled controller) is not algebraic:
  that instance steps before the others of the loop, on the outputs of t_k. Any other cycle
  is reported by name.
- **Jacobi**: every input over [t_k, t_k+1) is the source's output at t_k (what libcosim
  does); cycles are allowed.

Loading uses fmpy (``read_model_description``, ``extract``, ``FMU2Slave`` as
:class:`~cosim.master.slave.FMU2Instance`); each FMU file is
extracted once per process. The inner loop calls the bare FMI functions through ctypes with
preallocated arrays: per instance and step, one fmi2SetReal, one fmi2DoStep and one
fmi2GetReal, on two fixed scratch rows (the values at t_k and at t_k+1), so every argument is
a ctypes object made once. The columns are laid out so that each instance's input values are
adjacent where possible; then fmi2SetReal reads them in place (no copies). The macro step is
generated as straight-line Python for the plan (``_Plan.compile_steps``), so no per-instance
loop remains; after it, the t_k+1 row is copied into the result buffer.

Any status of fmi2Discard or worse raises :class:`CosimError` naming the instance, the FMI
function, the time and the FMU's last log lines; the results up to the failing step ride on
the exception. Every instance is terminated and freed on every path.
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import math
import os
import shutil
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from cosim.errors import CosimUserError, FmuError
from cosim.master import native
from cosim.master.results import SimulationResult
from cosim.master.slave import FMU2Instance

ALGORITHMS = ("gauss-seidel", "jacobi")
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_LOG_LINES = 20  # last FMU log lines kept per instance for error reports
_PROGRESS_EVERY = 500  # macro steps between progress-bar updates


class CosimError(FmuError):
    """A co-simulation failed. Carries the instance, function, time, log and partial results."""

    def __init__(
        self,
        message: str,
        *,
        instance: str = "",
        function: str = "",
        time: float = math.nan,
        log: Sequence[str] = (),
        result: SimulationResult | None = None,
        interrupted: bool = False,
    ) -> None:
        super().__init__(message)
        self.interrupted = interrupted  # stopped by Ctrl-C, not by an FMU
        self.instance = instance
        self.function = function
        self.time = time
        self.log = list(log)
        self.result = result


class SystemDefinitionError(CosimUserError):
    """The system description is invalid (unknown instance, variable, cycle, ...)."""


@dataclass(frozen=True)
class Component:
    """One FMU instance: a name, the FMU file, and parameter start values by variable name."""

    name: str
    path: Path
    parameters: Mapping[str, float | int | bool] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``src.var -> dst.var``: an output of one instance feeds an input of another."""

    src: str
    src_var: str
    dst: str
    dst_var: str

    @classmethod
    def parse(cls, text: str) -> Connection:
        try:
            left, right = (s.strip() for s in text.split("->"))
            src, src_var = left.split(".", 1)
            dst, dst_var = right.split(".", 1)
        except ValueError:
            raise SystemDefinitionError(
                f"connection {text!r} is not 'instance.var -> instance.var'"
            ) from None
        return cls(src.strip(), src_var.strip(), dst.strip(), dst_var.strip())

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


@dataclass(frozen=True)
class System:
    """A co-simulation: instances, connections, recorded variables and the time grid."""

    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    record: tuple[str, ...]
    start: float
    stop: float
    step: float

    @classmethod
    def build(
        cls,
        components: Iterable[Component],
        connections: Iterable[str | Connection],
        record: Iterable[str],
        *,
        start: float = 0.0,
        stop: float,
        step: float,
    ) -> System:
        conns = tuple(c if isinstance(c, Connection) else Connection.parse(c) for c in connections)
        return cls(tuple(components), conns, tuple(record), float(start), float(stop), float(step))

    @property
    def n_steps(self) -> int:
        n = (self.stop - self.start) / self.step
        return round(n) if abs(n - round(n)) < 1e-9 * max(1.0, n) else math.floor(n)


def simulate(
    system: System, algorithm: str = "gauss-seidel", progress: bool | None = None,
    engine: str = "auto",
) -> SimulationResult:
    """Load, run and free ``system``; return the recorded result.

    ``progress`` None shows a progress bar on stderr for runs longer than about a second
    when stderr is a terminal. ``engine``: see :class:`CoSimulation`.
    """
    with CoSimulation(system, algorithm, engine) as cosim:
        return cosim.run(progress=progress)


class CoSimulation:
    """A loaded system that can be run (and re-run after fmi2Reset) several times.

    ``engine`` "native" steps in the compiled loop (:mod:`cosim.master.native`), "python"
    in the generated Python loop, "auto" (the default) natively when the loop can be built
    (a C compiler is there). Both make the same FMI calls: the results are bit for bit equal.
    """

    def __init__(self, system: System, algorithm: str = "gauss-seidel",
                 engine: str = "auto") -> None:
        if algorithm not in ALGORITHMS:
            raise SystemDefinitionError(
                f"algorithm must be one of {list(ALGORITHMS)}, got {algorithm!r}"
            )
        self.engine = _engine(engine)
        _check_grid(system)
        self.system = system
        self.algorithm = algorithm
        self._slaves: list[_Slave] = []
        try:
            for comp in system.components:
                self._slaves.append(_Slave(comp))
            self._plan = _Plan(system, self._slaves, algorithm)
        except BaseException:
            self.close()
            raise
        self._runs = 0

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Terminate and free every instance (safe to call twice)."""
        for slave in self._slaves:
            slave.free()
        self._slaves = []

    def run(
        self,
        progress: bool | None = None,
        on_step: Callable[[int, float], None] | None = None,
        parameters: Mapping[str, Mapping[str, float | int | bool]] | None = None,
    ) -> SimulationResult:
        """Initialise every instance and run from start to stop.

        ``on_step(k, t)`` is called after each macro step (used by real-time pacing).
        ``parameters`` ({instance: {variable: value}}) override the components' parameter
        values for this run only; a second run resets the instances (fmi2Reset) first.
        """
        if not self._slaves:
            raise CosimError("co-simulation is closed")
        if self._runs:
            for slave in self._plan.order:
                slave.reset()
        self._runs += 1
        plan = self._plan
        sysm = self.system
        overrides = parameters or {}
        unknown = set(overrides) - {s.name for s in plan.order}
        if unknown:
            raise SystemDefinitionError(f"parameters for unknown instances {sorted(unknown)}")
        for slave in plan.order:
            slave.override(overrides.get(slave.name, {}))
        buf = _result_buffer(sysm, plan.n_cols)
        t0 = time.perf_counter()
        done = [-1]  # the last complete row of buf: -1, then 0 after initialisation, ... n
        try:
            plan.initialise(sysm)
            plan.get_all(buf, sysm.start)
            done[0] = 0
            self._loop(buf, progress, on_step, done)
        except CosimError as exc:
            exc.result = plan.result(
                buf, done[0], self.algorithm, time.perf_counter() - t0, complete=False
            )
            for slave in plan.order:
                slave.terminate_quietly()
            raise
        for slave in plan.order:
            slave.terminate()
        return plan.result(buf, done[0], self.algorithm, time.perf_counter() - t0, complete=True)

    def _loop(
        self,
        buf: np.ndarray,
        progress: bool | None,
        on_step: Callable[[int, float], None] | None,
        done: list[int],
    ) -> None:
        """Steps 0 ... n - 1; ``done[0]`` is the last complete row, whatever stops the loop."""
        sysm = self.system
        n, h, start = sysm.n_steps, sysm.step, sysm.start
        if self.engine == "native":
            run_steps = self._plan.native_steps(buf, start, h, done)
        else:
            run_steps = self._plan.compile_steps(buf, start, h, done)
        bar = _progress_bar(n, progress)
        chunk = 1 if on_step is not None else _PROGRESS_EVERY
        try:
            for k0 in range(0, n, chunk):
                k1 = min(k0 + chunk, n)
                run_steps(k0, k1)
                if on_step is not None:
                    on_step(k0, start + k1 * h)
                if bar is not None:
                    bar.update(k1 - k0)
        except KeyboardInterrupt:
            t = start + done[0] * h
            raise CosimError(f"interrupted at t = {t:g} s", time=t, interrupted=True) from None
        finally:
            if bar is not None:
                bar.close()


# --------------------------------------------------------------------------- internals


class _Slave:
    """One instantiated FMU: fmpy for the life cycle, bare ctypes functions for the loop."""

    def __init__(self, comp: Component) -> None:
        self.name = comp.name
        self.path = Path(comp.path)
        self.log: deque[str] = deque(maxlen=_LOG_LINES)
        md, unzipdir = _extracted(self.path, comp.name)
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.base_parameters = dict(comp.parameters)
        self.override({})
        self._callbacks, self._log_id = fmu_callbacks(self.log)
        self._fmu = FMU2Instance(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=comp.name,
        )
        self.state = "loaded"
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=False)
            status_cats = [c.name for c in md.logCategories if c.name.startswith("logStatus")]
            if status_cats:  # warnings and errors only: per-call logging costs ~1 us a call
                self._fmu.setDebugLogging(True, status_cats)
        except Exception:
            self._fmu.freeLibrary()
            raise CosimError(
                f"instance {self.name}: fmi2Instantiate failed; last log: {self.last_log()}",
                instance=self.name,
                function="fmi2Instantiate",
                log=self.log,
            ) from None
        self.state = "instantiated"
        fns = self._fmu._functions
        # The bare C functions without argtypes: called with ready-made ctypes objects only,
        # so ctypes converts nothing per call (0.4 instead of 0.7 us a call here).
        self.component = ctypes.c_void_p(self._fmu.component)
        self.set_real = _untyped(fns["fmi2SetReal"])
        self.get_real = _untyped(fns["fmi2GetReal"])
        self.do_step = _untyped(fns["fmi2DoStep"])
        self.functions = {  # the addresses, for the compiled loop
            key: ctypes.cast(fns[name], ctypes.c_void_p).value or 0 for key, name in
            (("set_real", "fmi2SetReal"), ("do_step", "fmi2DoStep"), ("get_real", "fmi2GetReal"))
        }

    def variable(self, name: str, causalities: tuple[str, ...], what: str) -> Any:
        v = self.vars.get(name)
        if v is None:
            raise SystemDefinitionError(
                f"instance {self.name} ({self.path.name}) has no variable {name!r} ({what})"
            )
        if v.causality not in causalities:
            raise SystemDefinitionError(
                f"{self.name}.{name} is a {v.causality}, not a {' or '.join(causalities)} ({what})"
            )
        if v.type != "Real":
            raise SystemDefinitionError(
                f"{self.name}.{name} is {v.type}; only Real variables can be "
                f"connected or recorded ({what})"
            )
        return v

    def last_log(self) -> str:
        return " | ".join(self.log) if self.log else "(no log lines)"

    def call(self, function: str, fn: Callable[..., Any], *args: Any, t: float = math.nan) -> Any:
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self._error(function, exc.status, t) from None

    def check(self, function: str, status: int, t: float) -> None:
        if status >= 2:
            raise self._error(function, status, t)

    def _error(self, function: str, status: int, t: float) -> CosimError:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        return CosimError(
            f"instance {self.name} ({self.path.name}): {function} returned fmi2{label} at "
            f"t = {t:.6g} s; last log: {self.last_log()}",
            instance=self.name,
            function=function,
            time=t,
            log=self.log,
        )

    def override(self, values: Mapping[str, float | int | bool]) -> None:
        """Parameter values of the next run: the component's, updated with ``values``."""
        params = {**self.base_parameters, **values}
        for pname in params:
            v = self.vars.get(pname)
            if v is None or v.causality not in ("parameter", "input"):
                raise SystemDefinitionError(
                    f"instance {self.name} ({self.path.name}) has no parameter {pname!r}"
                )
        self.parameters = params

    def setup(self, start: float, stop: float) -> None:
        fmu = self._fmu
        self.call("fmi2SetupExperiment", fmu.setupExperiment, None, start, stop, t=start)
        for name, value in self.parameters.items():
            self._set_start(name, value, start)
        self.call("fmi2EnterInitializationMode", fmu.enterInitializationMode, t=start)
        self.state = "initialising"

    def _set_start(self, name: str, value: float | int | bool, t: float) -> None:
        v = self.vars[name]
        fmu = self._fmu
        if v.type == "Real":
            self.call("fmi2SetReal", fmu.setReal, [v.valueReference],
                      [fmi_real(value, f"{self.name}.{name}")], t=t)
        elif v.type in ("Integer", "Enumeration"):
            self.call("fmi2SetInteger", fmu.setInteger, [v.valueReference],
                      [fmi_integer(value, f"{self.name}.{name}")], t=t)
        elif v.type == "Boolean":
            self.call("fmi2SetBoolean", fmu.setBoolean, [v.valueReference], [bool(value)], t=t)
        else:
            raise SystemDefinitionError(f"{self.name}.{name}: cannot set a {v.type} parameter")

    def exit_init(self, t: float) -> None:
        self.call("fmi2ExitInitializationMode", self._fmu.exitInitializationMode, t=t)
        self.state = "stepping"

    def reset(self) -> None:
        self.call("fmi2Reset", self._fmu.reset)
        self.state = "instantiated"

    def terminate(self) -> None:
        if self.state in ("stepping", "initialising"):
            self.call("fmi2Terminate", self._fmu.terminate)
            self.state = "terminated"

    def terminate_quietly(self) -> None:
        try:
            self.terminate()
        except CosimError:
            self.state = "error"

    def free(self) -> None:
        if self.state == "freed":
            return
        if self.state != "loaded":
            self.terminate_quietly()
            self._fmu.freeInstance()  # fmi2FreeInstance + unload the library
        release_callbacks(self._log_id)
        self.state = "freed"


class _Plan:
    """Order, value references, buffers and copies of one system under one algorithm."""

    def __init__(self, system: System, slaves: list[_Slave], algorithm: str) -> None:
        by_name = {s.name: s for s in slaves}
        if len(by_name) != len(slaves):
            raise SystemDefinitionError("instance names must be unique")
        for c in system.connections:
            for inst in (c.src, c.dst):
                if inst not in by_name:
                    raise SystemDefinitionError(f"connection {c}: no instance named {inst!r}")
            by_name[c.src].variable(c.src_var, ("output",), f"connection {c}")
            by_name[c.dst].variable(c.dst_var, ("input",), f"connection {c}")
        drivers: dict[tuple[str, str], Connection] = {}
        for c in system.connections:
            if (c.dst, c.dst_var) in drivers:
                raise SystemDefinitionError(
                    f"input {c.dst}.{c.dst_var} is driven twice "
                    f"({drivers[c.dst, c.dst_var]} and {c})"
                )
            drivers[c.dst, c.dst_var] = c
        self.order = _order(slaves, system.connections, algorithm)
        gets: dict[str, list[str]] = {s.name: [] for s in slaves}
        for c in system.connections:
            if c.src_var not in gets[c.src]:
                gets[c.src].append(c.src_var)
        for rec in system.record:
            inst, _, var = rec.partition(".")
            if inst not in by_name or not var:
                raise SystemDefinitionError(
                    f"recorded variable {rec!r}: no instance named {inst!r}"
                )
            by_name[inst].variable(
                var,
                ("output", "local", "parameter", "calculatedParameter", "input"),
                f"record {rec}",
            )
            if var not in gets[inst]:
                gets[inst].append(var)
        self.columns = ["time"]
        self.offset: dict[str, int] = {}
        layout = _layout(self.order, gets, system.connections)
        outs = {s.name: variables for s, variables in layout}  # fmi2GetReal order = columns
        for s, variables in layout:
            for var in variables:
                self.offset[f"{s.name}.{var}"] = len(self.columns)
                self.columns.append(f"{s.name}.{var}")
        self.n_cols = len(self.columns)
        self.record = list(system.record)
        self._keep = [self.columns.index(r) for r in self.record]
        position = {s.name: i for i, s in enumerate(self.order)}
        by_name = {s.name: s for s in self.order}
        self.steps: list[_Step] = []
        for s in self.order:
            ins = [c for c in system.connections if c.dst == s.name]
            # where each input's value is read: (from the t_k+1 row?, column)
            src = [(algorithm == "gauss-seidel" and position[c.src] < position[s.name],
                    self.offset[f"{c.src}.{c.src_var}"]) for c in ins]
            self.steps.append(self._step(s, ins, src, outs[s.name], by_name))
        self.step_source = ""

    def _step(self, s: _Slave, ins: list[Connection], src: list[tuple[bool, int]],
              outs: list[str], by_name: Mapping[str, _Slave]) -> _Step:
        """The step record of one instance. When the source values of its inputs are adjacent
        in one scratch row, fmi2SetReal reads them in place (value references in that order);
        otherwise they are copied to a staging array first."""
        direct = len(set(src)) == len(src) and len({newer for newer, _ in src}) <= 1 and (
            not src or max(src)[1] - min(src)[1] == len(src) - 1
        )
        if direct:
            ins = [c for _, c in sorted(zip(src, ins, strict=True), key=lambda x: x[0])]
            src = sorted(src)
        in_vr = (ctypes.c_uint * max(len(ins), 1))(*(s.vars[c.dst_var].valueReference for c in ins))
        out_vr = (ctypes.c_uint * max(len(outs), 1))(*(s.vars[v].valueReference for v in outs))
        return _Step(
            slave=s,
            in_vr=in_vr,
            in_buf=(ctypes.c_double * max(len(ins), 1))(),
            sources=tuple(src),
            direct=direct,
            out_vr=out_vr,
            n_out=len(outs),
            out_col=self.offset[f"{s.name}.{outs[0]}"] if outs else 0,
            init_inputs=tuple((s.vars[c.dst_var].valueReference, by_name[c.src],
                               by_name[c.src].vars[c.src_var].valueReference) for c in ins),
        )

    def compile_steps(
        self, buf: np.ndarray, start: float, h: float, done: list[int]
    ) -> Callable[[int, int], None]:
        """Macro steps k0 ... k1 - 1 of this plan as straight-line Python: ``run(k0, k1)``.

        Per instance at most one fmi2SetReal, one fmi2DoStep and one fmi2GetReal, with no
        inner loops, tuple unpacking or attribute lookups per step. The FMUs read and write
        two fixed scratch rows (values at t_k and at t_k+1, swapping roles every step), so
        every argument of every call is a ctypes object made once: ctypes then converts
        nothing per call (0.4 instead of 0.7 us a call). After step k the t_k+1 row is
        copied into buffer row k + 1. ``done[0]`` is the last complete row: k1 after a call,
        k when an exception (an FMU error, an interrupt) leaves step k. The source is kept in
        ``step_source``.
        """
        ncols = self.n_cols
        scratch = np.zeros((2, ncols))
        scratch[0] = buf[0]  # the values at t_0: row k & 1 holds t_k during step k
        sbase, row_bytes = scratch.ctypes.data, ncols * 8
        env: dict[str, Any] = {
            "flat": memoryview(buf).cast("B").cast("d"), "h": h, "start": start,
            "done": done, "scratch": scratch, "tc": ctypes.c_double(start),
            "hc": ctypes.c_double(h), "one": ctypes.c_int(1),
            "mv0": memoryview(scratch[0]).cast("B").cast("d"),
            "mv1": memoryview(scratch[1]).cast("B").cast("d"),
        }
        bodies: list[list[str]] = [[], []]
        for i, st in enumerate(self.steps):
            sl = st.slave
            n_in = len(st.sources)
            env.update({
                f"sl{i}": sl, f"set{i}": sl.set_real, f"do{i}": sl.do_step,
                f"get{i}": sl.get_real, f"ib{i}": st.in_buf, f"c{i}": sl.component,
                f"ivr{i}": st.in_vr, f"nin{i}": ctypes.c_size_t(n_in), f"ovr{i}": st.out_vr,
                f"nout{i}": ctypes.c_size_t(st.n_out),
            })
            for p, body in enumerate(bodies):  # p: parity of k, the row holding t_k
                def row(newer: bool, p: int = p) -> int:
                    return 1 - p if newer else p

                if st.direct and n_in:
                    newer, col = st.sources[0]
                    env[f"iad{i}_{p}"] = ctypes.c_void_p(sbase + row(newer) * row_bytes + col * 8)
                elif n_in:
                    body += [f"ib{i}[{j}] = mv{row(newer)}[{col}]"
                             for j, (newer, col) in enumerate(st.sources)]
                    env[f"iad{i}_{p}"] = ctypes.c_void_p(ctypes.addressof(st.in_buf))
                if n_in:
                    body += [f"s = set{i}(c{i}, ivr{i}, nin{i}, iad{i}_{p})",
                             f"if s: sl{i}.check('fmi2SetReal', s, t)"]
                body += [f"s = do{i}(c{i}, tc, hc, one)",
                         f"if s: sl{i}.check('fmi2DoStep', s, t)"]
                if st.n_out:
                    env[f"oad{i}_{p}"] = ctypes.c_void_p(
                        sbase + (1 - p) * row_bytes + st.out_col * 8)
                    body += [f"s = get{i}(c{i}, ovr{i}, nout{i}, oad{i}_{p})",
                             f"if s: sl{i}.check('fmi2GetReal', s, t + h)"]
        for p, body in enumerate(bodies):
            body += [f"mv{1 - p}[0] = start + (k + 1) * h",
                     f"flat[(k + 1) * {ncols}:(k + 2) * {ncols}] = mv{1 - p}"]
        self.step_source = (
            "def run(k0, k1):\n    k = k0\n    try:\n        for k in range(k0, k1):\n"
            "            t = start + k * h\n            tc.value = t\n            if k & 1:\n"
            + "".join(f"                {line}\n" for line in bodies[1])
            + "            else:\n"
            + "".join(f"                {line}\n" for line in bodies[0])
            + "    except BaseException:\n        done[0] = k\n        raise\n"
            + "    done[0] = k1\n"
        )
        factory = f"def _factory({', '.join(env)}):\n" + "".join(
            f"    {line}\n" for line in self.step_source.splitlines()) + "    return run\n"
        namespace: dict[str, Any] = {}
        # only integers and our own identifiers reach the generated source
        exec(compile(factory, "<cosim step plan>", "exec"), namespace)
        return namespace["_factory"](**env)

    def native_steps(
        self, buf: np.ndarray, start: float, h: float, done: list[int]
    ) -> Callable[[int, int], None]:
        """Macro steps k0 ... k1 - 1 in the compiled loop: ``run(k0, k1)``, the contract of
        :meth:`compile_steps` (``done[0]`` and :class:`CosimError` on a failing call)."""
        lib = native.library()
        if lib is None:
            raise CosimError("the compiled stepping loop cannot be built (no C compiler?)")
        ncols = self.n_cols
        plans = [native.InstancePlan(
            component=st.slave.component.value or 0, **st.slave.functions,
            in_vr=tuple(st.in_vr)[:len(st.sources)],
            in_src=tuple(newer * ncols + col for newer, col in st.sources),
            out_vr=tuple(st.out_vr)[:st.n_out], out_at=ncols + st.out_col,
        ) for st in self.steps]
        steps = native.NativeSteps(lib, plans, buf, start, h)
        by_index = [st.slave for st in self.steps]

        def run(k0: int, k1: int) -> None:
            try:
                failure = steps(k0, k1)
            finally:  # also when Ctrl-C lands just before or after the call
                done[0] = steps.reached
            if failure is not None:
                t = start + failure.k * h
                by_index[failure.instance].check(
                    failure.function, failure.status,
                    t + h if failure.function == "fmi2GetReal" else t)

        return run

    def initialise(self, system: System) -> None:
        """Setup, parameters, initialization mode with inputs propagated in order, exit."""
        t = system.start
        for s in self.order:
            s.setup(t, system.stop)
        for st in self.steps:
            s = st.slave
            for dst_vr, src, src_vr in st.init_inputs:
                value = src.call("fmi2GetReal", src._fmu.getReal, [src_vr], t=t)[0]
                s.call("fmi2SetReal", s._fmu.setReal, [dst_vr], [value], t=t)
            s.exit_init(t)

    def get_all(self, buf: np.ndarray, t: float) -> None:
        """Row 0 of ``buf``: the outputs after initialisation, at time t."""
        buf[0, 0] = t
        for st in self.steps:
            if st.n_out:
                s = st.slave
                addr = ctypes.c_void_p(buf.ctypes.data + st.out_col * 8)
                s.check("fmi2GetReal", s.get_real(s.component, st.out_vr,
                                                  ctypes.c_size_t(st.n_out), addr), t)

    def result(
        self, buf: np.ndarray, k_done: int, algorithm: str, wall: float, complete: bool
    ) -> SimulationResult:
        rows = buf[: max(k_done, -1) + 1]
        # the buffer itself, viewed as structured rows of the kept columns (no copy: one
        # table in memory, the buffer's row of every column the master reads)
        names = ("time", *self.record)
        dtype = np.dtype({"names": list(names), "formats": ["f8"] * len(names),
                          "offsets": [8 * c for c in (0, *self._keep)],
                          "itemsize": 8 * rows.shape[1]})
        data = np.ndarray(shape=(rows.shape[0],), dtype=dtype, buffer=rows)
        return SimulationResult(
            data=data, algorithm=algorithm, wall_time=wall, complete=complete, steps=max(k_done, 0)
        )


class _Step(NamedTuple):
    """What one instance does in a macro step."""

    slave: _Slave
    in_vr: Any  # c_uint array: input value references, in the order the values are read
    in_buf: Any  # c_double array: staging of the input values when they are not adjacent
    sources: tuple[tuple[bool, int], ...]  # per input: (read from the t_k+1 row?, column)
    direct: bool  # the sources are adjacent in one row: fmi2SetReal reads them in place
    out_vr: Any  # c_uint array: output value references, in column order
    n_out: int
    out_col: int  # column of the first output
    init_inputs: tuple[tuple[int, _Slave, int], ...]  # (input vr, source slave, source vr)

    @property
    def copies(self) -> tuple[tuple[int, tuple[bool, int]], ...]:
        """(staging index, source) of the inputs copied before fmi2SetReal (none if direct)."""
        return () if self.direct else tuple(enumerate(self.sources))


def _layout(
    order: list[_Slave], gets: Mapping[str, list[str]], connections: Sequence[Connection]
) -> list[tuple[_Slave, list[str]]]:
    """Buffer columns: instance blocks and, in each, the variables, chosen so that the
    source values of as many instances' inputs as possible are adjacent (fmi2SetReal then
    reads them in place). Tries every block order for up to 6 instances, else keeps ``order``.
    """
    groups = [
        frozenset((c.src, c.src_var) for c in connections if c.dst == s.name) for s in order
    ]
    groups = [g for g in groups if len(g) > 1]
    perms = itertools.permutations(order) if len(order) <= 6 else iter([tuple(order)])
    best: list[tuple[_Slave, list[str]]] = [(s, list(gets[s.name])) for s in order]
    best_score = -1
    for perm in perms:
        layout = [
            (s, _block(s.name, gets[s.name], groups, perm[i - 1].name if i else None,
                       perm[i + 1].name if i + 1 < len(perm) else None))
            for i, s in enumerate(perm)
        ]
        position = {(s.name, v): j for j, (s, v) in enumerate(
            (s, v) for s, variables in layout for v in variables)}
        score = sum(
            max(position[x] for x in g) - min(position[x] for x in g) == len(g) - 1
            for g in groups
        )
        if score > best_score:
            best, best_score = layout, score
        if score == len(groups):
            break
    return best


def _block(
    name: str, variables: list[str], groups: list[frozenset[tuple[str, str]]],
    prev: str | None, nxt: str | None
) -> list[str]:
    """Variables of one instance block: those shared with the previous block first, then
    groups within the block, then unconnected ones, then those shared with the next block."""

    def key(var: str) -> tuple[int, int]:
        ranks = [(0 if any(i == prev for i, _ in g) else 3 if any(i == nxt for i, _ in g)
                  else 1, k) for k, g in enumerate(groups) if (name, var) in g]
        return min(ranks) if ranks else (2, 0)

    return sorted(variables, key=key)


def _order(slaves: list[_Slave], connections: Sequence[Connection], algorithm: str) -> list[_Slave]:
    """Topological order (Kahn, stable in declaration order); a cycle is named. Under
    Gauss-Seidel a cycle is first broken at the instances without direct feedthrough."""
    names = [s.name for s in slaves]
    out = _kahn(names, connections)
    if len(out) < len(names) and algorithm != "jacobi":
        cut = {s.name for s in slaves if not _feeds_through(s.md)}
        out = _kahn(names, [c for c in connections if c.dst not in cut])
    if len(out) < len(names):
        if algorithm == "jacobi":
            out += [n for n in names if n not in out]
        else:
            succ = _successors(names, connections)
            cycle = _find_cycle(succ, [n for n in names if n not in out])
            raise SystemDefinitionError(
                "algebraic loop: Gauss-Seidel needs an acyclic connection graph, but "
                f"{' -> '.join(cycle)} is a cycle (use the jacobi algorithm)"
            )
    return [next(s for s in slaves if s.name == n) for n in out]


def _feeds_through(md: Any) -> bool:
    """False when no output of the model description depends on an input (ModelStructure
    dependencies all empty): its outputs at t_k do not move with its inputs at t_k."""
    outputs = md.outputs or []
    return not outputs or any(u.dependencies is None or len(u.dependencies) > 0
                              for u in outputs)


def _successors(names: list[str], connections: Sequence[Connection]) -> dict[str, set[str]]:
    succ: dict[str, set[str]] = {n: set() for n in names}
    for c in connections:
        if c.src != c.dst:
            succ[c.src].add(c.dst)
    return succ


def _kahn(names: list[str], connections: Sequence[Connection]) -> list[str]:
    succ = _successors(names, connections)
    indeg = {n: 0 for n in names}
    for n in names:
        for m in succ[n]:
            indeg[m] += 1
    ready = [n for n in names if indeg[n] == 0]
    out: list[str] = []
    while ready:
        n = ready.pop(0)
        out.append(n)
        for m in sorted(succ[n], key=names.index):
            indeg[m] -= 1
            if indeg[m] == 0:
                ready.append(m)
    return out


def _find_cycle(succ: dict[str, set[str]], left: list[str]) -> list[str]:
    path = [left[0]]
    while True:
        nxt = sorted(m for m in succ[path[-1]] if m in left)[0]
        if nxt in path:
            return [*path[path.index(nxt) :], nxt]
        path.append(nxt)


def _check_grid(system: System) -> None:
    s = system
    if not all(math.isfinite(x) for x in (s.start, s.stop, s.step)):
        raise SystemDefinitionError("start, stop and step must be finite")
    if s.step <= 0 or s.stop <= s.start:
        raise SystemDefinitionError(
            f"need step > 0 and stop > start, got start={s.start:g}, "
            f"stop={s.stop:g}, step={s.step:g}"
        )
    if not s.components:
        raise SystemDefinitionError("the system has no instances")


#: An FMI 2.0 Integer is a C int: 32 bits.
FMI_INTEGER = (-(2**31), 2**31 - 1)


def fmi_integer(value: Any, what: str) -> int:
    """``value`` as an FMI Integer; refused (never wrapped by ctypes) unless it is a whole
    number in the 32-bit range. ``what`` names the variable in the error."""
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            isinstance(value, float) and not (math.isfinite(value) and value == int(value))):
        raise SystemDefinitionError(f"{what} is an Integer, got {value!r}")
    if not FMI_INTEGER[0] <= int(value) <= FMI_INTEGER[1]:
        raise SystemDefinitionError(f"{what} = {int(value)} does not fit an FMI Integer "
                                    f"({FMI_INTEGER[0]} ... {FMI_INTEGER[1]})")
    return int(value)


def fmi_real(value: Any, what: str) -> float:
    """``value`` as an FMI Real (an integer too large for a double is refused)."""
    try:
        return float(value)
    except (OverflowError, TypeError, ValueError):
        raise SystemDefinitionError(f"{what} is a Real, got {value!r:.60}") from None


def _result_buffer(system: System, n_cols: int) -> np.ndarray:
    """The buffer of every recorded row; refused, before any allocation, when it would take
    more than half of this machine's memory."""
    rows = system.n_steps + 1
    need = rows * n_cols * 8
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # not POSIX: numpy decides
        have = 0
    what = (f"a run from {system.start:g} to {system.stop:g} s in steps of {system.step:g} s "
            f"records {rows} rows x {n_cols} columns ({need / 2**30:.3g} GiB)")
    if have and need > have // 2:
        raise SystemDefinitionError(f"{what}: more than half of this machine's memory "
                                    f"({have / 2**30:.3g} GiB); shorten it or lengthen the step")
    try:
        return np.zeros((rows, n_cols))
    except MemoryError:
        raise SystemDefinitionError(f"{what}: out of memory") from None


ENGINES = ("auto", "native", "python")


def _engine(engine: str) -> str:
    """The stepping engine: "native" or "python" ("auto": native when it can be built)."""
    if engine not in ENGINES:
        raise SystemDefinitionError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    if engine == "python":
        return engine
    if native.library() is None:
        if engine == "native":
            raise SystemDefinitionError(
                "engine 'native': the compiled stepping loop cannot be built (no C compiler?)")
        return "python"
    return "native"


def _untyped(fn: Any) -> Any:
    """The same C function without argtypes: called with ready-made ctypes objects only."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(ctypes.cast(fn, ctypes.c_void_p).value)


_EXTRACTED: dict[tuple[str, int, int], tuple[Any, str]] = {}


def unzip_folder() -> str:
    """A new folder to extract an FMU into, removed at exit at the latest: its removal is
    registered before anything is unzipped, so an interrupt mid-extraction (or in the
    constructor of whatever uses it) leaves nothing behind in TMPDIR."""
    folder = tempfile.mkdtemp(prefix="cosim-fmu-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def _extracted(path: Path, name: str) -> tuple[Any, str]:
    """Model description and unzip folder of an FMU, extracted once per process."""
    try:
        st = path.stat()
    except OSError:
        raise SystemDefinitionError(f"instance {name}: FMU file {path} not found") from None
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _EXTRACTED:
        unzipdir = unzip_folder()
        try:
            md = read_model_description(str(path), validate=False)
            extract(str(path), unzipdir=unzipdir)
        except Exception as exc:  # fmpy raises bare Exceptions for bad archives
            raise SystemDefinitionError(f"instance {name}: cannot read FMU {path}: {exc}") from None
        if md.coSimulation is None:
            raise SystemDefinitionError(f"instance {name}: {path} is not a co-simulation FMU")
        _EXTRACTED[key] = (md, unzipdir)
    return _EXTRACTED[key]


# fmpy's logger proxy (which formats the FMU's printf-style message) keeps ONE Python
# callback for the whole process, so a per-instance closure would receive every instance's
# messages. One shared callback instead routes each message by its componentEnvironment, a
# unique id per instance, to that instance's log.
_LOGS: dict[int, deque[str]] = {}
_LOG_IDS = itertools.count(1)


def _dispatch(env: Any, _instance: bytes, status: int, _category: bytes, message: bytes
              ) -> None:
    log = _LOGS.get(int(env or 0))
    if log is not None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        log.append(f"[{label}] {message.decode('utf-8', 'replace')}")


def last_error(log: Iterable[str], default: str) -> str:
    """The text of the last error (or fatal) message of a log :func:`fmu_callbacks` fills,
    without its label and without the layer's "see above" echoes; ``default`` if none."""
    errors = [m for m in log if m.startswith(("[Error] ", "[Fatal] ")) and "see above" not in m]
    return errors[-1].split("] ", 1)[1] if errors else default


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)


def release_callbacks(log_id: int) -> None:
    """Stop routing messages to the log of :func:`fmu_callbacks` (its instance is freed)."""
    _LOGS.pop(log_id, None)


def free_instance(fmu: Any, *, started: bool, log_id: int, extracted: str | Path) -> None:
    """Free an fmpy instance made with :func:`fmu_callbacks` outside a :class:`CoSimulation`:
    fmi2Terminate when ``started`` (a failure there is ignored: the instance goes anyway),
    fmi2FreeInstance, :func:`release_callbacks` and the removal of its ``extracted`` folder."""
    try:
        if started:
            fmu.terminate()
    except Exception:
        pass
    fmu.freeInstance()
    release_callbacks(log_id)
    shutil.rmtree(extracted, ignore_errors=True)


def fmu_callbacks(log: deque[str]) -> tuple[fmi2CallbackFunctions, int]:
    """Callbacks of one instance whose messages go to ``log``; returns them and the log id
    (for :func:`release_callbacks`)."""
    from fmpy import calloc, free
    from fmpy.logging import addLoggerProxy

    log_id = next(_LOG_IDS)
    _LOGS[log_id] = log
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = log_id
    addLoggerProxy(ctypes.byref(cb))
    return cb, log_id


def _progress_bar(n: int, progress: bool | None) -> Any:
    if progress is False or (progress is None and not sys.stderr.isatty()):
        return None
    from tqdm import tqdm

    return tqdm(
        total=n,
        unit="step",
        unit_scale=True,
        delay=1.0,
        file=sys.stderr,
        leave=False,
        disable=False,
    )
