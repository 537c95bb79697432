"""What differs between an FMI 2.0 and an FMI 3.0 co-simulation FMU for this master, which
steps scalars at fixed communication points: one class a version (:class:`Fmi2`,
:class:`Fmi3`), chosen by :func:`binding` from the model description's ``fmiVersion``.

- The life cycle, through fmpy (``FMU2Slave`` / ``FMU3Slave``): instantiation with the
  instance's messages routed to its log, the experiment's start and stop (fmi2SetupExperiment;
  FMI 3.0 passes them to fmi3EnterInitializationMode), parameters by type (FMI 3.0's Float64,
  Int32 and Boolean with their own value references, as the model description gives them).
- The FMI functions' names, for errors ("fmi3DoStep returned fmi3Discard").
- The stepping loop's three bare functions and their arguments: fmi2SetReal(c, vr, nvr, v) or
  fmi3SetFloat64(c, vr, nvr, v, nValues), fmi2DoStep(c, t, h, noSetFMUStatePriorToCurrentPoint)
  or fmi3DoStep(c, t, h, noSet..., &eventHandlingNeeded, &terminateSimulation, &earlyReturn,
  &lastSuccessfulTime), fmi2GetReal or fmi3GetFloat64. The loop's variables are scalars:
  nValues = nvr.
- The variables' names: the master addresses every variable by its FMI 2.0 name. An FMI 3.0
  FMU's array (the observer's gain L) is one variable whose elements are those scalars
  (``L_11``, ``L_12``, ...): :func:`array_elements` finds them in its model description
  (the annotation ``org.cosim.elements``), and the parameters set on elements are set as
  whole arrays, the other elements at their start values.

Everything else (the stepping order, the columns, the result, the errors' form) is the
master's, the same for both: a system may mix FMI 2.0 and FMI 3.0 instances.
"""

from __future__ import annotations

import ctypes
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

from cosim.master.fmu_log import fmi3_logger, fmu_callbacks, release_callbacks
from cosim.master.native import ROLES
from cosim.master.slave import FMU2Instance, FMU3Instance

#: The roles of the stepping loop's functions (keys of :attr:`Fmi2.NAMES`), in the order of
#: steploop.c's codes.
LOOP_FUNCTIONS = ROLES


