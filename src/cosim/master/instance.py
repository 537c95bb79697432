"""One loaded FMU instance (:class:`Instance`), FMI 2.0 or FMI 3.0: fmpy for its life cycle
(through :mod:`cosim.master.fmi_versions`), the bare FMI functions for the stepping loop; each
FMU file extracted once per process into a folder whose removal is registered first; the
FMUs' log messages routed to their instance's log (:mod:`cosim.master.fmu_log`)."""

from __future__ import annotations

import atexit
import ctypes
import math
import shutil
import tempfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from fmpy import extract
from fmpy.fmi1 import FMICallException

from cosim.master.descriptions import model_description
from cosim.master.fmi_versions import LOOP_FUNCTIONS, Fmi2, binding
from cosim.master.fmu_log import STATUS
from cosim.master.system import Component, CosimError, SystemDefinitionError, fmi_integer, fmi_real

_LOG_LINES = 20  # last FMU log lines kept per instance for error reports
#: The value references the master gives the elements of FMI 3.0 arrays it connects or
#: records (Instance.vr): above every FMI 3.0 value reference of the package's FMUs.
VIRTUAL = 0xF000_0000


class Instance:
    """One instantiated FMU: fmpy for the life cycle, bare ctypes functions for the loop.

    ``binding`` is its FMI version's (:mod:`cosim.master.fmi_versions`): the names of the
    functions in errors, the loop's arguments; ``version`` is 2 or 3."""

    def __init__(self, comp: Component) -> None:
        self.name = comp.name
        self.path = Path(comp.path)
        self.log: deque[str] = deque(maxlen=_LOG_LINES)
        md, unzipdir = _extracted(self.path, comp.name)
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.binding: Fmi2 = _binding(md, unzipdir, comp.name, self.log, self.path)
        #: the elements of the FMU's FMI 3.0 arrays by their FMI 2.0 names: (array, index)
        self.elements = self.binding.elements
        self._virtual_of: dict[str, int] = {}  # element name -> its vr (vr())
        self._virtual: dict[int, tuple[Any, int]] = {}  # that vr -> (array, index)
        self.base_parameters = dict(comp.parameters)
        try:
            self.override({})
        except SystemDefinitionError:
            self.binding.fmu.freeLibrary()
            raise
        self.version = self.binding.VERSION
        self._fmu = self.binding.fmu
        self.state = "loaded"
        try:
            self.binding.instantiate()
            status_cats = [c.name for c in md.logCategories if c.name.startswith("logStatus")]
            if status_cats:  # warnings and errors only: per-call logging costs ~1 us a call
                self._fmu.setDebugLogging(True, status_cats)
        except Exception:
            self._fmu.freeLibrary()
            self.binding.release()
            function = self.binding.name("instantiate")
            raise CosimError(
                f"instance {self.name}: {function} failed; last log: {self.last_log()}",
                instance=self.name,
                function=function,
                log=self.log,
            ) from None
        self.state = "instantiated"
        # The bare C functions without argtypes: called with ready-made ctypes objects only,
        # so ctypes converts nothing per call (0.4 instead of 0.7 us a call here).
        self.component = ctypes.c_void_p(self._fmu.component)
        #: the addresses of the loop's functions, for the compiled loop
        self.functions = {role: self.binding.address(role) for role in LOOP_FUNCTIONS}
        self.set_real, self.do_step, self.get_real = (
            _untyped(self.functions[role]) for role in LOOP_FUNCTIONS)

    def vr(self, name: str) -> int:
        """The value reference the master uses for variable ``name``: its own, or for an
        element of an FMI 3.0 array one of :data:`VIRTUAL` and up, which :meth:`request`
        turns into the array's (and never reaches the FMU)."""
        if name not in self.elements:
            return int(self.vars[name].valueReference)
        if name not in self._virtual_of:
            vr = VIRTUAL + len(self._virtual_of)
            self._virtual_of[name] = vr
            self._virtual[vr] = self.elements[name]
        return self._virtual_of[name]

    def request(self, vrs: Sequence[int]) -> tuple[tuple[int, ...], int, tuple[int, ...]] | None:
        """The FMI 3.0 request of the scalars ``vrs`` (:meth:`vr`) when elements of arrays are
        among them: (value references, each array's once, in order of first use; their
        number of values; the position of each scalar among those values). None when every
        one is a variable of its own."""
        if not any(vr in self._virtual for vr in vrs):
            return None
        refs: list[int] = []
        at: dict[int, int] = {}
        pos = []
        total = 0
        for vr in vrs:
            array, k = self._virtual.get(vr, (None, 0))
            ref, size = (vr, 1) if array is None else (array.valueReference,
                                                     math.prod(array.shape))
            if ref not in at:
                at[ref] = total
                refs.append(ref)
                total += size
            pos.append(at[ref] + k)
        return tuple(refs), total, tuple(pos)

    def variable(self, name: str, causalities: tuple[str, ...], what: str) -> Any:
        if name in self.elements:  # an element of an FMI 3.0 array: as the array is
            array = self.elements[name][0]
            if array.causality not in causalities:
                raise SystemDefinitionError(
                    f"{self.name}.{name} is an element of the array {array.name}, a "
                    f"{array.causality}, not a {' or '.join(causalities)} ({what})")
            return array
        v = self.vars.get(name)
        if v is None:
            raise SystemDefinitionError(
                f"instance {self.name} ({self.path.name}) has no variable {name!r} ({what})"
            )
        if v.causality not in causalities:
            raise SystemDefinitionError(
                f"{self.name}.{name} is a {v.causality}, not a {' or '.join(causalities)} ({what})"
            )
        if self.binding.KINDS.get(v.type) != "real":
            real = next(t for t, kind in self.binding.KINDS.items() if kind == "real")
            raise SystemDefinitionError(
                f"{self.name}.{name} is {v.type}; only {real} variables can be "
                f"connected or recorded ({what})"
            )
        return v

    def last_log(self) -> str:
        return " | ".join(self.log) if self.log else "(no log lines)"

    def call(self, role: str, fn: Callable[..., Any], *args: Any, t: float = math.nan) -> Any:
        """``fn(*args)``, an fmpy call of the FMI function of ``role`` ("set_real"): its
        failure is a :class:`CosimError` naming this instance and that function."""
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self._error(self.binding.name(role), exc.status, t) from None

    def check(self, function: str, status: int, t: float) -> None:
        if status >= 2:
            raise self._error(function, status, t)

    def _error(self, function: str, status: int, t: float) -> CosimError:
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        return CosimError(
            f"instance {self.name} ({self.path.name}): {function} returned "
            f"{self.binding.status(label)} at t = {t:.6g} s; last log: {self.last_log()}",
            instance=self.name,
            function=function,
            time=t,
            log=self.log,
        )

    def override(self, values: Mapping[str, float | int | bool]) -> None:
        """Parameter values of the next run: the component's, updated with ``values``."""
        params = {**self.base_parameters, **values}
        for pname in params:
            v = self.elements[pname][0] if pname in self.elements else self.vars.get(pname)
            if v is None or v.causality not in ("parameter", "input"):
                raise SystemDefinitionError(
                    f"instance {self.name} ({self.path.name}) has no parameter {pname!r}"
                )
        self.parameters = params

    def setup(self, start: float, stop: float) -> None:
        """The experiment and the parameters, then Initialization Mode. A parameter that is
        an element of an FMI 3.0 array is set with its array: every element given, the others
        at their start values (the instance has just been instantiated or reset)."""
        b = self.binding
        self.call("setup", b.setup, start, stop, t=start)
        for v, values, name in b.parameter_sets(
                self.parameters, lambda kind, x, n: _value(kind, x, f"{self.name}.{n}")):
            self._set_start(v, values, f"{self.name}.{name}", start)
        self.call("enter_init", b.enter_init, t=start)
        self.state = "initialising"

    def _set_start(self, v: Any, values: list[Any], what: str, t: float) -> None:
        """Set variable ``v`` (an array: all its elements, row-major) to ``values``, already
        checked and converted by :meth:`Fmi2.parameter_sets`."""
        b = self.binding
        kind = b.KINDS.get(v.type)
        if kind not in ("real", "integer", "boolean"):
            raise SystemDefinitionError(f"{what}: cannot set a {v.type} parameter")
        self.call(f"set_{kind}", getattr(b, f"set_{kind}"), [v.valueReference], values, t=t)

    def get_reals(self, vrs: list[int], t: float) -> list[float]:
        """The values of Real (Float64) variables ``vrs`` (:meth:`vr`) through fmpy, outside
        the loop (the elements of an FMI 3.0 array: from the whole array)."""
        req = self.request(vrs)
        if req is None:
            return self.call("get_real", self.binding.get_real, vrs, t=t)
        refs, n, pos = req
        values = self.call("get_real", self.binding.get_real, list(refs), n, t=t)
        return [values[p] for p in pos]

    def get_reals_as_is(self, refs: Sequence[int], n: int, t: float = math.nan) -> list[float]:
        """The n values of the FMU's own Real (Float64) references ``refs`` (arrays whole)."""
        return self.call("get_real", self.binding.get_real, list(refs), n, t=t)

    def set_reals(self, vrs: list[int], values: list[float], t: float) -> None:
        """Set Real (Float64) variables ``vrs`` (:meth:`vr`) through fmpy, outside the loop
        (the elements of an FMI 3.0 array: with the whole array, the others as they are)."""
        req = self.request(vrs)
        if req is None:
            self.call("set_real", self.binding.set_real, vrs, values, t=t)
            return
        refs, n, pos = req
        full = self.call("get_real", self.binding.get_real, list(refs), n, t=t)
        for p, x in zip(pos, values, strict=True):
            full[p] = x
        self.call("set_real", self.binding.set_real, list(refs), full, t=t)

    def get_into(self, vrs: Any, n: int, address: int, t: float) -> None:
        """The bare get of n Real (Float64) variables (a c_uint array) into the doubles at
        ``address``, outside the loop."""
        if self.request(list(vrs)[:n]) is not None:
            (ctypes.c_double * n).from_address(address)[:] = self.get_reals(list(vrs)[:n], t)
            return
        count = (ctypes.c_size_t(n),) * (2 if self.binding.COUNT_TWICE else 1)
        self.check(self.binding.name("get_real"), self.get_real(
            self.component, vrs, count[0], ctypes.c_void_p(address), *count[1:]), t)

    def exit_init(self, t: float) -> None:
        self.call("exit_init", self._fmu.exitInitializationMode, t=t)
        self.state = "stepping"

    def reset(self) -> None:
        self.call("reset", self._fmu.reset)
        self.state = "instantiated"

    def terminate(self) -> None:
        if self.state in ("stepping", "initialising"):
            self.call("terminate", self._fmu.terminate)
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
            self._fmu.freeInstance()  # fmi2/fmi3FreeInstance + unload the library
        self.binding.release()
        self.state = "freed"


