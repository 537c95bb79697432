"""An identification recording checked and split: the fields it needs, the channels of the
residual, the fit part (after an optional transient) and the validation part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.errors import CosimUserError, UsageError
from cosim.hil.replay import Recording
from cosim.identify.nuisances import INITIAL_STATE, MAX_DUTY_DELAY, duty_lead
from cosim.identify.plant import ROADS

#: The logical fields of an identification recording (``--columns`` maps them): replay's,
#: plus the road displacement under the wheel (required) and the LVDT's deflection.
FIELDS = ("time", "acc_s", "acc_us", "u", "F_D", "z_r", "z_def")
#: Measured channels that can enter the residual, and the plant output each is compared with.
CHANNELS = {"F_D": "F_D", "z_def": "z_def", "acc_s": "acc_s_clean", "acc_us": "acc_us_clean"}
#: Channels that measure the damper: a recording needs one of them.
DAMPER_CHANNELS = ("F_D", "z_def")
UNITS = {"F_D": "N", "z_def": "m", "acc_s": "m/s2", "acc_us": "m/s2"}

#: Least lengths: the fit part after the transient, and the validation part, s.
MIN_FIT_SECONDS = 1.0
MIN_VALIDATION_SECONDS = 0.5
MIN_SAMPLES = 200


class IdentificationError(CosimUserError, ValueError):
    """A recording cannot be identified from, or a fit failed; the message names the file."""


@dataclass(frozen=True)
class Data:
    """A recording checked for identification, split into its fit and validation parts."""

    path: Path
    time: np.ndarray
    z_r: np.ndarray
    u: np.ndarray
    measured: dict[str, np.ndarray]  # channel -> samples, the channels of the residual
    n_fit: int  # samples [0, n_fit) are the fit part, [n_fit, n) the validation part
    first: int  # first sample of the fit part's residual (after the transient)
    road: str = "spline"  # how the road is taken between samples (cosim.identify.plant)
    u_delay: float | None = None  # s, when the duty acts after its sample; None: fitted

    @property
    def spacing(self) -> float:
        """The median sample spacing, s."""
        return float(np.median(np.diff(self.time)))

    @property
    def primary(self) -> str:
        """The channel the candidates are ranked by: the force when measured, else the
        deflection."""
        return next(c for c in DAMPER_CHANNELS if c in self.measured)

    @property
    def validation_start(self) -> float:
        return float(self.time[self.n_fit])


#: s, the widest median sample spacing a fit takes (chosen: 50 Hz, five samples per period
#: of a 1:5 rig's 10 Hz wheel-hop mode; a time column in ms reads 1 000 times wider).
MAX_SPACING = 0.02


def prepare(rec: Recording, *, validation: float = 0.3, transient: float = 0.0,
            outputs: Sequence[str] | None = None, road: str = "spline",
            u_delay: float | None = None) -> Data:
    """Check a recording (loaded with :data:`FIELDS`) for identification and split it.

    ``road`` and ``u_delay`` say how the road and the duty are taken between samples
    (:mod:`cosim.identify.plant`); ``u_delay`` None fits the duty's delay.

    Raises :class:`IdentificationError` naming the file for: no road column, neither force nor
    deflection, too short a recording, a duty or a road that never varies in the fit part.
    """
    if road not in ROADS:
        raise UsageError(f"--road: one of {', '.join(ROADS)}, got {road!r}")
    src = rec.path
    z_r = rec.column("z_r")
    if z_r is None:
        raise IdentificationError(f"{src}: missing column for z_r, the road displacement "
                                  "under the wheel (the rig actuator's position), which drives "
                                  "the simulated quarter car (map it with --columns z_r=NAME)")
    if not 0.05 <= validation <= 0.8:
        raise UsageError(f"--validation: a fraction in [0.05, 0.8], got {validation!r}")
    if not 0 <= transient < math.inf:
        raise UsageError(f"--transient: a time >= 0 s, got {transient!r}")
    chosen = _chosen_channels(rec, outputs)
    t = rec.time
    _check_spacing(src, t, u_delay)
    n_fit, first = _split(src, t, validation, transient)
    _check_excitation(src, rec.u[:n_fit], z_r[:n_fit])
    measured = _measured(rec, chosen, first, n_fit)
    return Data(src, t, np.asarray(z_r, dtype=float), rec.u, measured, n_fit, first, road,
                u_delay)


def _chosen_channels(rec: Recording, outputs: Sequence[str] | None) -> list[str]:
    """The channels of the residual: ``outputs``, else every one the recording has."""
    src = rec.path
    present = [c for c in CHANNELS if rec.column(c) is not None]
    chosen = list(outputs) if outputs else present
    for c in chosen:
        if c not in CHANNELS:
            raise UsageError(f"--outputs: unknown channel {c!r} (channels: "
                                      f"{', '.join(CHANNELS)})")
        if c not in present:
            raise IdentificationError(f"{src}: --outputs names {c}, which the recording has "
                                      "no column for")
    if not any(c in chosen for c in DAMPER_CHANNELS):
        raise IdentificationError(f"{src}: no measured damper force (F_D, a load cell) or "
                                  "deflection (z_def, an LVDT) to fit the damper to (map the "
                                  "columns with --columns F_D=NAME,z_def=NAME)")
    return chosen


def _check_spacing(src: Path, t: np.ndarray, u_delay: float | None) -> None:
    """The samples close enough for a fit, and a given duty delay within the search's."""
    spacing = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if spacing > MAX_SPACING:
        raise IdentificationError(
            f"{src}: the samples are {spacing:g} s apart (the median spacing of the time "
            f"column): the fit needs at least {1 / MAX_SPACING:g} samples per second. Is the "
            "time in milliseconds? cosim reads seconds: convert the column")
    lead = duty_lead(spacing)
    if u_delay is not None and not -lead <= u_delay <= MAX_DUTY_DELAY:
        raise UsageError(f"--duty-delay: fit, or a time in [{-lead:g}, {MAX_DUTY_DELAY:g}] s "
                         f"(at this recording's {spacing:g} s spacing), got {u_delay!r}")


