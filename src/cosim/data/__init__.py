"""The data the package ships: where it is, and how its TOML files are read.

This module is the one place that knows where the shipped files are; everything else asks
it. They are package data, read with :mod:`importlib.resources`:

- ``cosim.data.models`` — Table 1 (``inove_1to5.toml``), the scenarios (``scenarios/``), the
  sweep specs (``sweeps/``), the paper's Table 2 and the example recording;
- ``cosim.data.fmu_src`` — the C sources and variable declarations of the eight FMUs.

In a checkout these are the top-level ``models/`` and ``fmu_src/`` folders, which
``pyproject.toml`` maps into the package, so the wheel and an editable install find them
the same way. The C build needs real files: :func:`on_disk` gives a folder on disk even
when the package is imported from an archive. :mod:`cosim.data.tomlfile` reads parameter
files, scenarios and sweep specs with one-line errors, and :mod:`cosim.data.fields` reads
their typed fields (every format's one reader); :mod:`cosim.data.output` writes result
files atomically under a folder lock and reads input files of bounded size;
:mod:`cosim.data.processes` says how the package's worker processes meet signals;
:mod:`cosim.data.shape` bounds a TOML or JSON text's depth, keys and size before it is
parsed; :mod:`cosim.data.cache` is the per-user cache folder every kept file goes under.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path

_COPIES: dict[str, Path] = {}


def on_disk(resource: Traversable, name: str) -> Path:
    """``resource`` (a shipped folder) as a folder on disk.

    An installed package's folder is returned as it is. A folder inside an archive (a zipped
    install) is copied once per process into a temporary folder, removed at exit; ``name``
    keys that copy.
    """
    if isinstance(resource, Path):
        return resource
    if name not in _COPIES:
        tmp = Path(tempfile.mkdtemp(prefix=f"cosim-{name}-"))
        atexit.register(shutil.rmtree, tmp, True)
        _copy_tree(resource, tmp)
        _COPIES[name] = tmp
    return _COPIES[name]


def _copy_tree(src: Traversable, dest: Path) -> None:
    for item in src.iterdir():
        if item.name == "__pycache__":
            continue
        if item.is_dir():
            (dest / item.name).mkdir()
            _copy_tree(item, dest / item.name)
        else:
            (dest / item.name).write_bytes(item.read_bytes())


def models_dir() -> Path:
    """The shipped data folder (``models/`` in a checkout)."""
    return on_disk(files("cosim.data.models"), "models")


def fmu_src_dir() -> Path:
    """The FMUs' C sources and declarations (``fmu_src/`` in a checkout)."""
    return on_disk(files("cosim.data.fmu_src"), "fmu_src")


def params_file() -> Path:
    """The parameter file of Table 1, the default everywhere."""
    return models_dir() / "inove_1to5.toml"


def scenario_dir() -> Path:
    """The folder of the shipped scenarios (``test1.toml`` ... ``test6.toml``)."""
    return models_dir() / "scenarios"


def sweep_dir() -> Path:
    """The folder of the shipped sweep specs."""
    return models_dir() / "sweeps"


def paper_table2_file() -> Path:
    """The simulation columns of the paper's Table 2."""
    return models_dir() / "paper_table2.toml"


def robustness_dir() -> Path:
    """The folder of the robustness suite's spec (``suite.toml``)."""
    return models_dir() / "robustness"


def recording_dir() -> Path:
    """The folder of the shipped recordings (``example_recording.csv``)."""
    return models_dir()
