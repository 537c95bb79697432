"""One FMU on its own, outside a :class:`~cosim.master.CoSimulation`: loaded, extracted into a
folder of its own, instantiated with its messages routed to its log, and freed with that
folder. The observer stepped sample by sample (:mod:`cosim.experiments.sampled`) and the
identification's plant (:mod:`cosim.identify.plant`) are each one of these; what they step
and how they report a failed call is theirs. An FMU of an FMI version the user does not run
(``versions``) is refused by name.
"""

from __future__ import annotations

import ctypes
import shutil
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cosim.errors import CosimUserError
from cosim.master.instance import free_instance, needed_to_run, unzip_folder


class StandaloneFmu:
    """The FMU at ``path`` instantiated as ``name``; ``role`` names it in errors ("the
    observer FMU"), which are ``error``. ``required``: variables it must declare.
    ``status_logging``: switch on the FMU's logStatus* categories (its warnings and errors,
    in :attr:`log`; its errors are logged without them). ``versions``: the FMI versions
    the user steps (model description ``fmiVersion``s); :attr:`binding` is the instance's
    (:mod:`cosim.master.fmi_versions`), :attr:`fmu` fmpy's object."""

    def __init__(self, path: str | Path, name: str, *, role: str,
                 error: type[CosimUserError], required: Sequence[str] = (),
                 status_logging: bool = False, log_lines: int = 20,
                 versions: Sequence[str] = ("2.0",)) -> None:
        from fmpy import extract

        from cosim.master.descriptions import model_description
        from cosim.master.fmi_versions import binding

        self.path = Path(path)
        try:
            self.md = model_description(self.path)
            self.folder = extract(str(self.path), unzipdir=unzip_folder(),
                                  include=needed_to_run)
        except Exception as exc:  # fmpy raises bare Exceptions for bad archives
            raise error(f"{self.path}: cannot read the {role} FMU ({exc})") from None
        self.vars = {v.name: v for v in self.md.modelVariables}
        missing = [n for n in required if n not in self.vars]
        if missing or self.md.coSimulation is None:
            what = f"no variable {missing[0]}" if missing else "not for co-simulation"
            raise error(f"{self.path}: not the {role} FMU ({what})")
        if self.md.fmiVersion not in versions:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise error(f"{self.path.name}: an FMI {self.md.fmiVersion} FMU; the {role} "
                        f"runs FMI {' or '.join(versions)} FMUs")
        #: the FMU's last messages, oldest first
        self.log: deque[str] = deque(maxlen=log_lines)
        self.started = False
        self.fmu: Any = None
        self.binding: Any = None
        try:
            self.binding = binding(self.md, self.folder, name, self.log)
            self.fmu = self.binding.fmu
            self.binding.instantiate()
        except Exception as exc:  # no binary for this platform, or the FMU refused
            why = self.log[-1] if self.log else str(exc)
            if self.fmu is not None:
                self.fmu.freeLibrary()
            if self.binding is not None:
                self.binding.release()
            self.fmu = self.binding = None
            shutil.rmtree(self.folder, ignore_errors=True)
            raise error(f"{self.path.name}: cannot instantiate the {role} FMU ({why})") from None
        cats = [c.name for c in self.md.logCategories if c.name.startswith("logStatus")]
        if status_logging and cats:
            self.fmu.setDebugLogging(True, cats)

    @property
    def component(self) -> int:
        """The instance's fmi2Component / fmi3Instance (an address), for bare calls and the
        compiled loop."""
        return self.fmu.component

    def function(self, name: str) -> int:
        """The address of the FMI function ``name`` of this instance's binary."""
        return ctypes.cast(self.fmu._functions[name], ctypes.c_void_p).value or 0

    def close(self) -> None:
        """fmi2/fmi3Terminate when :attr:`started`, fmi2/fmi3FreeInstance, and the extracted
        folder removed (safe twice)."""
        if self.fmu is None:
            return
        b, self.fmu, self.binding = self.binding, None, None
        free_instance(b, started=self.started, extracted=self.folder)
