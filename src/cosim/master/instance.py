"""One loaded FMU instance (:class:`Instance`): fmpy for its life cycle, the bare FMI functions
for the stepping loop; each FMU file extracted once per process into a folder whose removal is
registered first; the FMUs' log messages routed to their instance's log."""

from __future__ import annotations

import atexit
import ctypes
import itertools
import math
import shutil
import tempfile
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from cosim.master.slave import FMU2Instance
from cosim.master.system import Component, CosimError, SystemDefinitionError, fmi_integer, fmi_real

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


_LOG_LINES = 20  # last FMU log lines kept per instance for error reports


class Instance:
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
