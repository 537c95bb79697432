"""What a command imports and solves: designs kept per user, figures optional.

`cosim run` and `cosim table2` should not pay for what they do not need: python-control is
never imported, cvxpy only when a design is actually solved, scipy.linalg and slycot (the
verification) only then too: a kept design is read back, its digest checked, not verified
again; scipy.signal never.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from cosim.cli import main
from cosim.design.bank import DEFAULT_BANK_STEPS

_PROBE = """
import json, sys
from cosim.experiments.experiment import ensure_fmus
from cosim.design.cache import design_for
from cosim.experiments.scenario import load_scenario
sc = load_scenario("test2")
d = design_for(sc.params, sc.design)
again = design_for(sc.params, sc.design)
if sys.argv[1:] == ["build"]:  # the FMU set's default designs too (a fresh cache builds it)
    ensure_fmus()
print(json.dumps({"design": d.to_json(), "same": again is d,
                  "loaded": sorted(m for m in ("cvxpy", "control", "scipy.signal",
                                                         "scipy.linalg", "slycot",
                                                         "urllib.request", "email", "xml.sax")
                                   if m in sys.modules)}))
"""


def _probe(cache: Path, *extra: str) -> dict:
    """The test2 design from the kept designs in ``cache`` (``"build"``: and the FMU set)."""
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", _PROBE, *extra], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _kept(cache: Path) -> list[Path]:
    """The kept quarter-car designs (the FMU build keeps the car observer's beside)."""
    return [p for p in (cache / "designs").glob("*.json")
            if "format" not in json.loads(p.read_text(encoding="utf-8")).get("record", {})]


def test_a_kept_design_is_read_back_to_the_bit_without_a_solver(tmp_path: Path) -> None:
    first = _probe(tmp_path, "build")
    second = _probe(tmp_path, "build")
    # solved and verified: cvxpy, scipy.linalg and slycot, never python-control
    assert {"cvxpy", "scipy.linalg", "slycot"} <= set(first["loaded"])
    assert not {"control", "scipy.signal"} & set(first["loaded"])
    # read back, its digest checked: no solver, no verification; and the set found built
    # imports no network modules (xml.sax.saxutils would bring urllib, http and email)
    assert second["loaded"] == []
    assert first["design"] == second["design"] and first["same"] and second["same"]
    # test2's design is the first of the default bank the FMU set carries: 4 kept, not 5
    assert len(_kept(tmp_path)) == len(DEFAULT_BANK_STEPS)
    # and the full-vehicle observer's default design the FMU build takes, kept beside them
    assert len(list((tmp_path / "designs").glob("*.json"))) == len(DEFAULT_BANK_STEPS) + 1


def test_a_corrupt_kept_design_is_solved_again(tmp_path: Path) -> None:
    first = _probe(tmp_path)
    (path,) = _kept(tmp_path)
    path.write_text("{not json", encoding="utf-8")
    again = _probe(tmp_path)
    assert "cvxpy" in again["loaded"]
    solved, resolved = (json.loads(x["design"]) for x in (first, again))
    solved.pop("solve_time"), resolved.pop("solve_time")
    assert solved == resolved  # the same design, solved once more


def test_an_altered_or_old_kept_design_is_solved_again(tmp_path: Path) -> None:
    """A kept design whose record no longer matches its digest (or a plain record, as the
    cache held before digests) is never used unverified: it is solved again."""
    first = _probe(tmp_path)
    (path,) = _kept(tmp_path)
    kept = json.loads(path.read_text(encoding="utf-8"))
    kept["record"]["L"][0][0] *= 1.5  # an altered gain: no longer the verified record
    path.write_text(json.dumps(kept), encoding="utf-8")
    again = _probe(tmp_path)
    assert "cvxpy" in again["loaded"]
    solved, resolved = (json.loads(x["design"]) for x in (first, again))
    solved.pop("solve_time"), resolved.pop("solve_time")
    assert solved == resolved  # the verified design, not the altered one
    path.write_text(first["design"], encoding="utf-8")  # the record alone, no digest
    assert "cvxpy" in _probe(tmp_path)["loaded"]
    assert _probe(tmp_path)["loaded"] == []  # and then kept in the current form


def test_run_without_figures(fmus: dict[str, Path], tmp_path: Path, capsys) -> None:
    assert main(["run", "test1", "--out", str(tmp_path), "--no-figures"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["test1.csv"]
    assert "ESR" in capsys.readouterr().out


_PROBE_ONE = """
import json, sys
from dataclasses import replace
from cosim.design.cache import design_for
from cosim.experiments.scenario import load_scenario
sc = load_scenario("test2")
s = sc.design if sys.argv[1] == "discrete" else replace(sc.design, time="continuous",
    model_error_weight=0.0, damper_lag="force", filter_cutoff=0.0, bias_states=False)
d = design_for(sc.params, s)
print(json.dumps({"design": d.to_json(), "solved": "cvxpy" in sys.modules}))
"""


def _probe_one(cache: Path, kind: str) -> tuple[dict, str]:
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache)}
    proc = subprocess.run([sys.executable, "-c", _PROBE_ONE, kind], env=env, check=True,
                          capture_output=True, text=True)
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def _tamper(path: Path, change) -> None:
    """Change a kept record and recompute its digest, as a hand or a tool could."""
    import hashlib

    kept = json.loads(path.read_text(encoding="utf-8"))
    change(kept["record"])
    kept["sha256"] = hashlib.sha256(json.dumps(kept["record"], sort_keys=True).encode()
                                    ).hexdigest()
    path.write_text(json.dumps(kept), encoding="utf-8")


def test_a_kept_record_with_its_digest_recomputed_must_still_be_what_was_asked(
        tmp_path: Path) -> None:
    """The cache trusted any record whose SHA-256 matched: another vehicle's record (ESR
    0.2184 against 0.0039), a continuous design under a discrete key, or halved gains were
    used silently. Each is now refused with a note, removed, and solved again."""
    first, _ = _probe_one(tmp_path, "continuous")
    (path,) = _kept(tmp_path)

    def other_vehicle(rec: dict) -> None:
        rec["params"]["m_s"] *= 1.3

    def halved(rec: dict) -> None:
        rec["L"] = [[0.5 * v for v in row] for row in rec["L"]]

    for change in (other_vehicle, halved):
        _tamper(path, change)
        again, err = _probe_one(tmp_path, "continuous")
        assert again["solved"] and "cosim: note: the kept design" in err and "refused" in err
        a, b = json.loads(first["design"]), json.loads(again["design"])
        a.pop("solve_time"), b.pop("solve_time")
        assert a == b
    # a discrete design's halved gains (its recorded poles are e^(A Ts)'s with the old gain)
    discrete, _ = _probe_one(tmp_path, "discrete")
    (key,) = [p for p in _kept(tmp_path) if p != path]
    _tamper(key, halved)
    again, err = _probe_one(tmp_path, "discrete")
    assert again["solved"] and "its poles are not those of its gain" in err
    # a continuous record put under the discrete design's key
    continuous = json.loads(path.read_text(encoding="utf-8"))
    key.write_text(json.dumps(continuous), encoding="utf-8")
    again, err = _probe_one(tmp_path, "discrete")
    assert again["solved"] and "design settings are not the ones asked for" in err
    assert json.loads(again["design"])["settings"] == json.loads(discrete["design"])["settings"]


def test_a_kept_schedule_is_checked_at_every_point(tmp_path: Path) -> None:
    """The cheap check looked at the first schedule point only: a kept record whose gain at
    another duty was made unstable (its digest recomputed) was used. Each point's gain is now
    checked on the prediction map at both ends of its slope range."""
    first, _ = _probe_one(tmp_path, "discrete")
    assert json.loads(first["design"])["settings"]["schedule_points"] >= 3
    (path,) = _kept(tmp_path)

    def unstable_middle(rec: dict) -> None:
        gains = rec["schedule"]["L"]
        mid = len(gains) // 2
        gains[mid] = [[60.0 * v for v in row] for row in gains[mid]]

    _tamper(path, unstable_middle)
    again, err = _probe_one(tmp_path, "discrete")
    assert again["solved"] and "its gain at duty 0.5 is not stable" in err, err
    a, b = json.loads(first["design"]), json.loads(again["design"])
    a.pop("solve_time"), b.pop("solve_time")
    assert a == b
