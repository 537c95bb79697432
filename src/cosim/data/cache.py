"""The package's per-user cache folder, never the installed package or a checkout.

It is ``$COSIM_CACHE_DIR`` when set, else the platform's per-user cache:
``$XDG_CACHE_HOME/cosim-er-observer`` (``~/.cache/...`` when unset) on Linux,
``~/Library/Caches/cosim-er-observer`` on macOS, ``%LOCALAPPDATA%\\cosim-er-observer\\Cache``
on Windows. Under it: the built FMUs (``fmus/``, ``fmu-sets/``: :mod:`cosim.fmu.cache`), the
kept designs (``designs/``: :mod:`cosim.design.cache`), the master's compiled loop
(``native/``: :mod:`cosim.master.native`) and the FMUs' parsed model descriptions
(``model-descriptions/``: :mod:`cosim.master.descriptions`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from cosim import DISTRIBUTION

#: Environment variable naming the cache folder (overrides the platform's default).
ENV_VAR = "COSIM_CACHE_DIR"


def cache_dir() -> Path:
    """The package's per-user cache folder (not created here)."""
    given = os.environ.get(ENV_VAR)
    if given:
        return Path(given).expanduser()
    home = Path.home()
    if sys.platform == "win32":
        local = os.environ.get("LOCALAPPDATA")
        base = Path(local) if local else home / "AppData" / "Local"
        return base / DISTRIBUTION / "Cache"
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / DISTRIBUTION
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else home / ".cache"
    return base / DISTRIBUTION
