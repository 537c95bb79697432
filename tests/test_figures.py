"""Figures people read: readable sweep axes with units, readable heat-map values, no ESR
against seed numbers, and the acceleration figure's note on the unsprung estimate."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cosim.experiments.plots import acceleration_figure, unsprung_note
from cosim.sweep.plots import axis_label, heatmap, is_seed, sweep_figures, text_colour
from cosim.sweep.spec import Axis


@pytest.mark.parametrize(("name", "label"), [
    ("plant.tau", "Damper time constant [s] (plant.tau)"),
    ("design.alpha", "decay rate alpha [1/s] (design.alpha)"),
    ("road.speed", "Vehicle speed [m/s] (road.speed)"),
    ("model.m_s", "Sprung mass [kg] (model.m_s)"),
    ("design.performance", "performance output (design.performance)"),
])
def test_sweep_axes_have_readable_names_and_units(name: str, label: str) -> None:
    assert axis_label(name) == label


def test_heatmap_values_are_black_on_light_cells_and_white_on_dark() -> None:
    assert text_colour((1.0, 1.0, 0.6, 1.0)) == "k"  # viridis's yellow end
    assert text_colour((0.27, 0.0, 0.33, 1.0)) == "w"  # viridis's purple end


def _rows(seed_axis: bool) -> tuple[SimpleNamespace, list[dict[str, object]]]:
    axes = [Axis("plant.tau", "float", (0.04, 0.06)), Axis("design.alpha", "float", (5.0, 10.0))]
    if seed_axis:
        axes.append(Axis("plant.noise_seed", "int", (), ("integers", 0, 1000)))
    scenarios = [SimpleNamespace(name="test2"), SimpleNamespace(name="test4")]
    rng = np.random.default_rng(1)
    rows = []
    for sc in scenarios:
        for tau in (0.04, 0.06):
            for alpha in (5.0, 10.0):
                for seed in range(6 if seed_axis else 1):
                    rows.append({"scenario": sc.name, "status": "ok", "plant.tau": tau,
                                 "design.alpha": alpha, "plant.noise_seed": seed * 97,
                                 "esr": float(0.01 + 0.01 * rng.random())})
    spec = SimpleNamespace(name="s", scenarios=scenarios, axes=axes, grid=axes[:2])
    return spec, rows


def test_no_figure_of_esr_against_seed_numbers(tmp_path: Path) -> None:
    spec, rows = _rows(seed_axis=True)
    assert is_seed("plant.noise_seed") and is_seed("road.iso_seed") and is_seed("pwm.seed")
    assert not is_seed("plant.tau")
    names = {p.name for p in sweep_figures(spec, rows, tmp_path)}  # type: ignore[arg-type]
    assert names == {"sweep_esr_vs_plant_tau.png", "sweep_esr_vs_design_alpha.png",
                     "sweep_esr_spread.png", "sweep_esr_heatmap.png"}
    fig = heatmap(spec, rows)  # type: ignore[arg-type]
    texts = [t for ax in fig.axes for t in ax.texts]
    assert len(texts) == 8 and all(t.get_fontsize() >= 7 for t in texts)
    assert "Damper time constant [s]" in fig.axes[0].get_ylabel()


def test_acceleration_note_gives_the_runs_own_figures() -> None:
    t = np.arange(0.0, 3.0, 1e-3)
    names = ("time", "road.dz_r", "plant.acc_s", "plant.acc_us", "plant.acc_us_clean",
             "observer.acc_s_hat", "observer.acc_us_hat")
    data = np.zeros(len(t), dtype=[(n, "f8") for n in names])
    data["time"] = t
    bump = (t > 2.0) & (t < 2.1)
    data["road.dz_r"][bump] = 0.2  # m/s
    data["plant.acc_us_clean"] = np.sin(40 * t)
    data["plant.acc_us"] = data["plant.acc_us_clean"]
    data["observer.acc_us_hat"] = data["plant.acc_us_clean"] + np.where(bump, 2.0, 0.1)
    note = unsprung_note(data, 1.0)
    assert note and "RMS error 2 m/s" in note and "0.1 m/s" in note and "road term" in note
    fig = acceleration_figure(data, title="t", metric_start=1.0)
    assert any(" ".join(note.split()) == " ".join(txt.get_text().split()) for txt in fig.texts)
    assert unsprung_note(data[["time", "plant.acc_us"]], 1.0) is None  # a replay: no road


def test_envelope_keeps_every_extreme_in_time_order() -> None:
    """The full-run traces are drawn from a min/max envelope: every bin's peak and trough at
    its own time, so the figure shows each extreme of the run where it happened."""
    from cosim.experiments.plots import envelope

    rng = np.random.default_rng(3)
    t = np.arange(20001) * 1e-3
    y = rng.standard_normal(t.size)
    te, ye = envelope(t, y)
    assert 0 < te.size <= 2100 and np.all(np.diff(te) >= 0)
    assert ye.max() == y.max() and ye.min() == y.min()
    assert np.array_equal(ye, y[np.searchsorted(t, te)])  # drawn points are real samples
    short = t[:500], y[:500]
    assert all(a is b for a, b in zip(envelope(*short), short, strict=True))


def test_run_figures_keep_their_text_inside_the_image(tmp_path: Path) -> None:
    """The note under the acceleration figure ran past the right edge (a 172-character line
    at 7.5 pt), and the last x tick label of both figures ("20.0") was cut: no ink may touch
    the image's right edge, and the note is wrapped to its width."""
    from PIL import Image

    from cosim.experiments.plots import NOTE_WIDTH, force_figure, save_figure

    t = np.arange(0.0, 20.0, 1e-3)
    names = ("time", "road.dz_r", "plant.F_D", "observer.F_D_hat", "plant.acc_s",
             "plant.acc_us", "plant.acc_us_clean", "observer.acc_s_hat", "observer.acc_us_hat")
    data = np.zeros(len(t), dtype=[(n, "f8") for n in names])
    data["time"] = t
    for k, n in enumerate(names[1:]):
        data[n] = np.sin((k + 3) * t) * (1 + k)
    data["road.dz_r"][(t > 5) & (t < 5.2)] = 1.0
    acc = acceleration_figure(data, title="Test 2: Rough road with fixed 35 % PWM input",
                              metric_start=1.0)
    (note,) = acc.texts
    assert note.get_text().count("\n") >= 2
    assert all(len(line) <= NOTE_WIDTH for line in note.get_text().split("\n"))
    force = force_figure(data, title="Test 2: Rough road with fixed 35 % PWM input",
                         metric_start=1.0, esr=0.0039, nrmse=0.0099)
    for name, fig in (("acc", acc), ("force", force)):
        image = np.asarray(Image.open(save_figure(fig, tmp_path / f"{name}.png")).convert("L"))
        assert (image[:, -3:] < 200).sum() == 0, name


