"""Figures of a run: damper force (Figs 6, 7, 10, 11) and accelerations (Fig. 9).

The helpers build :class:`matplotlib.figure.Figure` objects and return them; they use no
pyplot state and never choose a backend, so importing this module changes nothing in the
caller's matplotlib session (a notebook keeps its inline backend). :func:`save_figure` writes
a figure as PNG with matplotlib's Agg renderer; :func:`run_figures` writes both of a run.
:class:`FigureWriter` renders runs' figures in worker processes while the caller goes on: a
figure pair of a 20 s run takes about 0.4 s to render in a warm worker (2026-12-15: 0.19 s
force, 0.19 s accelerations), more than the run itself.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import textwrap
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.data.output import atomic_write
from cosim.data.processes import init_worker, stop_workers

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: Width of the zoom panel of the force figure, s (chosen: 3-4 periods of the 7 Hz content of the
#: rough road, wide enough to see the phase, narrow enough to see both traces apart).
ZOOM = 0.5


def zoom_window(t: np.ndarray, force: np.ndarray, start: float,
                width: float = ZOOM) -> tuple[float, float]:
    """A ``width`` s window after ``start`` centred on the largest |force| (the whole metric
    window when it is shorter)."""
    keep = t >= start
    if not keep.any() or t[-1] - start <= width:
        return (float(start), float(t[-1]))
    k = int(np.argmax(np.where(keep, np.abs(force), -np.inf)))
    lo = min(max(float(t[k]) - width / 2, start), float(t[-1]) - width)
    return (lo, lo + width)


#: Columns of a full-run trace after :func:`envelope` (chosen: about two per pixel column of
#: the figures at 110 dpi, 9 in wide).
TRACE_POINTS = 2000


def envelope(t: np.ndarray, y: np.ndarray, points: int = TRACE_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """``t``, ``y`` reduced for drawing a whole run: per bin of ``2 * len(t) / points``
    samples, its minimum and maximum in time order, so every peak and trough is drawn where
    it is; shorter series are returned as they are."""
    n = len(t)
    per = 2 * n // points
    if per < 4:
        return t, y
    m = n // per * per
    ty, yy = t[:m].reshape(-1, per), y[:m].reshape(-1, per)
    lo, hi = np.argmin(yy, axis=1), np.argmax(yy, axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    rows = np.arange(len(yy))
    tt = np.column_stack([ty[rows, first], ty[rows, second]]).ravel()
    vv = np.column_stack([yy[rows, first], yy[rows, second]]).ravel()
    return np.concatenate([tt, t[m:]]), np.concatenate([vv, y[m:]])


#: Head room above the data of a panel with a legend, as a fraction of the data's range
#: (chosen: one legend row of 8 pt text fits in it on the 1.5-2.4 in panels, so the legend
#: covers no peak, the last bump's included).
LEGEND_ROOM = 0.45


def _limits_with_room(ax: Any, *series: np.ndarray) -> None:
    """y limits: the series' range, with :data:`LEGEND_ROOM` of it above for the legend."""
    lo = min(float(np.min(y)) for y in series)
    hi = max(float(np.max(y)) for y in series)
    span = (hi - lo) or 1.0
    ax.set_ylim(lo - 0.05 * span, hi + LEGEND_ROOM * span)


def _legend_row(ax: Any) -> None:
    """The panel's legend in one row in its head room (:func:`_limits_with_room`)."""
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles, labels, loc="upper right", fontsize=8, ncol=len(labels),
              handlelength=1.5, columnspacing=1.2, borderaxespad=0.3)


def _title(title: str, design: str | None, scores: str = "") -> str:
    """The title line, then the observer design the figure shows."""
    head = title + (f"   ({scores})" if scores else "")
    return head + (f"\nobserver: {design}" if design else "")


