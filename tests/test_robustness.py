"""The robustness suite: rig scenarios, the spec, one short case end to end, the report."""

from __future__ import annotations

import csv
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.design import design
from cosim.design.settings import settings_from
from cosim.experiments.experiment import run_experiment
from cosim.experiments.scenario import ScenarioError, load_scenario
from cosim.robustness import evaluate, format_report, load_suite, prepare, targets, write_report
from cosim.robustness.run import CaseResult
from cosim.robustness.spec import SuiteError

SHORT = {"scenario.duration": 3.0}  # s: a short run of a shipped case, for the suite's tests


def test_shipped_suite_loads() -> None:
    suite = load_suite()
    assert len(suite.cases) == 64 and suite.ablations
    assert {e.name for e in suite.baselines} == {"kalman", "ekf"}
    names = [c.name for c in suite.cases]
    assert "rough, random PWM, 5 ms" in names and "wheelhop, fixed PWM, 1 ms" in names
    # where controllers go: the whole range, on/off switching, controllers' duty, a fading
    # damper, miscalibrated sensors, 1 to 10 ms
    for name in ("potholes, full-range PWM, 2 ms", "bumps, on/off PWM, 10 ms",
                 "rough, skyhook duty, 5 ms", "bumps, groundhook duty, 5 ms",
                 "potholes, force-tracking duty, 5 ms",
                 "wheelhop, full-range PWM, 5 ms, damper fading 25 %",
                 "rough, full-range PWM, 5 ms, scale factors -3 / +3 %"):
        assert name in names
    assert len(suite.tuning_cases) == 3
    for case in suite.cases + suite.ablations + suite.tuning_cases:
        sc = load_scenario(case.scenario, case.overrides)  # every case is a valid scenario
        assert sc.sensors is not None and sc.plant["tyre_liftoff"] in (0, 1)


def test_controller_duties_switch_full_field_or_none() -> None:
    """The suite's controller duties are the unmodulated clipped-optimal rule (f_full 0, and
    groundhook at c_gnd 20 N s/m) and force tracking through the exact inverse (tanh_min 0):
    the duties it was tuned and reported on, whatever the controller's defaults."""
    suite = load_suite()
    pinned = {"skyhook duty": {"f_full_sky": 0.0},
              "groundhook duty": {"f_full_gnd": 0.0, "c_gnd": 20.0},
              "force-tracking duty": {"tanh_min": 0.0}}
    seen = 0
    for case in suite.cases:
        for what, want in pinned.items():
            if f", {what}," in case.name:
                ctrl = load_scenario(case.scenario, case.overrides).controller or {}
                assert {k: ctrl.get(k) for k in want} == want, case.name
                seen += 1
    assert seen >= 3


@pytest.mark.parametrize("old, new, field", [
    ('default = "default"', 'default = "nope"', "suite.default"),
    ('kind = "kalman"', 'kind = "ukf"', ".kind"),
    ('target_esr = 0.10', 'target_esr = -1', "suite.target_esr"),
    ("[[case]]", "[[case]]\nbogus = 1", "case[0].bogus"),
    ('"the ADC" = { "sensors.adc" = false }', '"the ADC" = 3', "remove.the ADC"),
    # values only a case's scenario or a design checks: refused on loading, not at the
    # case's turn in a long run
    ("seed = 7\nhold = 0.5", "seed = 7\nhold = -0.5", "case 'rough, random PWM, 1 ms'"),
    ('overrides = { "plant.fade" = 0.25 }', 'overrides = { "plant.fade" = 7 }',
     "plant.fade"),
    ('settings = { method = "hinf" }', 'settings = { method = "lqr" }',
     "estimator[1].settings.method"),
    ('mixed_bound = 1.5 }', 'mixed_bound = -1.5 }', "settings.mixed_bound"),
])
def test_bad_suite_fields_are_named(tmp_path: Path, old: str, new: str, field: str) -> None:
    text = (Path(load_suite().path)).read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "suite.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(SuiteError, match=re.escape(field)):
        load_suite(path)


