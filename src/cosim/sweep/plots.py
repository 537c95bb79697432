"""Sweep figures: ESR against each varied parameter, and a heat map for a 2-D grid.

:func:`esr_figure`, :func:`spread_figure` and :func:`heatmap` return
:class:`matplotlib.figure.Figure` objects (no pyplot state, no backend chosen);
:func:`sweep_figures` writes them as PNG. Axes carry the parameter's readable name and unit
(:func:`axis_label`, from the FMU declarations and the design settings). A seed is no physical
quantity: ESR is never drawn against seed numbers; the spread over the seeds is drawn instead.
"""

from __future__ import annotations

import functools
import math
import re
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from cosim.experiments.plots import save_figure
from cosim.sweep.spec import Axis, SweepSpec

Record = dict[str, Any]


#: Readable names of the design settings a sweep can vary (their units are the settings').
_DESIGN_NAMES = {
    "alpha": "decay rate alpha", "radius": "pole disk radius", "formulation":
    "disturbance model", "performance": "performance output", "time": "design time",
    "sample_time": "design sample time", "method": "discrete design method", "mixed_bound":
    "mixed H-inf bound", "decay": "discrete decay rate", "road_weight": "road weight",
    "model_error_weight": "model error weight", "bias_weight": "offset weight", "robust_duty":
    "robust up to duty", "damper_lag": "observer's damper lag", "bias_states": "offset states",
    "filter_cutoff": "observer's filter cutoff",
}
#: The FMU model folder behind each group of scenario parameters.
_GROUP_MODELS = {"plant": "qov", "model": "qov", "road": "road", "pwm": "pwm",
                 "observer": "observer"}


def is_seed(name: str) -> bool:
    """A seed parameter (plant.noise_seed, road.iso_seed, pwm.seed): a label, not a value."""
    return name.rpartition(".")[2].endswith("seed")


@functools.cache
def axis_label(name: str) -> str:
    """``plant.tau`` -> ``Damper time constant [s] (plant.tau)``: the FMU variable's description
    up to its first parenthesis, or the design setting's name, with the unit."""
    group, _, pname = name.partition(".")
    what, unit = "", ""
    if group == "design":
        from cosim.design.settings import FIELDS

        what = _DESIGN_NAMES.get(pname, pname.replace("_", " "))
        unit = FIELDS[pname].unit if pname in FIELDS else ""
    elif group in _GROUP_MODELS:
        from cosim.fmu.declaration import load_declaration

        found = [v for v in load_declaration(_GROUP_MODELS[group]).variables
                 if v.name == pname or (group == "model" and v.param == pname)]
        if found:
            what = re.split(r" \(|[;,:]", found[0].description)[0].strip()
            unit = "" if found[0].unit in (None, "1") else str(found[0].unit)
    if not what:
        return name
    return f"{what}{f' [{unit}]' if unit else ''} ({name})"


def sweep_figures(spec: SweepSpec, rows: Sequence[Record], out_dir: Path) -> list[Path]:
    """Write ``sweep_esr_vs_<param>.png`` per varied parameter that is not a seed,
    ``sweep_esr_spread.png`` when seeds are drawn, and ``sweep_esr_heatmap.png`` for a 2-D
    grid."""
    paths = [save_figure(esr_figure(spec, rows, a), out_dir / f"sweep_esr_vs_{_slug(a.name)}.png")
             for a in spec.axes if not is_seed(a.name)]
    if any(is_seed(a.name) for a in spec.axes):
        paths.append(save_figure(spread_figure(spec, rows), out_dir / "sweep_esr_spread.png"))
    if len(spec.grid) == 2:
        paths.append(save_figure(heatmap(spec, rows), out_dir / "sweep_esr_heatmap.png"))
    return paths


def esr_figure(spec: SweepSpec, rows: Sequence[Record], axis: Axis) -> Figure:
    """ESR against one parameter, one colour per scenario.

    A grid parameter is drawn as the median over the other parameters with a min-max band;
    a random parameter as a scatter. Failed runs are counted in the legend.
    """
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    categorical = axis.kind == "str"
    order = list(axis.values) if axis.values else []
    for sc in spec.scenarios:
        mine = [r for r in rows if r["scenario"] == sc.name]
        ok = [r for r in mine if r["status"] == "ok" and r["esr"] > 0]
        n_failed = len(mine) - len(ok)
        label = sc.name + (f" ({n_failed} failed)" if n_failed else "")
        if axis.values:
            _grid_line(ax, ok, axis, order, categorical, label)
        else:
            ax.scatter([r[axis.name] for r in ok], [r["esr"] for r in ok], s=10, alpha=0.7,
                       label=label)
    if categorical:
        ax.set_xticks(range(len(order)), [str(v) for v in order])
    ax.set_yscale("log")
    ax.set_xlabel(axis_label(axis.name))
    ax.set_ylabel("ESR (eq 20), log scale")
    ax.set_title(f"{spec.name}: ESR vs {axis_label(axis.name).rsplit(' (', 1)[0]}",
                 fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return fig


def _grid_line(ax: Any, ok: Sequence[Record], axis: Axis, order: list[Any], categorical: bool,
               label: str) -> None:
    xs, med, lo, hi = [], [], [], []
    for i, v in enumerate(order):
        vals = [r["esr"] for r in ok if r[axis.name] == v]
        if vals:
            xs.append(i if categorical else v)
            med.append(statistics.median(vals))
            lo.append(min(vals))
            hi.append(max(vals))
    (line,) = ax.plot(xs, med, marker="o", ms=3.5, lw=1.2, label=label)
    if any(h > m for h, m in zip(hi, med, strict=True)):
        ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, lw=0)


