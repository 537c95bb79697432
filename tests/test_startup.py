"""What a command imports and solves: designs kept per user, figures optional.

`cosim run` and `cosim table2` should not pay for what they do not need: python-control is
never imported, cvxpy only when a design is actually solved (a kept design is read back and
re-verified), scipy.signal only for the FMU build's placeholder gain.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from cosim.cli import main

_PROBE = """
import json, sys
from cosim.experiments.experiment import design_for, ensure_fmus
from cosim.experiments.scenario import load_scenario
sc = load_scenario("test2")
d = design_for(sc.params, sc.design)
again = design_for(sc.params, sc.design)
ensure_fmus(design=d)
print(json.dumps({"design": d.to_json(), "same": again is d,
                  "loaded": sorted(m for m in ("cvxpy", "control", "scipy.signal")
                                   if m in sys.modules)}))
"""


def _probe(cache: Path) -> dict:
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_a_kept_design_is_read_back_to_the_bit_without_a_solver(tmp_path: Path) -> None:
    first = _probe(tmp_path)
    second = _probe(tmp_path)
    assert first["loaded"] == ["cvxpy"]  # solved: cvxpy, never python-control
    assert second["loaded"] == []  # read back and re-verified: no solver, no scipy.signal
    assert first["design"] == second["design"] and first["same"] and second["same"]
    assert len(list((tmp_path / "designs").glob("*.json"))) == 1


def test_a_corrupt_kept_design_is_solved_again(tmp_path: Path) -> None:
    first = _probe(tmp_path)
    (path,) = (tmp_path / "designs").glob("*.json")
    path.write_text("{not json", encoding="utf-8")
    again = _probe(tmp_path)
    assert again["loaded"] == ["cvxpy"]
    solved, resolved = (json.loads(x["design"]) for x in (first, again))
    solved.pop("solve_time"), resolved.pop("solve_time")
    assert solved == resolved  # the same design, solved once more


def test_run_without_figures(fmus: dict[str, Path], tmp_path: Path, capsys) -> None:
    assert main(["run", "test1", "--out", str(tmp_path), "--no-figures"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["test1.csv"]
    assert "ESR" in capsys.readouterr().out