def _value(kind: str | None, x: Any, what: str) -> float | int | bool:
    """A parameter value of ``kind`` ("real", "integer", "boolean"), checked."""
    if kind == "real":
        return fmi_real(x, what)
    return fmi_integer(x, what) if kind == "integer" else bool(x)


def _binding(md: Any, unzipdir: str, name: str, log: deque[str], path: Path) -> Fmi2:
    try:
        return binding(md, unzipdir, name, log)
    except ValueError as exc:  # a version the master does not run, a bad array annotation
        raise SystemDefinitionError(f"instance {name}: {path.name} is {exc}") from None
    except Exception as exc:  # fmpy: no binary for this platform, a missing function
        raise SystemDefinitionError(f"instance {name}: cannot load {path.name}: {exc}") from None


def _untyped(address: int) -> Any:
    """The C function at ``address`` without argtypes: called with ready-made ctypes objects
    only."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(address)


_EXTRACTED: dict[tuple[str, int, int], tuple[Any, str]] = {}


def unzip_folder() -> str:
    """A new folder to extract an FMU into, removed at exit at the latest: its removal is
    registered before anything is unzipped, so an interrupt mid-extraction (or in the
    constructor of whatever uses it) leaves nothing behind in TMPDIR."""
    folder = tempfile.mkdtemp(prefix="cosim-fmu-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def needed_to_run(member: str) -> bool:
    """Whether an FMU's archive member is one an instance runs on: its model description,
    its binaries and its resources (FMI 2.0 and 3.0 section 2.5/2.9), not its sources,
    documentation or extra files (a third to a half of the package FMUs' bytes)."""
    return member == "modelDescription.xml" or member.startswith(("binaries/", "resources/"))


def _extracted(path: Path, name: str) -> tuple[Any, str]:
    """Model description (read once per user, :mod:`cosim.master.descriptions`) and unzip
    folder of an FMU, extracted once per process."""
    try:
        st = path.stat()
    except OSError:
        raise SystemDefinitionError(f"instance {name}: FMU file {path} not found") from None
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _EXTRACTED:
        unzipdir = unzip_folder()
        try:
            md = model_description(path)
            extract(str(path), unzipdir=unzipdir, include=needed_to_run)
        except Exception as exc:  # fmpy raises bare Exceptions for bad archives
            raise SystemDefinitionError(f"instance {name}: cannot read FMU {path}: {exc}") from None
        if md.coSimulation is None:
            raise SystemDefinitionError(f"instance {name}: {path} is not a co-simulation FMU")
        _EXTRACTED[key] = (md, unzipdir)
    return _EXTRACTED[key]


def free_instance(fmu: Fmi2, *, started: bool, extracted: str | Path) -> None:
    """Free an instance (:func:`cosim.master.fmi_versions.binding`) made outside a
    :class:`CoSimulation`: fmi2/fmi3Terminate when ``started`` (a failure there is ignored:
    the instance goes anyway), fmi2/fmi3FreeInstance, its log released, and the removal of
    its ``extracted`` folder."""
    try:
        if started:
            fmu.fmu.terminate()
    except Exception:
        pass
    fmu.fmu.freeInstance()
    fmu.release()
    shutil.rmtree(extracted, ignore_errors=True)