def spread_figure(spec: SweepSpec, rows: Sequence[Record]) -> Figure:
    """ESR over the seeded draws: one box per scenario (median, quartiles, 5-95 %), each run a
    dot, so the spread the seeds cause is read off, not their numbers."""
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    seeds = [a.name for a in spec.axes if is_seed(a.name)]
    data, labels = [], []
    for sc in spec.scenarios:
        mine = [r for r in rows if r["scenario"] == sc.name]
        ok = [r["esr"] for r in mine if r["status"] == "ok" and r["esr"] > 0]
        n_failed = len(mine) - len(ok)
        data.append(ok)
        labels.append(f"{sc.name}\n{len(ok)} runs" + (f", {n_failed} failed" if n_failed
                                                       else ""))
    ax.boxplot([d or [math.nan] for d in data], whis=(5, 95), showfliers=False)
    rng = np.random.default_rng(0)  # horizontal jitter of the dots only (chosen)
    for k, d in enumerate(data, 1):
        ax.scatter(k + rng.uniform(-0.15, 0.15, len(d)), d, s=8, alpha=0.5, color="tab:blue")
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("ESR (eq 20), log scale")
    ax.set_title(f"{spec.name}: ESR over the draws of {', '.join(seeds)}", fontsize=10)
    ax.grid(alpha=0.3, which="both", axis="y")
    return fig


def heatmap(spec: SweepSpec, rows: Sequence[Record]) -> Figure:
    """Median ESR over the 2-D grid, one panel per scenario (grey: every run failed)."""
    ax_y, ax_x = spec.grid
    n = len(spec.scenarios)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.6 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    grids = [_esr_grid(rows, sc.name, ax_y, ax_x) for sc in spec.scenarios]
    finite = np.concatenate([g[np.isfinite(g)] for g in grids] + [np.array([])])
    norm = LogNorm(vmin=finite.min(), vmax=finite.max()) if finite.size else None
    image = None
    for k, (sc, grid) in enumerate(zip(spec.scenarios, grids, strict=True)):
        ax = axes[k // ncol][k % ncol]
        ax.set_facecolor("0.8")
        image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto",
                          norm=norm, cmap="viridis")
        ax.set_xticks(range(len(ax_x.values)), [_tick(v) for v in ax_x.values], fontsize=7,
                      rotation=45)
        ax.set_yticks(range(len(ax_y.values)), [_tick(v) for v in ax_y.values], fontsize=7)
        ax.set_xlabel(axis_label(ax_x.name), fontsize=8)
        ax.set_ylabel(axis_label(ax_y.name), fontsize=8)
        ax.set_title(sc.name, fontsize=9)
        if grid.size <= 64:
            _annotate(ax, grid, image.cmap, norm)
    for k in range(n, nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    if image is not None and norm is not None:
        fig.colorbar(image, ax=axes, label="median ESR")
    fig.suptitle(f"{spec.name}: median ESR over {ax_y.name} x {ax_x.name}", fontsize=10)
    return fig


def _esr_grid(rows: Sequence[Record], scenario: str, ax_y: Axis, ax_x: Axis) -> np.ndarray:
    """Median ESR per grid cell; the rows are grouped in one pass, not scanned per cell."""
    cells: dict[tuple[Any, Any], list[float]] = {}
    for r in rows:
        if r["scenario"] == scenario and r["status"] == "ok" and r["esr"] > 0:
            cells.setdefault((r[ax_y.name], r[ax_x.name]), []).append(r["esr"])
    grid = np.full((len(ax_y.values), len(ax_x.values)), np.nan)
    for i, vy in enumerate(ax_y.values):
        for j, vx in enumerate(ax_x.values):
            if (vy, vx) in cells:
                grid[i, j] = statistics.median(cells[(vy, vx)])
    return grid


def text_colour(rgba: Sequence[float]) -> str:
    """Black on a light cell, white on a dark one (relative luminance, ITU-R BT.709)."""
    r, g, b = rgba[:3]
    return "k" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.5 else "w"


def _annotate(ax: Any, grid: np.ndarray, cmap: Any, norm: Any) -> None:
    size = 8 if grid.size <= 36 else 7  # pt (chosen: readable at the figure's 110 dpi)
    for (i, j), v in np.ndenumerate(grid):
        colour = "k" if np.isnan(v) or norm is None else text_colour(cmap(norm(v)))
        ax.text(j, i, "failed" if np.isnan(v) else f"{v:.2g}", ha="center", va="center",
                fontsize=size, color=colour)


def _tick(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)
