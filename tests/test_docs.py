"""The docs a tool user reads stand alone and say what the FMUs do.

Nothing shipped cites a file the repository does not hold (the team's design notes,
"decision N"); the FMUs' pages and the README carry the guidance for other tools; the
accelerations are what the docs say (gravity removed: 0 at rest).
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

ROOT = Path(__file__).resolve().parents[1]
#: What a user gets: the README, the package, its data, the FMU sources, the example.
SHIPPED = ("README.md", "src", "models", "fmu_src", "examples", "docs")
#: The design notes' file name, spelt in two parts so that this file does not cite it itself.
CITATION = re.compile("DESIGN" + r"\.md|\bdecisions? \d", re.I)


def _texts() -> list[Path]:
    out = []
    for top in SHIPPED:
        base = ROOT / top
        paths = [base] if base.is_file() else sorted(base.rglob("*"))
        out += [p for p in paths if p.is_file() and "egg-info" not in str(p)
                and p.suffix in (".md", ".py", ".toml", ".c", ".h", ".txt", ".csv", "")]
    return out


def test_nothing_shipped_cites_a_file_the_repository_does_not_hold() -> None:
    hits = []
    for path in _texts():
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if CITATION.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)


def test_every_fmu_page_has_the_tool_users_guidance(fmus: dict[str, Path]) -> None:
    for model, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as z:
            page = " ".join(z.read("documentation/index.html").decode().split())
            assert "sources/CMakeLists.txt" in z.namelist(), model
        assert not CITATION.search(page), model
        for needle in ("cosim build --design d.json", "cosim design --params new.toml",
                       "cosim design --sample-time Ts", "gravity is removed",
                       "input_hold = 0", "Simulink", "OMSimulator",
                       "cosim build --platform linux64,win64", "cmake -S sources -B build"):
            assert needle in page, (model, needle)


def test_the_readme_has_the_same_guidance() -> None:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("### Using the FMUs in another tool"):]
    section = " ".join(section[:section.index("\n### ", 5)].split())
    for needle in ("cosim build --design d.json", "--params new.toml", "--sample-time Ts",
                   "gravity is removed", "`input_hold = 0`", "Simulink", "OMSimulator",
                   "--platform", "export-container"):
        assert needle in section, needle


def test_the_plant_at_rest_reads_zero_accelerations(fmus: dict[str, Path]) -> None:
    """Gravity removed: with a flat road and any duty the clean accelerations stay 0 (eq 1
    is written about the static equilibrium), so a rig's 1 g must be subtracted first."""
    res = simulate_fmu(str(fmus["qov"]), stop_time=0.5, step_size=1e-3, output_interval=1e-3,
                       start_values={"u": 0.35},
                       output=["acc_s_clean", "acc_us_clean", "z_def", "F_D"])
    for col in ("acc_s_clean", "acc_us_clean", "z_def", "F_D"):
        np.testing.assert_array_equal(res[col], 0.0, err_msg=col)
