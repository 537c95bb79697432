"""Scenario files: all six load, bad fields are named, through the API and the CLI."""

import subprocess
import sys
from pathlib import Path

import pytest

from cosim.errors import EXIT_BAD_INPUT
from cosim.experiments.scenario import ScenarioError, load_scenario, shipped_scenarios

BASE = shipped_scenarios()[0].read_text(encoding="utf-8")


def test_every_shipped_scenario_loads() -> None:
    seen = set()
    for path in shipped_scenarios():
        sc = load_scenario(path)
        seen.add(sc.test)
        assert sc.step == 0.001 and sc.metric_start == 1.0 and sc.duration == 20.0
        assert sc.observer != {k.replace("xhat0", "x0"): v for k, v in sc.plant.items()
                               if k.startswith("x0")}  # observer starts elsewhere (4.2)
        assert sc.plant["road_input"] == 1 and sc.plant["noise_dt"] == sc.step
    assert seen == {1, 2, 3, 4, 5, 6}
    assert [load_scenario(f"test{k}").road_profile for k in range(1, 7)] == [
        "bumps", "iso", "chirp"] * 2
    assert [load_scenario(f"test{k}").pwm_mode for k in range(1, 7)] == ["fixed"] * 3 + [
        "random"] * 3
    assert [load_scenario(f"test{k}").pwm.get("duty") for k in (1, 2, 3)] == [0.1, 0.35, 0.2]


def test_chirp_crosses_both_modes() -> None:
    road = load_scenario("test3").road
    assert road["chirp_f0"] < 3.9 and road["chirp_f1"] > 36.0


@pytest.mark.parametrize(("old", "new", "field", "expected"), [
    ("duration = 20.0", "duration = -1.0", "scenario.duration", "> 0"),
    ("step = 0.001", "step = 0.1", "scenario.step", "[0.0001, 0.01]"),
    ('profile = "bumps"', 'profile = "cobbles"', "road.profile", "one of"),
    ("bump_count = 6", "bump_count = 2.5", "road.bump_count", "an integer"),
    ("bump_height = 0.01", "", "road.bump_height", "missing"),
    ("duty = 0.10", "duty = 1.5", "pwm.duty", "[0, 1]"),
    ("noise_seed = 11", 'noise_seed = "x"', "plant.noise_seed", "an integer"),
    ("xhat0 = [0.002, 0.05, 0.0, 0.0, 2.0]", "xhat0 = [0.0]", "observer.xhat0", "5 numbers"),
    ("alpha = 10.0", "alpha = 0.0", "design.alpha", "> 0"),
    ("[plant]", "[plant]\nmass = 3", "plant.mass", "known fields"),
    ("[plant]", "[plant.params]\ntau = -0.05\n[plant]", "plant.params.tau", "> 0"),
    ("[plant]", "[plant]\nfade = 1.5", "plant.fade", "<= 1"),
    ("[plant]", "[plant]\nfade_time = 0.0", "plant.fade_time", "> 0"),
    ('mode = "fixed"\nduty = 0.10', 'mode = "onoff"\nseed = 1\nhold = 0.02\noff = 0.9\non = 0.1',
     "pwm", "off <= on"),
    ('mode = "fixed"\nduty = 0.10', 'mode = "onoff"\nseed = 1\nhold = 0.0', "pwm.hold", "> 0"),
    ("[observer]", '[controller]\nlaw = "sky"\n[observer]', "controller.law", "one of"),
    ("[observer]", '[controller]\nlaw = "skyhook"\nc_sky = -4.0\n[observer]',
     "controller.c_sky", ">= 0"),
    ("[observer]", '[controller]\nlaw = "skyhook"\nforce = "guessed"\n[observer]',
     "controller.force", "one of"),
    ("[observer]", '[controller]\nlaw = "groundhook"\nf_full_gnd = -0.1\n[observer]',
     "controller.f_full_gnd", ">= 0"),
    ("[observer]", '[controller]\nlaw = "tracking"\ntanh_min = 1.5\n[observer]',
     "controller.tanh_min", "<= 1"),
    ("[observer]", '[controller]\nlaw = "skyhook"\nu_min = 0.9\nu_max = 0.2\n[observer]',
     "controller.u_min", "u_max"),
])
def test_bad_field_is_named(tmp_path: Path, old: str, new: str, field: str, expected: str
                            ) -> None:
    assert old in BASE
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and field in msg and expected in msg


def test_plant_parameter_deviation(tmp_path: Path) -> None:
    path = tmp_path / "tau.toml"
    path.write_text(BASE.replace("noise_seed = 11", "noise_seed = 11\nparams = { tau = 0.07 }"))
    sc = load_scenario(path)
    assert sc.plant["tau"] == 0.07 and sc.plant_params.tau == 0.07
    assert sc.params.tau == 0.05  # the observer keeps its nominal model


def test_missing_scenario_lists_the_shipped_ones() -> None:
    with pytest.raises(ScenarioError, match=r"not found.*test1"):
        load_scenario("test9")


def test_malformed_scenario_through_the_cli(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace("duty = 0.10", "duty = -0.1"))
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1
    assert str(path) in res.stderr and "pwm.duty" in res.stderr


def test_whole_range_fields_load(tmp_path: Path) -> None:
    """On/off duty, a fading damper, miscalibrated sensors and a controller."""
    sc = load_scenario("rig_rough", {"pwm": {"mode": "onoff", "seed": 3, "hold": 0.02},
                                     "plant.fade": 0.25, "sensors.scale": [1.03, 0.97]})
    assert sc.pwm == {"mode": 2, "seed": 3, "hold": 0.02, "sat_low": 0.0, "sat_high": 1.0}
    assert sc.plant["fade"] == 0.25 and sc.plant["fade_time"] == sc.duration
    assert [c["scale"] for c in sc.sensors.values()] == [1.03, 0.97]
    loop = load_scenario("loop_rig_rough")
    assert loop.controller == {"law": 1, "sample_time": 0.005} and loop.feedback == "true"
    assert loop.duty == "controller.u" and loop.pwm == {}


def test_the_sensor_filter_is_modelled_unless_the_design_says_otherwise() -> None:
    """A scenario's anti-alias filter is used, not ignored: without [design] filter_cutoff
    the design models the [sensors] chain's filter; an explicit one wins."""
    raw_design = {"damper_lag": "field"}  # rig_rough's [design] without its filter_cutoff
    sc = load_scenario("rig_rough", {"design": raw_design, "sensors.cutoff": 150.0})
    assert sc.design.filter_cutoff == 150.0
    sc = load_scenario("rig_rough", {"design": {**raw_design, "filter_cutoff": 0.0}})
    assert sc.design.filter_cutoff == 0.0
    sc = load_scenario("rig_rough", {"design": raw_design, "sensors.filter": False})
    assert sc.design.filter_cutoff == 0.0