def force_figure(data: np.ndarray, *, title: str, metric_start: float,
                 esr: float | None = None, nrmse: float | None = None,
                 design: str | None = None) -> Figure:
    """True vs estimated damper force: the whole run (the excluded transient shaded), a zoom
    on :data:`ZOOM` s around the largest force where both traces can be told apart, and the
    estimation error F_D_hat - F_D with its RMS over the metric window. ``design`` (e.g.
    :meth:`ObserverDesign.label`) is named under the title."""
    from matplotlib.figure import Figure

    t = data["time"]
    true, est = data["plant.F_D"], data["observer.F_D_hat"]
    fig = Figure(figsize=(9, 7.2))
    # fixed margins, not constrained layout: the layout pass cost half of the rendering time
    # (right: room for the last x tick label, "20.0" of a 20 s run, at 110 dpi)
    fig.subplots_adjust(left=0.08, right=0.97, top=0.93 if design else 0.95, bottom=0.07,
                        hspace=0.42)
    full, zoom, err = fig.subplots(3, 1, gridspec_kw={"height_ratios": [1.2, 1.0, 0.8]})
    lo, hi = zoom_window(t, true, metric_start)
    near = slice(max(int(np.searchsorted(t, lo)) - 1, 0), int(np.searchsorted(t, hi)) + 1)
    for ax, traces in ((full, (envelope(t, true), envelope(t, est))),
                       (zoom, ((t[near], true[near]), (t[near], est[near])))):
        ax.plot(*traces[0], lw=1.0, color="k", label="$F_D$ (plant)")
        ax.plot(*traces[1], lw=0.9, color="tab:red", alpha=0.85,
                label=r"$\hat F_D$ (observer)")
        ax.set_ylabel("damper force [N]")
        ax.grid(alpha=0.3)
    full.axvspan(t[0], metric_start, color="0.9", label="transient (excluded)")
    full.axvspan(lo, hi, color="tab:orange", alpha=0.15, label="zoom below")
    scores = []
    if esr is not None:
        scores.append(f"ESR {esr:.4f}")
    if nrmse is not None:
        scores.append(f"NRMSE {100 * nrmse:.2f} %")
    # y=1.0: where matplotlib puts a title when nothing is above the axes, without its
    # search for what might be (3 titles, 0.05 s)
    full.set_title(_title(title, design, ", ".join(scores)), fontsize=10, y=1.0)
    full.set_xlim(t[0], t[-1])
    _limits_with_room(full, true, est)
    _legend_row(full)
    inside = (t >= lo) & (t <= hi)
    zoom.set_xlim(lo, hi)
    span = np.concatenate([true[inside], est[inside]]) if inside.any() else true
    pad = 0.05 * (float(np.ptp(span)) or 1.0)
    zoom.set_ylim(float(np.min(span)) - pad, float(np.max(span)) + pad)
    zoom.set_title(f"zoom: {lo:.2f} - {hi:.2f} s", fontsize=9, y=1.0)
    error = est - true
    window = t >= metric_start
    rms = float(np.sqrt(np.mean(error[window] ** 2))) if window.any() else float("nan")
    err.plot(*envelope(t, error), lw=0.8, color="tab:purple", label=r"$\hat F_D - F_D$")
    err.axhline(0.0, color="k", lw=0.5)
    err.axvspan(t[0], metric_start, color="0.9")
    err.set_title(f"estimation error (RMS {rms:.3g} N for t >= {metric_start:g} s)",
                  fontsize=9, y=1.0)
    if window.any():  # the transient's error would flatten the rest
        pad = 0.1 * (float(np.ptp(error[window])) or 1.0)
        err.set_ylim(float(error[window].min()) - pad, float(error[window].max()) + pad)
    err.set_ylabel("error [N]")
    err.set_xlabel("time [s]")
    err.set_xlim(t[0], t[-1])
    err.grid(alpha=0.3)
    return fig


#: Characters per line of the note under the acceleration figure (measured: a line of 172
#: characters of its 7.5 pt text ran past the 9 in width at 110 dpi; 150 end at 88 % of it).
NOTE_WIDTH = 150
#: Height of one line of the note, inches (7.5 pt text and its leading).
NOTE_LINE = 0.15

#: The road "moves fast" where |dz_r| exceeds this fraction of its largest value (chosen: on
#: the bumps it picks the bumps, on a rough road its peaks).
FAST_ROAD = 0.1


