"""Imports paid on first use: a command loads only what it needs.

- :class:`OnUse` stands for a module and imports it when one of its attributes is first used
  (cvxpy takes about 0.8 s to import, which only a design that is actually solved, not one
  read back from the per-user cache, should pay);
- :func:`lazy_exports` gives a package ``__init__`` the names of its modules without
  importing them (PEP 562): ``cosim run`` builds the parser of every command, and the
  robustness suite's package alone imported scipy.linalg and the LMI design (0.17 s).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from typing import Any


class OnUse:
    """Stands for the module ``name`` and imports it when an attribute is first used."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        return getattr(importlib.import_module(self._name), attr)


def lazy_exports(package: str, exports: dict[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the module ``package``: each name of ``exports``
    (public name -> the module that defines it) is imported on first use and then kept in
    the package's namespace, so later look-ups are plain attribute reads."""
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