class Fmi2:
    """An FMI 2.0 co-simulation FMU's instance: ``fmu`` is fmpy's object, ``log`` its log."""

    VERSION: ClassVar[int] = 2
    #: the model description's variable types, by what the master sets
    KINDS: ClassVar[dict[str, str]] = {"Real": "real", "Integer": "integer",
                                       "Enumeration": "integer", "Boolean": "boolean"}
    #: the FMI function of each role (in errors)
    NAMES: ClassVar[dict[str, str]] = {
        "instantiate": "fmi2Instantiate", "setup": "fmi2SetupExperiment",
        "enter_init": "fmi2EnterInitializationMode", "exit_init": "fmi2ExitInitializationMode",
        "set_real": "fmi2SetReal", "get_real": "fmi2GetReal", "do_step": "fmi2DoStep",
        "set_integer": "fmi2SetInteger", "set_boolean": "fmi2SetBoolean",
        "reset": "fmi2Reset", "terminate": "fmi2Terminate",
    }
    #: the generated Python loop: set/get take the count again (FMI 3.0's nValues)
    COUNT_TWICE: ClassVar[bool] = False
    #: the generated Python loop: fmi2DoStep's arguments after (c, t, h), names of LOOP_ENV
    DO_STEP_TAIL: ClassVar[str] = "one"
    LOOP_ENV: ClassVar[dict[str, Any]] = {"one": ctypes.c_int(1)}

    #: fmpy's class, and its methods of the values the master sets and gets
    SLAVE: ClassVar[type] = FMU2Instance
    FMPY: ClassVar[dict[str, str]] = {"set_real": "setReal", "get_real": "getReal",
                                      "set_integer": "setInteger", "set_boolean": "setBoolean"}

    def __init__(self, md: Any, unzipdir: str, instance_name: str, log: deque[str]) -> None:
        self.log = log
        #: the variables by name, and the FMI 3.0 arrays' elements by their FMI 2.0 names
        self.vars = {v.name: v for v in md.modelVariables}
        self.elements = array_elements(md, unzipdir)
        self._log_id = 0
        self._start: float = 0.0
        self._stop: float | None = None
        self.fmu: Any = self.SLAVE(guid=md.guid, unzipDirectory=unzipdir,
                                   modelIdentifier=md.coSimulation.modelIdentifier,
                                   instanceName=instance_name)
        #: fmpy's set_real(vrs, values), get_real(vrs), set_integer, set_boolean
        self.set_real, self.get_real, self.set_integer, self.set_boolean = (
            getattr(self.fmu, self.FMPY[k])
            for k in ("set_real", "get_real", "set_integer", "set_boolean"))

    def parameter_sets(self, values: Mapping[str, Any],
                       convert: Callable[[str | None, Any, str], Any]
                       ) -> list[tuple[Any, list[Any], str]]:
        """:func:`parameter_sets` of this FMU, ``convert(kind, value, name)`` (kind: "real",
        "integer", "boolean", None) making each value the type its variable takes."""
        return parameter_sets(self.vars, self.elements, values,
                              lambda v, x, n: convert(self.KINDS.get(v.type), x, n))

    def name(self, role: str) -> str:
        """The FMI function of ``role`` ("do_step" -> "fmi2DoStep")."""
        return self.NAMES[role]

    def status(self, label: str) -> str:
        """A status as this version spells it ("Discard" -> "fmi2Discard")."""
        return f"fmi{self.VERSION}{label}"

    def instantiate(self) -> None:
        """Instantiate, logging off (raises when the FMU refuses)."""
        callbacks, self._log_id = fmu_callbacks(self.log)
        self._callbacks = callbacks  # kept alive as long as the instance
        self.fmu.instantiate(callbacks=callbacks, loggingOn=False)

    def setup(self, start: float, stop: float | None) -> None:
        self.fmu.setupExperiment(None, start, stop)

    def enter_init(self) -> None:
        self.fmu.enterInitializationMode()

    def do_step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h, True)

    def address(self, role: str) -> int:
        """The address of the bare C function of ``role`` ("set_real"), for ctypes and C."""
        return ctypes.cast(self.fmu._functions[self.NAMES[role]], ctypes.c_void_p).value or 0

    def release(self) -> None:
        """Stop routing the instance's messages (it is freed)."""
        release_callbacks(self._log_id)


class Fmi3(Fmi2):
    """An FMI 3.0 co-simulation FMU's instance (no event mode, no early return)."""

    VERSION: ClassVar[int] = 3
    # (an FMI 3.0 Enumeration is an Int64, which the package's FMUs do not use: refused)
    KINDS: ClassVar[dict[str, str]] = {"Float64": "real", "Int32": "integer",
                                       "Boolean": "boolean"}
    NAMES: ClassVar[dict[str, str]] = {
        "instantiate": "fmi3InstantiateCoSimulation",
        "setup": "fmi3EnterInitializationMode",  # FMI 3.0 takes start and stop there
        "enter_init": "fmi3EnterInitializationMode",
        "exit_init": "fmi3ExitInitializationMode",
        "set_real": "fmi3SetFloat64", "get_real": "fmi3GetFloat64", "do_step": "fmi3DoStep",
        "set_integer": "fmi3SetInt32", "set_boolean": "fmi3SetBoolean",
        "reset": "fmi3Reset", "terminate": "fmi3Terminate",
    }
    COUNT_TWICE: ClassVar[bool] = True
    # noSetFMUStatePriorToCurrentPoint, then the four flags the FMU writes (never read: no
    # event mode, no early return; a status of fmi3Discard or worse is what stops a run)
    DO_STEP_TAIL: ClassVar[str] = "yes3, byref_event3, byref_term3, byref_early3, byref_last3"
    _FLAGS = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
    LOOP_ENV: ClassVar[dict[str, Any]] = {
        "yes3": ctypes.c_bool(True),
        **{f"byref_{k}3": ctypes.byref(f)
           for k, f in zip(("event", "term", "early", "last"), _FLAGS, strict=True)},
    }

    SLAVE: ClassVar[type] = FMU3Instance
    FMPY: ClassVar[dict[str, str]] = {"set_real": "setFloat64", "get_real": "getFloat64",
                                      "set_integer": "setInt32", "set_boolean": "setBoolean"}

    def instantiate(self) -> None:
        self.fmu.instantiate(loggingOn=False, logMessage=fmi3_logger(self.log))

    def setup(self, start: float, stop: float | None) -> None:
        self._start, self._stop = start, stop

    def enter_init(self) -> None:
        self.fmu.enterInitializationMode(startTime=self._start, stopTime=self._stop)

    def release(self) -> None:
        pass  # the logger is fmpy's, freed with the instance


