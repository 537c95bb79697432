"""Sweep figures: ESR against each varied parameter, and a heat map for a 2-D grid.

:func:`esr_figure` and :func:`heatmap` return :class:`matplotlib.figure.Figure` objects (no
pyplot state, no backend chosen); :func:`sweep_figures` writes them as PNG.
"""

from __future__ import annotations

import math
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


def sweep_figures(spec: SweepSpec, rows: Sequence[Record], out_dir: Path) -> list[Path]:
    """Write ``esr_vs_<param>.png`` per varied parameter and ``esr_heatmap.png`` (2-D grid)."""
    paths = [save_figure(esr_figure(spec, rows, a), out_dir / f"esr_vs_{_slug(a.name)}.png")
             for a in spec.axes]
    if len(spec.grid) == 2:
        paths.append(save_figure(heatmap(spec, rows), out_dir / "esr_heatmap.png"))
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
    ax.set_xlabel(axis.name)
    ax.set_ylabel("ESR (eq 20)")
    ax.set_title(f"{spec.name}: ESR vs {axis.name}", fontsize=10)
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
        ax.set_xlabel(ax_x.name)
        ax.set_ylabel(ax_y.name)
        ax.set_title(sc.name, fontsize=9)
        if grid.size <= 64:
            _annotate(ax, grid)
    for k in range(n, nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    if image is not None and norm is not None:
        fig.colorbar(image, ax=axes, label="median ESR")
    fig.suptitle(f"{spec.name}: ESR over {ax_y.name} x {ax_x.name}", fontsize=10)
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


def _annotate(ax: Any, grid: np.ndarray) -> None:
    for (i, j), v in np.ndenumerate(grid):
        ax.text(j, i, "failed" if np.isnan(v) else f"{v:.2g}", ha="center", va="center",
                fontsize=6, color="k" if np.isnan(v) else "w")


def _tick(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)
