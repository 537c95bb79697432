"""Discrete-time designs at the sample time: checked against independent computations."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from cosim.design import ObserverDesign, design, verify
from cosim.design.discrete import closed_loop, process_input, verify_discrete
from cosim.design.observer_model import observer_model
from cosim.design.settings import DesignSettings
from cosim.errors import DesignError
from cosim.vehicle.params import load_parameters

P = load_parameters()
RIG = dict(damper_lag="field", filter_cutoff=200.0, bias_states=True)


def _settings(**kw: object) -> DesignSettings:
    base = dict(time="discrete", sample_time=0.005, method="h2", road_weight=2e-4,
                model_error_weight=300.0, bias_weight=1e-4)
    return DesignSettings(**{**base, **kw})


@pytest.mark.parametrize("structure", [{}, {"bias_states": True}, RIG])
def test_h2_design_is_the_steady_state_kalman_gain(structure: dict) -> None:
    """For the same weights the H2-optimal a posteriori gain is Kalman's (Riccati, scipy)."""
    s = _settings(**structure)
    d = design(P, s)
    m = observer_model(P, s.structure)
    from cosim.design.discrete import _expm

    Ad = _expm(m.A, s.sample_time)
    Bw = process_input(m, s, s.sample_time)
    R = np.diag(np.square(P.dC))
    Pm = solve_discrete_are(Ad.T, m.C.T, Bw @ Bw.T + 1e-18 * np.eye(m.n), R)
    K = Pm @ m.C.T @ np.linalg.inv(m.C @ Pm @ m.C.T + R)
    got = s.sample_time * np.asarray(d.L)
    # the same optimum: the Kalman gain's H2 norm (the RMS force error), and the same error
    # dynamics (the gain itself is ill-defined along weakly observable directions)
    kf = replace(d, L=K / s.sample_time)
    assert d.h2_force == pytest.approx(verify_discrete(kf)[1], rel=1e-4)
    ev_got = np.sort(np.abs(np.linalg.eigvals(closed_loop(m, got, s.sample_time))))
    ev_kf = np.sort(np.abs(np.linalg.eigvals(closed_loop(m, K, s.sample_time))))
    np.testing.assert_allclose(ev_got, ev_kf, atol=1e-3)


def test_methods_trade_h2_against_hinf() -> None:
    h2, hinf, mixed = (design(P, _settings(method=k, mixed_bound=1.1, **RIG))
                       for k in ("h2", "hinf", "mixed"))
    assert h2.h2_force <= mixed.h2_force * (1 + 1e-3) <= hinf.h2_force * (1 + 1e-3)
    assert hinf.hinf_force <= mixed.hinf_force * (1 + 1e-3)
    assert mixed.hinf_force <= mixed.gamma * (1 + 1e-6)
    assert mixed.gamma == pytest.approx(1.1 * hinf.gamma, rel=1e-3)


def test_robust_duty_makes_the_slope_vertex_decay() -> None:
    s = _settings(robust_duty=0.35, decay=0.5, **RIG)
    d = design(P, s)
    m = observer_model(P, s.structure)
    K = s.sample_time * np.asarray(d.L)
    for rho in (0.0, 0.35 * P.f_c):
        A = m.slope_vertex(rho)
        assert np.abs(np.linalg.eigvals(closed_loop(m, K, s.sample_time, A))).max() <= (
            np.exp(-0.5 * s.sample_time) * (1 + 1e-6))


@pytest.mark.parametrize("method", ["hinf", "h2"])
@pytest.mark.parametrize("structure", [{}, RIG])
def test_no_model_error_channel_is_a_valid_design(method: str, structure: dict) -> None:
    """model_error_weight = 0 leaves F_ER without process noise (it is then exactly
    predictable): a valid request, which once broke the solver's coordinates."""
    s = _settings(method=method, model_error_weight=0.0, robust_duty=0.35, **structure)
    d = design(P, s)
    assert np.isfinite(d.h2_force) and np.all(np.abs(d.poles) < 1.0)


