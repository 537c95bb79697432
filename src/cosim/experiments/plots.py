"""PNG figures of a run: damper force (Figs 6, 7, 10, 11) and accelerations (Fig. 9)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display needed

import matplotlib.pyplot as plt
import numpy as np

from cosim.errors import CosimUserError


def force_figure(data: np.ndarray, path: str | Path, *, title: str, metric_start: float,
                 esr: float | None = None, nrmse: float | None = None) -> Path:
    """True vs estimated damper force; the excluded transient is shaded."""
    t = data["time"]
    fig, ax = plt.subplots(figsize=(9, 3.6), layout="constrained")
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
    return save_figure(fig, path)


def acceleration_figure(data: np.ndarray, path: str | Path, *, title: str) -> Path:
    """Measured (noisy) vs estimated sprung and unsprung accelerations."""
    t = data["time"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True, layout="constrained")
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
    return save_figure(fig, path)


def run_figures(data: np.ndarray, out_dir: str | Path, name: str, *, title: str,
                metric_start: float, esr: float, nrmse: float) -> tuple[Path, Path]:
    """NAME_force.png and NAME_accelerations.png of one experiment run in ``out_dir``."""
    out = Path(out_dir)
    return (force_figure(data, out / f"{name}_force.png", title=title,
                         metric_start=metric_start, esr=esr, nrmse=nrmse),
            acceleration_figure(data, out / f"{name}_accelerations.png", title=title))


def save_figure(fig: plt.Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG at ``path`` (folders created) and close it."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise CosimUserError(f"{path}: cannot write figure ({exc})") from None
    finally:
        plt.close(fig)
    return path