@pytest.mark.parametrize("dotted, value, field", [
    ("sensors.cutoff", 0.0, "sensors.cutoff"),
    ("sensors.adc_bits", 0, "sensors.adc_bits"),
    ("sensors.adc_range", [20.0, 0.0], "sensors.adc_range"),
    ("sensors.delay", -0.001, "sensors.delay"),
    ("plant.damper", "magic", "plant.damper"),
    ("plant.damper_lag", "force", "plant.damper_lag"),  # Spencer lags the field
    ("plant.noise_std_s", 0.1, "plant.noise_std_s"),  # the sensors add the noise
    ("scenario.sample_time", 0.0025, "scenario.sample_time"),
    ("design.method", "lqg", "design.method"),
])
def test_bad_rig_fields_are_named(dotted: str, value: object, field: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(field)):
        load_scenario("rig_rough", {dotted: value})


def test_sampled_run_is_the_observer_on_every_kth_sample(fmus: dict[str, Path]) -> None:
    """cosim run's two stages and the suite's path give the same estimate."""
    suite = load_suite()
    case = replace(suite.cases[3], overrides={**suite.cases[3].overrides, **SHORT})
    sc = load_scenario(case.scenario, case.overrides)
    assert sc.sampled and sc.sample_time == 0.005
    spec = suite.estimator(suite.default)
    d = design(sc.params, settings_from(spec.settings, base=sc.design).for_step(0.005))
    run = run_experiment(sc, design=d, fmus=fmus, progress=False)
    prep = prepare(case, fmus)
    res = evaluate(prep, [spec], fmus)
    np.testing.assert_array_equal(res.estimates[spec.name], run.result["observer.F_D_hat"])
    assert res.esr[spec.name] == run.esr
    # the observer never saw the truth: its inputs are the sensor chains'
    assert not np.allclose(prep.samples.acc_s, run.result["plant.acc_s_clean"])
    assert d.sample_time == 0.005


def test_suite_case_report_and_targets(fmus: dict[str, Path], tmp_path: Path) -> None:
    suite = load_suite()
    case = replace(suite.cases[1], overrides={**suite.cases[1].overrides, **SHORT})
    specs = [suite.estimator("default"), suite.estimator("kalman")]
    res = evaluate(prepare(case, fmus), specs, fmus)
    assert set(res.esr) == {"default", "kalman"} and not res.errors
    assert all(0.0 < v < 1.0 for v in res.esr.values())
    suite = replace(suite, figure_cases=(case.name,))
    written = write_report(suite, [res], tmp_path, figures=True)
    slug = "".join(c if c.isalnum() else "_" for c in case.name).strip("_")
    # the naming rule of docs/usage.md: <command>.md/.csv, <command>_esr*.png, <run>_force.png
    assert {p.name for p in written} == {"robustness.md", "robustness.csv",
                                         "robustness_duty.csv", "robustness_esr.png",
                                         f"{slug}_force.png"}
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, nothing left over
    md = (tmp_path / "robustness.md").read_text(encoding="utf-8")
    assert case.name in md and "| case | default |" in md
    rows = list(csv.DictReader((tmp_path / "robustness.csv").open(encoding="utf-8")))
    assert {r["estimator"] for r in rows} == {e.name for e in suite.estimators}
    assert float(next(r for r in rows if r["estimator"] == "kalman")["esr"]) == res.esr["kalman"]


def test_targets_tally() -> None:
    suite = load_suite()

    from types import SimpleNamespace

    def result(name: str, esr: dict[str, float], ts: float = 0.005) -> CaseResult:
        c = replace(suite.cases[0], name=name)
        sc = SimpleNamespace(sample_time=ts, metric_start=0.0)
        duty = np.array([0.1, 0.1, 0.9, 0.9])
        force = np.array([1.0, -1.0, 2.0, -2.0])
        est = force + np.array([0.1, -0.1, 0.3, -0.3])  # 0.1 N at low duty, 0.3 N at high
        return CaseResult(case=c, scenario=sc, time=np.arange(4.0),  # type: ignore[arg-type]
                          force=force, duty=duty, esr=esr, estimates={"default": est})

    results = [result("a", {"default": 0.04, "kalman": 0.1, "ekf": 0.2}),
               result("b", {"default": 0.12, "kalman": 0.11, "ekf": 0.3}),
               result("c", {"default": 0.5, "kalman": 0.1, "ekf": 0.3}, ts=0.01)]
    t = targets(suite, results)
    ratio = t.pop("duty_ratio")
    assert t == {"cases": 2, "target": 1, "stretch": 1, "beats_baselines": 1,
                 "worst": 0.12, "worst_case": "b"}  # 10 ms is not targeted
    assert ratio == {0.005: pytest.approx(3.0), 0.01: pytest.approx(3.0)}
    md = format_report(suite, results)
    assert "in 1 of 2 cases" in md and "3.00 at 5 ms" in md and "## Error by duty" in md