def unsprung_note(data: np.ndarray, metric_start: float) -> str | None:
    """Why the unsprung estimate departs where it does, with the run's own figures: its RMS
    error where the road moves fast and elsewhere (None without the road velocity)."""
    names = data.dtype.names or ()
    if "road.dz_r" not in names or "plant.acc_us_clean" not in names:
        return None
    keep = data["time"] >= metric_start
    speed = np.abs(data["road.dz_r"][keep])
    error = (data["observer.acc_us_hat"] - data["plant.acc_us_clean"])[keep]
    fast = speed > FAST_ROAD * (float(speed.max()) if speed.size else 0.0)
    if not fast.any() or fast.all():
        return None
    rms_fast = float(np.sqrt(np.mean(error[fast] ** 2)))
    rms_slow = float(np.sqrt(np.mean(error[~fast] ** 2)))
    return (f"Unsprung estimate vs the clean acceleration, t >= {metric_start:g} s: RMS error "
            f"{rms_fast:.3g} m/s\u00b2 where the road moves fast (|dz_r| > {FAST_ROAD:g} of its "
            f"peak), {rms_slow:.3g} m/s\u00b2 elsewhere.\nThe observer does not know the road "
            "velocity (eq 8 without its road term), which the tyre passes to the unsprung mass "
            "first: that is where its unsprung estimate can depart.")


#: Colours of the acceleration figure: the measurement a light band under the estimate, which
#: is the force figure's estimate colour (the two were both blue-black and could not be told
#: apart where they overlap).
MEASURED, ESTIMATED = "0.62", "tab:red"


def acceleration_figure(data: np.ndarray, *, title: str,
                        metric_start: float | None = None,
                        design: str | None = None) -> Figure:
    """Measured (noisy) vs estimated sprung and unsprung accelerations: the whole run on the
    left, on the right a :data:`ZOOM` s window around the largest force (the force figure's,
    else the largest measured sprung acceleration) where both traces can be told apart. With
    ``metric_start`` the transient is shaded and left out of the y range, and a note under the
    figure gives the unsprung estimate's error where the road moves fast and elsewhere
    (:func:`unsprung_note`). ``design`` is named under the title."""
    from matplotlib.figure import Figure

    t = data["time"]
    note = None if metric_start is None else unsprung_note(data, metric_start)
    # wrapped here, not by matplotlib's wrap=True (which measured it word by word, 0.06 s)
    lines = [line for par in (note or "").split("\n") for line in
             textwrap.wrap(par, NOTE_WIDTH)]
    below = 0.3 + NOTE_LINE * len(lines) if lines else 0.0  # inches under the x label
    above = 0.5 if design else 0.3  # inches over the panels: the title (and the design)
    height = 5.2 + below + above - 0.3
    fig = Figure(figsize=(9, height))
    # fixed margins, not constrained layout (see force_figure)
    fig.subplots_adjust(left=0.08, right=0.97, top=1 - above / height,
                        bottom=(0.45 + below) / height, hspace=0.16, wspace=0.16)
    axes = fig.subplots(2, 2, sharex="col", gridspec_kw={"width_ratios": [2.3, 1.0]})
    start = t[0] if metric_start is None else metric_start
    names = data.dtype.names or ()
    key = data["plant.F_D"] if "plant.F_D" in names else data["plant.acc_s"]
    lo, hi = zoom_window(t, key, start)
    near = slice(max(int(np.searchsorted(t, lo)) - 1, 0), int(np.searchsorted(t, hi)) + 1)
    for row, (key, label) in enumerate((("acc_s", r"$\ddot z_s$"),
                                        ("acc_us", r"$\ddot z_{us}$"))):
        full, zoom = axes[row]
        est, meas = data[f"observer.{key}_hat"], data[f"plant.{key}"]
        # the measurement a wide band, the estimate a thin line on it: both are seen where
        # they coincide and where they part
        full.plot(*envelope(t, meas), lw=1.6, color=MEASURED, label=f"{label} measured")
        full.plot(*envelope(t, est), lw=0.6, color=ESTIMATED, label=f"{label} estimated")
        zoom.plot(t[near], meas[near], lw=3.0, color=MEASURED, solid_capstyle="butt")
        zoom.plot(t[near], est[near], lw=0.9, color=ESTIMATED)
        after = t >= start
        if metric_start is not None and after.any():
            full.axvspan(t[0], metric_start, color="0.9", label="transient")
        full.axvspan(lo, hi, color="tab:orange", alpha=0.15, label="zoom right")
        _limits_with_room(full, est[after] if after.any() else est,
                          meas[after] if after.any() else meas)
        inside = (t >= lo) & (t <= hi)
        if inside.any():
            span = np.concatenate([est[inside], meas[inside]])
            pad = 0.06 * (float(np.ptp(span)) or 1.0)
            zoom.set_ylim(float(span.min()) - pad, float(span.max()) + pad)
        zoom.set_xlim(lo, hi)
        full.set_ylabel(f"{label} [m/s$^2$]")
        for ax in (full, zoom):
            ax.grid(alpha=0.3)
        _legend_row(full)
    axes[0][0].set_title(_title(title, design), fontsize=10, y=1.0, loc="left")
    axes[0][1].set_title(f"zoom: {lo:.2f} - {hi:.2f} s", fontsize=9, y=1.0)
    axes[1][0].set_xlabel("time [s]   (accelerations positive upwards, gravity removed)")
    axes[1][1].set_xlabel("time [s]")
    axes[1][0].set_xlim(t[0], t[-1])
    if lines:
        fig.text(0.01, 0.002, "\n".join(lines), fontsize=7.5, color="0.25", ha="left",
                 va="bottom")
    return fig