def _split(src: Path, t: np.ndarray, validation: float, transient: float) -> tuple[int, int]:
    """(n_fit, first): where the validation part starts, where the fit's residual starts."""
    duration = float(t[-1] - t[0])
    t_val = float(t[0]) + (1.0 - validation) * duration
    n_fit = int(np.searchsorted(t, t_val))
    first = int(np.searchsorted(t, t[0] + transient - 1e-12))
    need = (transient + MIN_FIT_SECONDS) / (1.0 - validation)
    need = max(need, MIN_VALIDATION_SECONDS / validation)
    if (duration < need - 1e-9 or n_fit - first < MIN_SAMPLES
            or len(t) - n_fit < MIN_SAMPLES // 2):
        raise IdentificationError(
            f"{src}: too short to identify from: {duration:.3g} s in {len(t)} samples; needs at "
            f"least {need:.3g} s ({transient:g} s transient and {MIN_FIT_SECONDS:g} s to fit, "
            f"{validation:.0%} of it kept for validation, >= {MIN_VALIDATION_SECONDS:g} s) and "
            f"{MIN_SAMPLES} samples to fit")
    return n_fit, first


def _check_excitation(src: Path, u_fit: np.ndarray, z_r_fit: np.ndarray) -> None:
    """A duty that varies and a road that moves in the fit part."""
    if float(np.ptp(u_fit)) < 1e-6:
        raise IdentificationError(
            f"{src}: the duty u never varies in the fit part (always {u_fit[0]:g}): the "
            "yield force f_c and the damper's lag cannot be told apart from the motion alone; "
            "record with a varying duty (e.g. the random PWM of section 4.1)")
    if float(np.ptp(z_r_fit)) == 0.0:
        raise IdentificationError(f"{src}: the road z_r never moves in the fit part: nothing "
                                  "excites the damper")


def _measured(rec: Recording, chosen: list[str], first: int, n_fit: int
              ) -> dict[str, np.ndarray]:
    """The chosen channels' samples, none of them constant in the fit part."""
    src = rec.path
    measured = {c: np.asarray(rec.column(c), dtype=float) for c in CHANNELS if c in chosen}
    for c, values in measured.items():  # a flat channel has no scale to weigh its residual by
        if float(np.ptp(values[first:n_fit])) == 0.0:
            others = ",".join(k for k in measured if k != c)
            raise IdentificationError(
                f"{src}: column {c} is constant in the fit part (always {values[first]:g}): "
                "is the sensor unplugged? Leave it out"
                + (f" with --outputs {others}" if others else "") + " or fix the recording")
    return measured

def initial_bounds(data: Data) -> dict[str, float]:
    """The search bound of each initial state: :data:`INITIAL_STATE`'s, narrowed to twice
    what the recording shows where it measures the quantity (the deflection by the LVDT,
    the ER force by the load cell's whole force): a wrong damper structure otherwise buys a
    better fit of its first second with a start no rig had."""
    out = {n: v[1] for n, v in INITIAL_STATE.items()}
    for name, channel in (("x0_z_def", "z_def"), ("x0_F_ER", "F_D")):
        if channel in data.measured:
            seen = 2.0 * float(np.max(np.abs(data.measured[channel][:data.n_fit])))
            out[name] = min(out[name], max(seen, 10 * INITIAL_STATE[name][0]))
    return out
