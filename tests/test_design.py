"""The verified H-infinity observer design (cosim.design)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.design import ObserverDesign, design_observer, error_system, verify
from cosim.errors import DesignError
from cosim.vehicle.params import load_parameters

P = load_parameters()


@pytest.fixture(scope="module")
def default_design() -> ObserverDesign:
    return design_observer(P)


def _sweep_max(sys, w_lo: float = 1e-3, w_hi: float = 1e5) -> float:
    """Largest singular value of C (jwI - A)^-1 B on a dense grid, refined around its peak."""
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    eye = np.eye(A.shape[0])

    def gains(w: np.ndarray) -> np.ndarray:
        G = C @ np.linalg.solve(1j * w[:, None, None] * eye - A, np.broadcast_to(
            B, (len(w), *B.shape)))
        return np.linalg.svd(G, compute_uv=False)[:, 0]

    w = np.concatenate([[0.0], np.logspace(np.log10(w_lo), np.log10(w_hi), 20000)])
    g = gains(w)
    for _ in range(3):  # zoom on the peak
        k = int(np.argmax(g))
        lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
        w = np.linspace(lo, hi, 2001)
        g = gains(w)
    return float(g.max())


def test_default_design_verifies(default_design: ObserverDesign) -> None:
    d = default_design
    assert d.verified and d.L.shape == (5, 2) and d.P.shape == (5, 5)
    assert (d.alpha, d.radius, d.formulation, d.performance) == (10.0, 300.0, "separate",
                                                                 "force")
    assert np.all(d.poles.real <= -d.alpha * (1 - 1e-6))
    assert np.all(np.abs(d.poles) <= d.radius * (1 + 1e-6))
    assert 0 < d.hinf_norm <= d.gamma * (1 + 1e-6)
    assert d.hinf_force == d.hinf_norm  # force output: the same channel
    assert np.all(np.linalg.eigvalsh(d.P) > 0)
    assert d.params == P and d.solve_time > 0 and d.solver == "CLARABEL"


def test_design_record_is_immutable(default_design: ObserverDesign) -> None:
    with pytest.raises(ValueError):
        default_design.L[0, 0] = 1.0
    with pytest.raises(AttributeError):
        default_design.gamma = 0.0  # type: ignore[misc]


def test_literal_paper_design_verifies_or_is_refused() -> None:
    try:
        d = design_observer(P, alpha=10.0, formulation="paper", performance="states")
    except DesignError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert np.all(d.poles.real <= -10.0 * (1 - 1e-6))
    assert d.hinf_norm <= d.gamma * (1 + 1e-6) + 1e-12


def test_literal_paper_design_is_the_decoupled_limit() -> None:
    """gamma's infimum 0 is reached: L dC = dB to rounding, the w channel's norm 0."""
    d = design_observer(P, alpha=10.0, formulation="paper", performance="states")
    dB = np.array([0.0, 0.0, -1.0, 0.0, 0.0])
    assert np.abs(d.L @ np.array(P.dC) - dB).max() < 1e-14
    assert d.gamma == 0.0 and d.hinf_norm < 1e-14 and d.hinf_force < 1e-14
    assert np.isclose(np.trace(d.P), 1.0) and np.all(np.linalg.eigvalsh(d.P) > 0)
    assert np.all(np.abs(d.poles) <= d.radius * (1 + 1e-6))


#: Clarabel's own tolerances, loosened: the literal design's gain must not follow them.
_LOOSE = {"tol_gap_abs": 1e-5, "tol_gap_rel": 1e-5, "tol_feas": 1e-5}


def test_literal_paper_gain_is_pinned(monkeypatch: pytest.MonkeyPatch) -> None:
    """The gain is one point (the analytic centre of gamma -> 0), not wherever a solver stops
    on a flat optimum: loosened solver tolerances, another diagonal scaling of the states and
    another start (the solver's point instead of the placed poles) give the same gain to
    1e-7, entry by entry (measured: 1e-8). Minimising gamma in (19) itself gave L_41 = 1.07e-2,
    1.14e-2, 2.30e-2 under three BLAS kernels, and moved by 4e-5 with looser tolerances."""
    from cosim.design import lmi

    def paper() -> np.ndarray:
        return design_observer(P, alpha=10.0, formulation="paper", performance="states").L

    L = paper()
    balanced = lmi._balanced

    def rescaled(model: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T, _, _ = balanced(model)  # type: ignore[arg-type]
        T = T @ np.diag([4.0, 0.5, 2.0, 0.25, 8.0])  # still x = T x_s, other numbers
        Ti = np.linalg.inv(T)
        return T, Ti @ model.A @ T, model.C @ T  # type: ignore[attr-defined]

    variants = {}
    with monkeypatch.context() as m:
        m.setattr(lmi, "_solver_options", lambda solver: dict(_LOOSE))
        variants["loose"] = paper()
    with monkeypatch.context() as m:
        m.setattr(lmi, "_balanced", rescaled)
        variants["scaled"] = paper()
    deep = lmi._deep_point
    used: list[bool] = []

    def solver_start(*args: object) -> object:
        used.append(True)
        return deep(*args)  # type: ignore[arg-type]

    with monkeypatch.context() as m:
        m.setattr(lmi, "placed_start", lambda *args: None)
        m.setattr(lmi, "_deep_point", solver_start)
        variants["solver start"] = paper()
    assert used
    for name, other in variants.items():
        np.testing.assert_allclose(other, L, rtol=1e-7, atol=1e-15, err_msg=name)


def test_literal_paper_design_infeasible_is_refused() -> None:
    with pytest.raises(DesignError, match="LMI infeasible"):
        design_observer(P, alpha=500.0, radius=1000.0, formulation="paper",
                        performance="states")


@pytest.mark.parametrize("formulation", ["separate", "paper"])
@pytest.mark.parametrize("performance", ["force", "states"])
@pytest.mark.parametrize(("alpha", "radius"), [(1.0, 100.0), (10.0, 300.0), (10.0, 1000.0),
                                               (30.0, 1000.0), (100.0, 1000.0),
                                               (10.0, 3000.0)])
def test_no_design_ever_has_a_pole_right_of_minus_alpha(
    alpha: float, radius: float, formulation: str, performance: str
) -> None:
    try:
        d = design_observer(P, alpha=alpha, radius=radius, formulation=formulation,
                            performance=performance)
    except DesignError as exc:
        assert "\n" not in str(exc)
        return
    poles = np.linalg.eigvals(np.asarray(error_system(d).A))
    assert poles.real.max() <= -alpha * (1 - 1e-6)
    assert np.abs(poles).max() <= radius * (1 + 1e-6)


@pytest.mark.parametrize(("alpha", "radius", "why"), [
    (500.0, 1000.0, "LMI infeasible"),
    (2000.0, 1000.0, "must exceed alpha"),
    (-1.0, 300.0, "alpha must be"),
    (10.0, float("inf"), "radius must be"),
])
def test_infeasible_or_invalid_request_is_refused(alpha: float, radius: float, why: str
                                                  ) -> None:
    with pytest.raises(DesignError, match=why) as err:
        design_observer(P, alpha=alpha, radius=radius)
    assert "\n" not in str(err.value)


def test_unknown_options_are_refused() -> None:
    with pytest.raises(DesignError, match="formulation"):
        design_observer(P, formulation="lumped")
    with pytest.raises(DesignError, match="performance"):
        design_observer(P, performance="all")


def test_verification_rejects_a_tampered_design(default_design: ObserverDesign) -> None:
    unstable = replace(default_design, L=np.zeros((5, 2)))  # poles of A: Re = 0 > -alpha
    with pytest.raises(DesignError, match="pole with Re"):
        verify(unstable)
    loose = replace(default_design, gamma=default_design.hinf_norm * 0.5)
    with pytest.raises(DesignError, match="H-infinity norm"):
        verify(loose)
    fast = replace(default_design, settings=replace(default_design.settings, radius=50.0))
    with pytest.raises(DesignError, match="radius"):
        verify(fast)


def test_json_round_trip_is_exact(default_design: ObserverDesign, tmp_path: Path) -> None:
    path = tmp_path / "design.json"
    text = default_design.to_json(path)
    back = ObserverDesign.from_json(path)
    np.testing.assert_array_equal(back.L, default_design.L)
    np.testing.assert_array_equal(back.P, default_design.P)
    np.testing.assert_array_equal(back.poles, default_design.poles)
    assert back.to_dict() == default_design.to_dict()
    assert back.to_json() == text
    assert back.params == default_design.params


def test_json_record_is_rechecked(default_design: ObserverDesign, tmp_path: Path) -> None:
    data = default_design.to_dict()
    data["L"] = np.zeros((5, 2)).tolist()
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(data))
    with pytest.raises(DesignError, match="verification failed"):
        ObserverDesign.from_json(path)
    del data["gamma"]
    path.write_text(json.dumps(data))
    with pytest.raises(DesignError, match=f"{path}.*gamma"):
        ObserverDesign.from_json(path)
    path.write_text("{not json")
    with pytest.raises(DesignError, match="cannot read"):
        ObserverDesign.from_json(path)


@pytest.mark.parametrize("formulation", ["separate", "paper"])
@pytest.mark.parametrize("performance", ["force", "states"])
def test_norms_agree_with_a_dense_frequency_sweep(formulation: str, performance: str) -> None:
    d = design_observer(P, formulation=formulation, performance=performance)
    own = _sweep_max(error_system(d))
    force = _sweep_max(error_system(d, "force"))
    rounding = 1 + 1e-9  # ab13dd is asked for 1e-12; the near-decoupled paper design (norm
    # ~1e-9, a cancellation in dB - L dC) loses a few more digits to rounding
    assert own <= d.hinf_norm * rounding and d.hinf_norm <= own * 1.001
    assert force <= d.hinf_force * rounding and d.hinf_force <= force * 1.001


def test_states_output_cannot_beat_sqrt2() -> None:
    """Absolute velocities are unobservable under an unknown road: the I_n norm >= sqrt(2).

    (With the lumped w of the paper the road can be cancelled and the bound does not hold.)
    """
    d = design_observer(P, formulation="separate", performance="states")
    assert d.gamma >= d.hinf_norm >= np.sqrt(2) * (1 - 1e-6)


@pytest.mark.parametrize("formulation", ["separate", "paper"])
@pytest.mark.parametrize("performance", ["force", "states"])
def test_hinf_norm_is_python_controls_to_the_bit(formulation: str, performance: str) -> None:
    """The verification calls slycot directly (python-control takes a second to import); it
    must give exactly what python-control's system_norm gives."""
    import control

    from cosim.design import hinf_norm
    from cosim.design.lmi import HINF_TOL

    d = design_observer(P, formulation=formulation, performance=performance)
    for output in ("force", "states"):
        sys = error_system(d, output)
        assert hinf_norm(sys) == float(control.system_norm(sys, p="inf", tol=HINF_TOL))