def run_figures(data: np.ndarray, out_dir: str | Path, name: str, *, title: str,
                metric_start: float, esr: float, nrmse: float,
                design: str | None = None) -> tuple[Path, Path]:
    """Write NAME_force.png and NAME_accelerations.png of one experiment run in ``out_dir``."""
    out = Path(out_dir)
    return (save_figure(force_figure(data, title=title, metric_start=metric_start, esr=esr,
                                     nrmse=nrmse, design=design), out / f"{name}_force.png"),
            save_figure(acceleration_figure(data, title=title, metric_start=metric_start,
                                            design=design),
                        out / f"{name}_accelerations.png"))


#: zlib level of the PNGs (chosen: level 1 encodes a figure in 0.02 s instead of 0.04 s at
#: PIL's default 6, for files about 13 % larger, ~0.2 MB).
PNG_OPTIONS = {"compress_level": 1}


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG at ``path`` (folders created), with the Agg renderer."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)  # attaches itself to fig: no pyplot, no global backend
    return atomic_write(path, lambda fh: fig.savefig(fh, dpi=110, format="png",
                                                     pil_kwargs=PNG_OPTIONS), binary=True,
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
               metric_start: float, esr: float, nrmse: float,
               design: str | None = None) -> None:
        """Queue the two figures of :func:`run_figures` (same arguments), one job each;
        errors surface in :meth:`close`."""
        out = Path(out_dir)
        self._jobs += [
            self._pool.submit(_force_png, data, out / f"{name}_force.png", title=title,
                              metric_start=metric_start, esr=esr, nrmse=nrmse, design=design),
            self._pool.submit(_accelerations_png, data, out / f"{name}_accelerations.png",
                              title=title, metric_start=metric_start, design=design)]

    def close(self) -> list[Path]:
        """Wait for every figure; the paths in submission order. Interrupted (or a figure
        failing) while it waits, it stops the workers at once (:meth:`abandon`) and raises."""
        try:
            paths = [job.result() for job in self._jobs]
        except BaseException:
            self.abandon()
            raise
        self._pool.shutdown(wait=True)
        self._jobs = []
        return paths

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


def _accelerations_png(data: np.ndarray, path: Path, **kw: Any) -> Path:
    return save_figure(acceleration_figure(data, **kw), path)


def _import_matplotlib() -> None:
    """A worker's warm-up while the caller runs: import matplotlib and render a tiny figure
    with a mathtext label, so that the first real figure finds the fonts and the mathtext
    parser loaded (about a third of a first figure's time otherwise)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1))
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label=r"$\hat F_D$")
    ax.set_title("warm-up", fontsize=9)
    ax.legend(fontsize=8)
    FigureCanvasAgg(fig)
    fig.savefig(io.BytesIO(), dpi=110, format="png")