def _bumps_run() -> np.ndarray:
    """A 20 s run whose largest force is the last bump's, at the right edge (where the
    legends sat)."""
    t = np.arange(0.0, 20.0, 1e-3)
    names = ("time", "plant.F_D", "observer.F_D_hat", "plant.acc_s", "plant.acc_us",
             "observer.acc_s_hat", "observer.acc_us_hat")
    data = np.zeros(len(t), dtype=[(n, "f8") for n in names])
    data["time"] = t
    pulse = sum(np.exp(-((t - c) / 0.05) ** 2) * (1 + 0.2 * k)
                for k, c in enumerate((2.0, 8.0, 14.0, 19.6)))
    for k, n in enumerate(names[1:]):
        data[n] = 10.0 * pulse * (1 + 0.01 * k)
    return data


def test_legends_cover_no_data_not_even_the_last_bumps_peak() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from cosim.experiments.plots import force_figure

    data = _bumps_run()
    for fig in (force_figure(data, title="bumps", metric_start=1.0),
                acceleration_figure(data, title="bumps", metric_start=1.0)):
        FigureCanvasAgg(fig).draw()
        legends = [(ax, ax.get_legend()) for ax in fig.axes if ax.get_legend()]
        assert legends
        for ax, legend in legends:
            box = legend.get_window_extent()
            for line in ax.get_lines():
                xy = ax.transData.transform(line.get_xydata())
                inside = ((xy[:, 0] > box.x0) & (xy[:, 0] < box.x1) & (xy[:, 1] > box.y0)
                          & (xy[:, 1] < box.y1))
                assert not inside.any(), (line.get_label(), xy[inside][:3])


def test_estimated_and_measured_accelerations_are_told_apart_and_zoomed() -> None:
    from matplotlib.colors import to_rgb

    from cosim.experiments.plots import ZOOM

    fig = acceleration_figure(_bumps_run(), title="bumps", metric_start=1.0)
    full = fig.axes[0]
    colours = {line.get_label().split()[-1]: np.array(to_rgb(line.get_color()))
               for line in full.get_lines()}
    assert np.linalg.norm(colours["estimated"] - colours["measured"]) > 0.5
    zooms = [ax for ax in fig.axes if ax.get_title().startswith("zoom")]
    assert len(zooms) == 1 and len(fig.axes) == 4
    assert np.isclose(np.diff(fig.axes[1].get_xlim())[0], ZOOM)
    lo, hi = fig.axes[1].get_xlim()
    assert lo <= 19.6 <= hi  # around the largest force


def test_figures_name_the_design_they_show() -> None:
    from cosim.experiments.plots import force_figure

    data = _bumps_run()
    label = "discrete h2 at 1 ms, scheduled on 5 duties"
    force = force_figure(data, title="bumps", metric_start=1.0, design=label)
    acc = acceleration_figure(data, title="bumps", metric_start=1.0, design=label)
    for fig in (force, acc):
        titles = [ax.get_title(loc) for ax in fig.axes for loc in ("center", "left")]
        assert any(f"observer: {label}" in t for t in titles), titles