def test_discrete_record_round_trip_and_recheck(tmp_path: Path) -> None:
    d = design(P, _settings(method="mixed", robust_duty=0.35, **RIG))
    path = tmp_path / "d.json"
    d.to_json(path)
    back = ObserverDesign.from_json(path)
    np.testing.assert_array_equal(back.L, d.L)
    assert back.to_dict() == d.to_dict() and back.settings == d.settings
    assert back.fmu_parameters() == d.fmu_parameters()
    assert back.fmu_parameters()["design_step"] == 0.005
    data = json.loads(path.read_text())
    data["L"][4][0] *= 1e4  # an F_ER gain that destabilises the filter
    with pytest.raises(DesignError, match="verification failed"):
        ObserverDesign.from_dict(data, "tampered")
    with pytest.raises(DesignError, match="verification failed"):
        verify(replace(d, gamma=d.hinf_force * 0.5))


def test_bad_discrete_requests_fail_with_a_reason() -> None:
    with pytest.raises(DesignError, match="sample_time must be in"):
        design(P, _settings(sample_time=0.0))
    with pytest.raises(DesignError, match="infeasible"):
        design(P, _settings(decay=2000.0))  # faster than any sample can correct
    cont = replace(_settings(**RIG), time="continuous")
    with pytest.raises(DesignError, match="anti-alias filter's poles"):
        design(P, cont)


SCHED = dict(RIG, predict_substep=5e-4, schedule_points=3)


def test_the_design_verifies_the_prediction_the_fmu_computes() -> None:
    """Held over a 5 ms sample, the damper's slope at full duty makes the prediction itself
    unstable (the explicit step of a mode far faster than the sample); sub-steps of 0.5 ms
    keep it stable, and a one-gain design robust to full duty is verified on that map."""
    from cosim.design.discrete import prediction_map

    m = observer_model(P, DesignSettings(**RIG).structure)
    held = prediction_map(m, 0.005, 0.0, P.f_c)
    sub = prediction_map(m, 0.005, 5e-4, P.f_c)
    assert np.abs(np.linalg.eigvals(held)).max() > 2.0
    assert np.abs(np.linalg.eigvals(sub)).max() <= 1.0 + 1e-9
    d = design(P, _settings(robust_duty=1.0, predict_substep=5e-4, **RIG))
    K = 0.005 * np.asarray(d.L)
    A = closed_loop(m, K, 0.005, substep=5e-4, rho=P.f_c)
    assert np.abs(np.linalg.eigvals(A)).max() < 1.0


def test_a_schedule_holds_at_every_duty_and_slope() -> None:
    """Each point's gain decays at every slope of the damper at its duty (and the
    interpolated gain between points too): checked here on a finer grid than the
    verification's."""
    d = design(P, _settings(**SCHED))
    assert d.scheduled and list(d.schedule_duty) == [0.0, 0.5, 1.0]
    np.testing.assert_array_equal(d.schedule_L[0], d.L)
    m = observer_model(P, d.settings.structure)
    for u in np.linspace(0.0, 1.0, 9):
        k = min(int(u / 0.5), 1)
        a = (u - 0.5 * k) / 0.5
        K = 0.005 * ((1 - a) * d.schedule_L[k] + a * d.schedule_L[k + 1])
        for rho in np.linspace(0.0, u * P.f_c, 7):
            A = closed_loop(m, K, 0.005, substep=5e-4, rho=float(rho))
            assert np.abs(np.linalg.eigvals(A)).max() < 1.0


def test_scheduled_record_round_trip_and_tampering(tmp_path: Path) -> None:
    d = design(P, _settings(**SCHED))
    path = tmp_path / "s.json"
    d.to_json(path)
    back = ObserverDesign.from_json(path)
    np.testing.assert_array_equal(back.schedule_L, d.schedule_L)
    assert back.to_dict() == d.to_dict() and back.fmu_parameters() == d.fmu_parameters()
    fp = d.fmu_parameters()
    assert fp["schedule_points"] == 3 and fp["schedule_u2"] == 0.5 and fp["schedule_u3"] == 1.0
    assert fp["L3_51"] == d.schedule_L[2][4][0] and fp["predict_substep"] == 5e-4
    data = json.loads(path.read_text())
    data["schedule"]["L"][2][4][0] *= 1e4  # the full-duty point's F_ER gain
    with pytest.raises(DesignError, match=r"verification failed.*at duty 0.75 \(interpolated"):
        ObserverDesign.from_dict(data, "tampered")
    data = json.loads(path.read_text())
    del data["schedule"]
    with pytest.raises(Exception, match="schedule"):
        ObserverDesign.from_dict(data, "no schedule")
