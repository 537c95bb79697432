"""Shared fixtures: a private FMU cache, the FMUs built once per test session, the default
design and a rig's samples of test2."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest


@pytest.fixture(scope="session", autouse=True)
def fmu_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """COSIM_CACHE_DIR for the session (and every ``cosim`` it starts): the suite never
    reads or writes the user's cache, and still builds the default FMUs only once."""
    from cosim.data.cache import ENV_VAR

    folder = tmp_path_factory.mktemp("cache")
    before = os.environ.get(ENV_VAR)
    os.environ[ENV_VAR] = str(folder)
    yield folder
    if before is None:
        del os.environ[ENV_VAR]
    else:
        os.environ[ENV_VAR] = before


@pytest.fixture(scope="session")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """{model: path of the freshly built .fmu}, the observers with the plain test gains of
    :mod:`oracles.placeholder` as start values (the tests set a design's where they need one)."""
    from cosim.fmu import build_fmus, gain_starts
    from cosim.vehicle.params import load_parameters
    from oracles.placeholder import car_kalman_parameters, pole_placement_gain

    return build_fmus(tmp_path_factory.mktemp("fmus"),
                      observer_starts=gain_starts(pole_placement_gain(load_parameters())),
                      car_starts=car_kalman_parameters())


@pytest.fixture(scope="session")
def design() -> Any:
    """The default observer design (the one `cosim design` prints)."""
    from cosim.design.cache import default_design

    return default_design()


@pytest.fixture(scope="session")
def samples(fmus: dict[str, Path]) -> Any:
    """What a rig sends for 0.3 s of test2: the bridge and replay tests' samples."""
    from dataclasses import replace

    from cosim.experiments.scenario import load_scenario
    from cosim.hil.rig_emulator import rig_samples

    return rig_samples(replace(load_scenario("test2"), duration=0.3), fmus)

@pytest.fixture(scope="module")
def fmus3(fmus: dict[str, Path]) -> dict[str, Path]:
    """The FMI 3.0 FMUs, built beside the session's FMI 2.0 ones (in their fmi3/)."""
    from cosim.fmu import build_fmus
    from cosim.fmu.build import FMI3_FOLDER
    from oracles.placeholder import session_starts

    out = build_fmus(fmus["pwm"].parent, fmi=3, **session_starts())
    assert {p.parent.name for p in out.values()} == {FMI3_FOLDER}
    assert {p.name for p in out.values()} == {fmus[m].name for m in out}
    return out


@pytest.fixture(scope="module")
def decls() -> dict[str, Any]:
    """{model: its declaration} with the session's start values."""
    from cosim.fmu import declarations
    from oracles.placeholder import session_starts

    return declarations(**session_starts())


@pytest.fixture
def host(fmus3: dict[str, Path], tmp_path: Path) -> Iterator[Any]:
    """host(model, init=True): an FMI 3.0 instance of the model (:class:`fmi3_hosts.Host3`),
    freed after the test."""
    from fmi3_hosts import Host3

    made: list[Host3] = []

    def make(model: str, init: bool = True) -> Host3:
        h = Host3(fmus3[model], tmp_path / f"{model}{len(made)}", init)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--fuzz-calls", type=int, default=None, metavar="N",
                     help="random FMI calls per FMU in test_fmu_fuzz (default 20000; the "
                     "the fuzzing guide's long run uses 200000)")
    parser.addoption("--fuzz-seed", type=int, default=2026, metavar="S",
                     help="seed of the FMI call-sequence fuzzer (default 2026)")