def test_default_design_holds_over_the_duty(fmus: dict[str, Path]) -> None:
    """On the paper's own plant the literal paper design degrades with the duty (ESR 0.0020
    at 35 %, 0.0047 at 90 % in a full run; 0.0020 and 0.0057 in these 6 s); the default,
    decaying at the damper's steepest slope (robust_duty), does not (0.0036 and 0.0013)."""
    from cosim.experiments.table2 import literal_paper_settings

    esr: dict[tuple[str, float], float] = {}
    for duty in (0.35, 0.9):
        sc = load_scenario("test2", {"pwm.duty": duty, "scenario.duration": 6.0})
        for name, settings in (("default", sc.design), ("paper", literal_paper_settings(sc))):
            run = run_experiment(sc, design=design(sc.params, settings), fmus=fmus,
                                 progress=False)
            esr[name, duty] = run.esr
    assert esr["default", 0.9] <= 1.5 * esr["default", 0.35] and esr["default", 0.9] < 0.01
    assert esr["paper", 0.9] > 2 * esr["paper", 0.35] and esr["paper", 0.9] > 3 * esr[
        "default", 0.9]


def test_cases_by_number_and_bad_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    """`cosim robustness --cases 1` was refused ("matches no case")."""
    from cosim.cli.robustness import select_cases as _select

    suite = load_suite(None)
    cases = suite.cases + suite.ablations
    assert _select(cases, "1") == cases[:1]
    assert _select(cases, "2-3, 5") == (cases[1], cases[2], cases[4])
    assert _select(cases, "rough*") == tuple(c for c in cases if c.name.startswith("rough"))
    from cosim.cli import main
    from cosim.errors import EXIT_USAGE

    assert main(["robustness", "--cases", f"{len(cases) + 1}"]) == EXIT_USAGE
    assert f"is not within 1-{len(cases)}" in capsys.readouterr().err


def test_the_suite_keeps_its_designs_between_runs(fmus: dict[str, Path], tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The suite solved its designs again on every run (70 % of a one-case run): they are
    now kept per user, as `cosim run` keeps its own."""
    import cosim.design
    from cosim.robustness.run import DesignCache

    sc = load_scenario("rig_rough")
    spec = next(e for e in load_suite(None).estimators if e.kind == "design")
    first = DesignCache().get(sc, spec)
    solved = []
    monkeypatch.setattr(cosim.design, "design", lambda *a: solved.append(a))  # must not run
    again = DesignCache().get(sc, spec)  # a new suite run: a new in-process cache
    assert not solved and again.to_json() == first.to_json()


def test_tuning_ranks_ties_of_the_worst_case_by_the_next_worst() -> None:
    """The tuning's order: the lowest worst-case ESR wins; worst cases within 1 % are a tie,
    decided by the next-worst case (a hard case no setting moves must not pick the winner by
    its fifth digit); a refused point (inf) ranks last; the admissible filter is kept."""
    from cosim.robustness.tune import TuningPoint, best, leximax

    flat = TuningPoint("d", 6e-4, 30.0, (0.0630, 0.0622, 0.016))
    better = TuningPoint("d", 2e-3, 3000.0, (0.0634, 0.0325, 0.020))
    lowest = TuningPoint("d", 2e-5, 1e4, (0.0403, 0.0320, 0.030))
    refused = TuningPoint("d", 2e-2, 10.0, (0.02, float("inf"), 0.01))
    assert flat.esr == 0.0630 and leximax(flat, better) == 1 and leximax(better, flat) == -1
    assert leximax(flat, flat) == 0 and leximax(lowest, better) == -1
    assert leximax(refused, flat) == 1
    points = [flat, refused, better, lowest]
    assert best(points, "d") is lowest
    assert best(points, "d", lambda p: p is not lowest) is better
    # without the tie rule the flat case's fifth digit would have chosen the other point
    assert min((flat, better), key=lambda p: p.esr) is flat
