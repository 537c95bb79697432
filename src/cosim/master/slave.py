"""fmpy's ``FMU2Slave``, with the ctypes prototypes of the FMI functions worked out once.

fmpy's ``FMU2Slave`` derives the argument and return types of every fmi2 function from its
Python signatures, with :func:`inspect.signature`, for each instance it creates: 4.4 ms an
instance (measured 2026-12-15: 0.32 s of the 1.5 s of ``cosim table2 --no-figures``, whose
18 runs instantiate 72 FMUs). The types do not depend on the instance, so :class:`FMU2Instance` asks
fmpy once per process, keeps what fmpy set on each function (names, argument types, return
type) and gives later instances the same: the functions of an instance are bound exactly as
fmpy binds them, only without working the types out again.
"""

from __future__ import annotations

from typing import Any, ClassVar

from fmpy.fmi2 import FMU2Slave


class FMU2Instance(FMU2Slave):
    """``fmpy.fmi2.FMU2Slave`` (same arguments, same behaviour), cheaper to instantiate.

    The name must start with ``FMU2``: fmpy picks the FMI version's function prefix from the
    class name."""

    #: fmi2 function name -> (argnames, argtypes, restype), as fmpy derived them
    _prototypes: ClassVar[dict[str, tuple[list[str], list[Any], Any]]] = {}

    def _loadFunctions(self) -> None:  # fmpy's name, called by its __init__
        prototypes = FMU2Instance._prototypes
        if not prototypes:
            super()._loadFunctions()
            prototypes.update({name: (f.argnames, f.argtypes, f.restype)
                               for name, f in self._functions.items()})
            return
        for name, (argnames, argtypes, restype) in prototypes.items():
            c_fun = getattr(self.dll, name)
            c_fun.argnames, c_fun.argtypes, c_fun.restype = argnames, argtypes, restype
            self._functions[name] = c_fun
