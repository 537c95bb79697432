"""The shipped data: found through importlib.resources, by one module, as real files."""

from __future__ import annotations

import ast
import zipfile
from importlib.resources import files
from pathlib import Path

import pytest

import cosim.data as data
from cosim.experiments.scenario import SCENARIO_DIR, load_scenario
from cosim.fmu import FMU_SRC, MODELS
from cosim.fullcar.rig import RIG_CARS
from cosim.fullcar.scenario import SHIPPED
from cosim.hil.replay import EXAMPLE, load_recording
from cosim.sweep.spec import load_spec, shipped_specs
from cosim.vehicle.params import DEFAULT_PARAMS_FILE


def test_every_location_is_package_data_on_disk() -> None:
    assert data.models_dir() == Path(str(files("cosim.data.models")))
    assert data.fmu_src_dir() == Path(str(files("cosim.data.fmu_src")))
    assert DEFAULT_PARAMS_FILE == data.params_file() and DEFAULT_PARAMS_FILE.is_file()
    assert SCENARIO_DIR == data.scenario_dir()
    assert sorted(p.name for p in SCENARIO_DIR.glob("*.toml")) == sorted(
        [f"test{k}.toml" for k in range(1, 7)]
        + [f"rig_{n}.toml" for n in ("bumps", "potholes", "rough", "tune", "tune_bumps",
                                     "tune_wheelhop", "wheelhop")]
        + [f"loop_{n}.toml" for n in ("bumps", "rough", "rig_bumps", "rig_rough")]
        + [f"{n}.toml" for n in SHIPPED + RIG_CARS])
    assert (data.robustness_dir() / "suite.toml").is_file()
    assert data.paper_table2_file().is_file() and EXAMPLE.is_file()
    assert shipped_specs() == ["design_alpha", "design_outputs", "robustness_tau"]
    assert FMU_SRC == data.fmu_src_dir()
    for model in MODELS:
        assert (FMU_SRC / model / "model.c").is_file()
        assert (FMU_SRC / model / "variables.toml").is_file()


def test_shipped_files_load_by_name() -> None:
    assert load_scenario("test2").path == SCENARIO_DIR / "test2.toml"
    spec = load_spec("robustness_tau")
    assert spec.path == data.sweep_dir() / "robustness_tau.toml" and spec.n_rows == 66
    rec = load_recording("example_recording")
    assert rec.path == EXAMPLE and len(rec.time) == len(load_recording(EXAMPLE).time)


def test_a_folder_inside_an_archive_is_copied_to_disk(tmp_path: Path) -> None:
    archive = tmp_path / "site.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in sorted(FMU_SRC.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts:
                z.write(f, "cosim/data/fmu_src/" + f.relative_to(FMU_SRC).as_posix())
    inside = zipfile.Path(archive, "cosim/data/fmu_src/")
    copy = data.on_disk(inside, "test-fmu_src")
    assert isinstance(copy, Path) and copy.is_dir()
    for f in FMU_SRC.rglob("*.[ch]"):
        assert (copy / f.relative_to(FMU_SRC)).read_bytes() == f.read_bytes()
    assert data.on_disk(inside, "test-fmu_src") == copy  # once per process
    assert data.on_disk(FMU_SRC, "fmu_src") == FMU_SRC  # a folder on disk is used as it is



def test_no_module_finds_files_relative_to_its_source() -> None:
    root = Path(str(files("cosim")))
    users = [str(p.relative_to(root)) for p in root.rglob("*.py")
             if any(isinstance(n, ast.Name) and n.id == "__file__"
                    for n in ast.walk(ast.parse(p.read_text(encoding="utf-8"))))]
    assert users == []


def test_an_editable_install_reads_the_checkout_in_place() -> None:
    root = Path(__file__).resolve().parents[1]
    if not Path(str(files("cosim"))).is_relative_to(root / "src"):
        pytest.skip("cosim is not installed from this checkout in editable mode")
    assert data.models_dir() == root / "models"
    assert data.fmu_src_dir() == root / "fmu_src"
