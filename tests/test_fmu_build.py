"""FMU build: validation, linking, packaging, sources, cache, declaration checks."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from cosim.fmu import (
    FMU_SRC,
    IDENTIFIERS,
    MODELS,
    DeclarationError,
    build_fmus,
    declarations,
    load_declaration,
    model_guid,
)
from cosim.fmu.generate import variables_h
from oracles.placeholder import session_starts

ALL = list(MODELS)


def _fmutool() -> str | None:
    found = shutil.which("fmutool")
    if found:
        return found
    cand = Path(sys.executable).with_name("fmutool")
    return str(cand) if cand.exists() else None


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


@pytest.mark.parametrize("model", ALL)
def test_fmpy_validation_passes(fmus: dict[str, Path], model: str) -> None:
    assert validate_fmu(str(fmus[model])) == []


@pytest.mark.parametrize("model", ALL)
def test_fmutool_check_passes(fmus: dict[str, Path], model: str) -> None:
    tool = _fmutool()
    if tool is None:
        pytest.skip("fmutool (fmu-manipulation-toolbox) not installed")
    proc = subprocess.run([tool, "-input", str(fmus[model]), "-check"], capture_output=True,
                          text=True, timeout=120)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "ERROR" not in text, text
    assert "No semantic error" in text, text


@pytest.mark.parametrize("model", ALL)
def test_binary_links_cleanly_and_exports_only_fmi2(
    fmus: dict[str, Path], model: str, tmp_path: Path
) -> None:
    root = _unzip(fmus[model], tmp_path)
    so = root / "binaries" / "linux64" / f"{IDENTIFIERS[model]}.so"
    proc = subprocess.run(["ldd", "-r", str(so)], capture_output=True, text=True)
    assert proc.returncode == 0
    assert "undefined symbol" not in proc.stdout + proc.stderr
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True)
    names = [line.split()[-1] for line in nm.stdout.splitlines() if " T " in line]
    assert names and all(n.startswith("fmi2") for n in names), names
    assert len(names) == 34  # every common + co-simulation entry point


@pytest.mark.parametrize("model", ALL)
def test_package_contents(fmus: dict[str, Path], model: str, tmp_path: Path) -> None:
    root = _unzip(fmus[model], tmp_path)
    md = ET.parse(root / "modelDescription.xml").getroot()
    cs = md.find("CoSimulation")
    assert cs is not None
    for attr in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate"):
        assert cs.get(attr) == "true"
    listed = [f.get("name") for f in cs.find("SourceFiles")]
    for name in listed:
        assert (root / "sources" / name).is_file()
    for header in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "model.h",
                   "numerics.h", "variables.h"):
        assert (root / "sources" / header).is_file()
    used = {sv.find("Real").get("unit") for sv in md.iter("ScalarVariable")
            if sv.find("Real") is not None}
    defined = {u.get("name") for u in md.find("UnitDefinitions")}
    assert used <= defined
    for sv in md.iter("ScalarVariable"):
        assert sv.get("description")
    doc = (root / "documentation" / "index.html").read_text()
    assert "Damper Force" in doc
    assert "decision" not in doc.lower()  # each reading of the paper is stated, not cited
    assert "Readings of the paper" in doc and "Using these FMUs in another tool" in doc
    for sv in md.iter("ScalarVariable"):
        assert f"<td>{sv.get('name')}</td>" in doc
    ref = root / "extra" / "org.fmi-standard.fmi-ls-ref"
    assert (ref / "fmi-ls-manifest.xml").is_file()
    assert (ref / f"{IDENTIFIERS[model]}-ref.csv").is_file()
    cats = {c.get("name") for c in md.find("LogCategories")}
    assert {"logStatusError", "logStatusWarning", "logEvents"} <= cats


def test_generated_header_matches_declaration(fmus: dict[str, Path], tmp_path: Path) -> None:
    decl = declarations(models=["observer"], **session_starts())["observer"]
    root = _unzip(fmus["observer"], tmp_path)
    md = ET.parse(root / "modelDescription.xml").getroot()
    guid = md.get("guid")
    assert guid == model_guid(decl)
    assert (root / "sources" / "variables.h").read_text() == variables_h(decl, guid)
    names = [sv.get("name") for sv in md.iter("ScalarVariable")]
    assert names == [v.name for v in decl.variables]


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_source_fmu_rebuilds_with_fmpy(fmus: dict[str, Path], tmp_path: Path) -> None:
    from fmpy.build import build_platform_binary

    root = _unzip(fmus["observer"], tmp_path / "fmu")
    so = root / "binaries" / "linux64" / "HinfObserver.so"
    so.unlink()
    (tmp_path / "cmake").mkdir()
    build_platform_binary(root, build_dir=tmp_path / "cmake",
                          cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    assert so.is_file()
    proc = subprocess.run(["ldd", "-r", str(so)], capture_output=True, text=True)
    assert "undefined symbol" not in proc.stdout + proc.stderr


def test_build_is_cached_and_keyed_on_observer_starts(tmp_path: Path) -> None:
    out = build_fmus(tmp_path, models=["pwm", "observer"])
    mtimes = {k: os.stat(v).st_mtime_ns for k, v in out.items()}
    again = build_fmus(tmp_path, models=["pwm", "observer"])
    assert {k: os.stat(v).st_mtime_ns for k, v in again.items()} == mtimes
    assert (tmp_path / "build-hash.json").is_file()
    changed = build_fmus(tmp_path, observer_starts={"L_11": 0.01}, models=["pwm", "observer"])
    assert os.stat(changed["pwm"]).st_mtime_ns == mtimes["pwm"]
    assert os.stat(changed["observer"]).st_mtime_ns != mtimes["observer"]
    md = zipfile.ZipFile(changed["observer"]).read("modelDescription.xml").decode()
    assert 'name="L_11"' in md and 'start="0.01"' in md


def test_declaration_errors_name_the_variable(tmp_path: Path) -> None:
    src = (FMU_SRC / "pwm" / "variables.toml").read_text()
    bad = tmp_path / "pwm"
    bad.mkdir()
    (bad / "variables.toml").write_text(src.replace('unit = "s"', 'unit = "furlong"'))
    with pytest.raises(DeclarationError, match=r"hold.*unit"):
        load_declaration(bad)
    (bad / "variables.toml").write_text(src.replace("vr = 7", "vr = 6"))
    with pytest.raises(DeclarationError, match=r"duplicate Real value reference 6"):
        load_declaration(bad)
    with pytest.raises(DeclarationError, match="not a Real or Integer parameter"):
        load_declaration("observer", starts={"nonsense": 1.0})
    with pytest.raises(DeclarationError, match="not finite"):
        load_declaration("observer", starts={"L_11": float("nan")})


@pytest.mark.parametrize("text", ["", "plain", 'say "hi"', "it's", "both ' and \"",
                                  "<&>\n\r\t", "a & b < c > d", "°C ±3 % — 1:5"])
def test_attribute_quoting_is_the_standard_librarys(text: str) -> None:
    """The XML generators quote attributes themselves (xml.sax.saxutils imports urllib,
    http and email into every command that checks its build); the same text, to the byte."""
    from xml.sax.saxutils import quoteattr as standard

    from cosim.fmu.generate import quoteattr

    assert quoteattr(text) == standard(text)