#: The annotation naming an FMI 3.0 array's elements (cosim.fmu.fmi3.ELEMENTS_ANNOTATION).
ELEMENTS_ANNOTATION = "org.cosim.elements"


def array_elements(md: Any, source: str | Path) -> dict[str, tuple[Any, int]]:
    """{element name: (array variable, row-major index)} of an FMU's arrays: its FMI 3.0
    variables with dimensions whose annotation names their elements; empty for FMI 2.0.
    ``source`` is the FMU file or the folder it is extracted in (raises ValueError when an
    array's annotation does not match its shape, OSError or ET.ParseError when the model
    description cannot be read)."""
    if md.fmiVersion != "3.0":
        return {}
    arrays = {v.name: v for v in md.modelVariables if v.shape}
    if not arrays:
        return {}
    import xml.etree.ElementTree as ET  # FMI 3.0 arrays only
    import zipfile

    if Path(source).is_dir():
        root = ET.parse(Path(source) / "modelDescription.xml").getroot()
    else:
        with zipfile.ZipFile(source) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
    out: dict[str, tuple[Any, int]] = {}
    for el in root.iter():
        v = arrays.get(el.get("name", ""))
        if v is None or el.find("Dimension") is None:
            continue
        names = [a.text or "" for a in el.iter("Annotation")
                 if a.get("type") == ELEMENTS_ANNOTATION]
        if not names:
            continue
        elements = names[0].split()
        size = 1
        for n in v.shape:
            size *= n
        if len(elements) != size:
            raise ValueError(f"array {v.name}: {len(elements)} element names for "
                             f"{size} elements")
        out.update((e, (v, k)) for k, e in enumerate(elements))
    return out


def array_start(v: Any) -> list[float | int | bool]:
    """The start values of an FMI 3.0 array variable (Float64, Int32 or Boolean), row-major."""
    words = str(v.start if v.start is not None else "").split()
    if v.type == "Boolean":
        return [w.lower() in ("true", "1") for w in words]
    return [int(w) for w in words] if v.type.startswith("Int") else [float(w) for w in words]


def parameter_sets(variables: Mapping[str, Any], elements: Mapping[str, tuple[Any, int]],
                   values: Mapping[str, Any], convert: Callable[[Any, Any, str], Any]
                   ) -> list[tuple[Any, list[Any], str]]:
    """How to set parameter (or input start) ``values`` given by FMI 2.0 name: [(variable,
    its values, its name)], each value converted by ``convert(variable, value, name given)``.
    The elements of an FMI 3.0 array (``elements``, :func:`array_elements`) are set with the
    array, once, where its first element given is: all its values, the others at their start
    values (as an instance holds them before initialization, after an instantiation or a
    reset)."""
    out: list[tuple[Any, list[Any], str]] = []
    arrays: dict[str, tuple[Any, list[Any], str]] = {}
    for name, value in values.items():
        if name not in elements:
            v = variables[name]
            out.append((v, [convert(v, value, name)], name))
            continue
        array, k = elements[name]
        if array.name not in arrays:
            arrays[array.name] = (array, array_start(array), array.name)
            out.append(arrays[array.name])
        arrays[array.name][1][k] = convert(array, value, name)
    return out


#: The FMI versions the master runs, by the model description's fmiVersion.
VERSIONS: dict[str, type[Fmi2]] = {"2.0": Fmi2, "3.0": Fmi3}


def binding(md: Any, unzipdir: str, instance_name: str, log: deque[str]) -> Fmi2:
    """The instance of an FMU of model description ``md`` extracted in ``unzipdir``, not yet
    instantiated (raises ValueError for an FMI version the master does not run)."""
    cls = VERSIONS.get(md.fmiVersion)
    if cls is None:
        raise ValueError(f"FMI {md.fmiVersion} (the master runs FMI "
                         f"{' and '.join(VERSIONS)} co-simulation FMUs)")
    return cls(md, unzipdir, instance_name, log)
