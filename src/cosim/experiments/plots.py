"""Figures of a run: damper force (Figs 6, 7, 10, 11) and accelerations (Fig. 9).

The helpers build :class:`matplotlib.figure.Figure` objects and return them; they use no
pyplot state and never choose a backend, so importing this module changes nothing in the
caller's matplotlib session (a notebook keeps its inline backend). :func:`save_figure` writes
a figure as PNG with matplotlib's Agg renderer; :func:`run_figures` writes both of a run.
:class:`FigureWriter` renders runs' figures in worker processes while the caller goes on: a
figure pair of a 20 s run takes about 0.4 s to render, more than the run itself.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.data.output import atomic_write
from cosim.data.processes import init_worker, stop_workers

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def force_figure(data: np.ndarray, *, title: str, metric_start: float,
                 esr: float | None = None, nrmse: float | None = None) -> Figure:
    """True vs estimated damper force; the excluded transient is shaded."""
    from matplotlib.figure import Figure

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
    from matplotlib.figure import Figure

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


class FigureWriter:
    """:func:`run_figures` in ``workers`` processes (default: one per core); use as a context
    manager, or call :meth:`close`, which waits and returns every path written in order.

    The workers start at once and import matplotlib (0.3 s) while the caller runs its
    experiments; the caller itself never imports it."""

    def __init__(self, workers: int | None = None) -> None:
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        n = max(1, workers or os.cpu_count() or 1)
        self._pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context(method),
                                         initializer=init_worker, initargs=(os.getpid(),))
        for _ in range(n):  # starts the workers now
            self._pool.submit(_import_matplotlib)
        self._jobs: list[Future[Path]] = []

    def submit(self, data: np.ndarray, out_dir: str | Path, name: str, *, title: str,
               metric_start: float, esr: float, nrmse: float) -> None:
        """Queue the two figures of :func:`run_figures` (same arguments), one job each;
        errors surface in :meth:`close`."""
        out = Path(out_dir)
        self._jobs += [
            self._pool.submit(_force_png, data, out / f"{name}_force.png", title=title,
                              metric_start=metric_start, esr=esr, nrmse=nrmse),
            self._pool.submit(_accelerations_png, data, out / f"{name}_accelerations.png",
                              title=title)]

    def close(self) -> list[Path]:
        """Wait for every figure; the paths in submission order."""
        try:
            return [job.result() for job in self._jobs]
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._jobs = []

    def __enter__(self) -> FigureWriter:
        return self

    def abandon(self) -> None:
        """Stop the workers now, leaving any figure unwritten (after a failure or an
        interrupt)."""
        stop_workers(self._pool)
        self._jobs = []

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.close()
        else:
            self.abandon()


def _force_png(data: np.ndarray, path: Path, **kw: Any) -> Path:
    return save_figure(force_figure(data, **kw), path)


def _accelerations_png(data: np.ndarray, path: Path, *, title: str) -> Path:
    return save_figure(acceleration_figure(data, title=title), path)


def _import_matplotlib() -> None:
    import matplotlib.backends.backend_agg
    import matplotlib.figure  # noqa: F401
