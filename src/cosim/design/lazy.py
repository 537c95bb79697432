"""A module imported on first attribute use.

cvxpy takes about 0.8 s to import, which only a design that is actually solved (not one read
back from the per-user cache and re-verified) should pay.
"""

from __future__ import annotations

import importlib
from typing import Any


class OnUse:
    """Stands for the module ``name`` and imports it when an attribute is first used."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        return getattr(importlib.import_module(self._name), attr)
