"""Figures of a run: damper force (Figs 6, 7, 10, 11) and accelerations (Fig. 9).

The helpers build :class:`matplotlib.figure.Figure` objects and return them; they use no
pyplot state and never choose a backend, so importing this module changes nothing in the
caller's matplotlib session (a notebook keeps its inline backend). :func:`save_figure` writes
a figure as PNG with matplotlib's Agg renderer; :func:`run_figures` writes both of a run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from cosim.data.output import atomic_write


def force_figure(data: np.ndarray, *, title: str, metric_start: float,
                 esr: float | None = None, nrmse: float | None = None) -> Figure:
    """True vs estimated damper force; the excluded transient is shaded."""
    t = data["time"]
    fig = Figure(figsize=(9, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.plot(t, data["plant.F_D"], lw=1.0, color="k", label="$F_D$ (plant)")
    ax.plot(t, data["observer.F_D_hat"], lw=0.9, color="tab:red", alpha=0.85,
            label=r"$\hat F_D$ (H$_\infty$ observer)")
    ax.axvspan(t[0], metric_start, color="0.9", label="transient (excluded)")
    scores = []
    if esr is not None:
        scores.append(f"ESR {esr:.4f}")
    if nrmse is not None:
        scores.append(f"NRMSE {100 * nrmse:.2f} %")
    ax.set_title(title + (f"   ({', '.join(scores)})" if scores else ""), fontsize=10)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("damper force [N]")
    ax.set_xlim(t[0], t[-1])
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def acceleration_figure(data: np.ndarray, *, title: str) -> Figure:
    """Measured (noisy) vs estimated sprung and unsprung accelerations."""
    t = data["time"]
    fig = Figure(figsize=(9, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for ax, key, label in ((axes[0], "acc_s", r"$\ddot z_s$"),
                           (axes[1], "acc_us", r"$\ddot z_{us}$")):
        ax.plot(t, data[f"plant.{key}"], lw=0.6, color="0.55", label=f"{label} measured")
        ax.plot(t, data[f"observer.{key}_hat"], lw=0.9, color="tab:blue",
                label=f"{label} estimated")
        ax.set_ylabel(f"{label} [m/s$^2$]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(title, fontsize=10)
    axes[1].set_xlabel("time [s]")
    axes[1].set_xlim(t[0], t[-1])
    return fig


def run_figures(data: np.ndarray, out_dir: str | Path, name: str, *, title: str,
                metric_start: float, esr: float, nrmse: float) -> tuple[Path, Path]:
    """Write NAME_force.png and NAME_accelerations.png of one experiment run in ``out_dir``."""
    out = Path(out_dir)
    return (save_figure(force_figure(data, title=title, metric_start=metric_start, esr=esr,
                                     nrmse=nrmse), out / f"{name}_force.png"),
            save_figure(acceleration_figure(data, title=title),
                        out / f"{name}_accelerations.png"))


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG at ``path`` (folders created), with the Agg renderer."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)  # attaches itself to fig: no pyplot, no global backend
    return atomic_write(path, lambda fh: fig.savefig(fh, dpi=110, format="png"), binary=True,
                        what="figure")
