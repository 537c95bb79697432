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


def test_the_fmus_guide_has_the_same_guidance() -> None:
    text = (ROOT / "docs" / "fmus.md").read_text()
    section = text[text.index("## Using the FMUs in another tool"):]
    section = " ".join(section[:section.index("\n## ", 5)].split())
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


# ------------------------------------------------------------------ the docs as a user reads

DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
#: The README is the entry: what it is, the two commands, Table 2, one figure, the commands.
README_MAX_LINES = 250
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file: lower case, punctuation dropped, spaces
    to hyphens, a repeat numbered -1, -2, ..."""
    seen: dict[str, int] = {}
    out = set()
    fence = False
    for line in path.read_text(encoding="utf-8").splitlines():
        fence ^= line.startswith("```")
        m = None if fence else re.match(r"#{1,6} (.*)", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def test_every_link_of_the_docs_resolves() -> None:
    """Relative links name a file of the repository, and their #anchor a heading in it."""
    bad = []
    for doc in DOC_FILES:
        for target in LINK.findall(doc.read_text(encoding="utf-8")):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            file, _, anchor = target.partition("#")
            path = (doc.parent / file).resolve() if file else doc
            if not path.is_relative_to(ROOT) or not path.exists():
                bad.append(f"{doc.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
                bad.append(f"{doc.relative_to(ROOT)}: {target} (no such heading)")
    assert not bad, "\n".join(bad)


def test_the_readme_is_an_entry_and_the_index_reaches_every_page() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert readme.count("\n") <= README_MAX_LINES
    for needle in ("make demo", "make test", "| 1 | Bumps test", "docs/test4_force.png",
                   "docs/index.md"):
        assert needle in readme, needle
    index = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    linked = {(ROOT / "docs" / t.partition("#")[0]).resolve() for t in LINK.findall(index)}
    pages = {p.resolve() for p in (ROOT / "docs").rglob("*.md")} - {ROOT / "docs" / "index.md"}
    assert pages <= linked, sorted(str(p.relative_to(ROOT)) for p in pages - linked)


def test_the_fmu_pages_are_generated_from_the_declarations() -> None:
    """docs/fmus/ is what cosim.fmu.pages writes (`make docs`), one page per FMU."""
    from cosim.fmu.pages import reference_pages

    pages = reference_pages()
    on_disk = {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "docs" / "fmus").glob("*.md")}
    assert sorted(on_disk) == sorted(pages)
    for name, text in pages.items():
        assert on_disk[name] == text, f"docs/fmus/{name} is stale: run `make docs`"
