"""The public API: importable from cosim, loaded lazily; plots that leave matplotlib alone."""

from __future__ import annotations

import ast
import importlib
import importlib.resources
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import cosim
from cosim.experiments.plots import acceleration_figure, envelope, force_figure


def _python(code: str, **env: str) -> str:
    import os

    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env={**os.environ, **env})
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_import_cosim_is_cheap() -> None:
    heavy = ("cvxpy", "control", "matplotlib", "fmpy", "scipy", "numpy")
    out = _python("import sys, json, cosim; cosim.__version__; cosim.DISTRIBUTION; "
                  f"print(json.dumps([m for m in {heavy!r} if m in sys.modules]))")
    assert json.loads(out) == []


def test_every_public_name_comes_from_its_module() -> None:
    assert cosim.__all__ and "design_observer" in dir(cosim)
    for name in cosim.__all__:
        if name in ("DISTRIBUTION", "__version__"):
            continue
        module = importlib.import_module(cosim._EXPORTS[name])
        assert getattr(cosim, name) is getattr(module, name), name
    with pytest.raises(AttributeError, match="no attribute 'nonesuch'"):
        cosim.nonesuch  # noqa: B018


def test_design_build_run_score_through_cosim(tmp_path: Path) -> None:
    design = cosim.design_observer(cosim.load_parameters())
    assert isinstance(design, cosim.ObserverDesign)
    fmus = cosim.build_fmus(tmp_path)
    sc = replace(cosim.load_scenario("test2"), duration=2.0)
    run = cosim.run_experiment(sc, design=design, fmus=fmus, progress=False)
    assert isinstance(run, cosim.ExperimentResult) and 0 < run.esr < 0.01
    mask = run.result["time"] >= sc.metric_start - 1e-12
    est, act = run.result["observer.F_D_hat"][mask], run.result["plant.F_D"][mask]
    assert cosim.esr(est, act) == run.esr and cosim.nrmse(est, act) == run.nrmse
    with pytest.raises(cosim.DesignError):
        cosim.design_observer(cosim.load_parameters(), alpha=500.0, radius=1000.0)


def _data(n: int = 200) -> np.ndarray:
    names = ("time", "plant.F_D", "observer.F_D_hat", "plant.acc_s", "observer.acc_s_hat",
             "plant.acc_us", "observer.acc_us_hat")
    data = np.zeros(n, dtype=[(k, "f8") for k in names])
    data["time"] = np.linspace(0.0, 2.0, n)
    for k in names[1:]:
        data[k] = np.sin(data["time"] * (3 + len(k)))
    return data


def test_plot_helpers_return_figures_of_the_data() -> None:
    data = _data(20001)  # long enough for the whole-run envelope
    fig = force_figure(data, title="t", metric_start=1.0, esr=0.01, nrmse=0.02)
    assert isinstance(fig, Figure) and len(fig.axes) == 3  # whole run, zoom, error
    full, zoom, err = fig.axes
    t = data["time"]
    lo, hi = zoom.get_xlim()
    for k, key in enumerate(("plant.F_D", "observer.F_D_hat")):
        # the whole run as its min/max envelope, the zoom from every sample around it
        assert np.array_equal(full.get_lines()[k].get_ydata(), envelope(t, data[key])[1])
        tz, yz = (np.asarray(v) for v in zoom.get_lines()[k].get_data())
        first = int(np.searchsorted(t, tz[0]))
        assert np.array_equal(yz, data[key][first:first + len(yz)])
        assert tz[0] <= lo and tz[-1] >= hi
    assert "ESR 0.0100" in full.get_title()
    assert hi - lo == pytest.approx(0.5) and lo >= 1.0  # in the metric window
    t_peak = data["time"][np.argmax(np.where(data["time"] >= 1.0, abs(data["plant.F_D"]), 0))]
    assert lo <= t_peak <= hi  # around the largest force
    assert np.array_equal(err.get_lines()[0].get_ydata(),
                          envelope(t, data["observer.F_D_hat"] - data["plant.F_D"])[1])
    acc = acceleration_figure(data, title="t")
    assert isinstance(acc, Figure) and len(acc.axes) == 4  # per acceleration: run, zoom


def test_no_import_or_plot_switches_the_matplotlib_backend(tmp_path: Path) -> None:
    code = f"""
import pkgutil, sys, importlib, json
import numpy as np
import cosim
for m in pkgutil.walk_packages(cosim.__path__, "cosim."):
    importlib.import_module(m.name)
from cosim.experiments.plots import run_figures
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_api import _data
paths = run_figures(_data(), {str(tmp_path)!r}, "x", title="t", metric_start=1.0, esr=0.1,
                    nrmse=0.1)
import matplotlib
print(json.dumps([matplotlib.get_backend(), [p.stat().st_size for p in paths]]))
"""
    backend, sizes = json.loads(_python(code, MPLBACKEND="svg"))
    assert backend == "svg"  # as the user set it, after every module and two figures
    assert all(s > 10_000 for s in sizes)


def test_no_module_uses_pyplot_or_sets_a_backend() -> None:
    root = Path(str(importlib.resources.files("cosim")))
    found = []
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.ImportFrom) and node.module == "matplotlib.pyplot") or (
                    isinstance(node, ast.Import)
                    and any(a.name == "matplotlib.pyplot" for a in node.names)):
                found.append(f"{path.name}: imports pyplot")
            if isinstance(node, ast.ImportFrom) and node.module == "matplotlib" and any(
                    a.name == "pyplot" for a in node.names):
                found.append(f"{path.name}: imports pyplot")
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "use" and isinstance(node.func.value, ast.Name)
                    and node.func.value.id == "matplotlib"):
                found.append(f"{path.name}: matplotlib.use")
    assert found == []
