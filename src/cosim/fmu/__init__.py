"""The eight FMUs: their declarations (:mod:`cosim.fmu.declaration`, from variables.toml, into
the records of :mod:`cosim.fmu.declared`), the
generated FMI 2.0 XML, C and CMake (:mod:`cosim.fmu.generate`), the FMI 3.0 descriptions
(:mod:`cosim.fmu.fmi3`), the HTML page (:mod:`cosim.fmu.documentation`), the build of a set
(:mod:`cosim.fmu.build`) with its cache keys (:mod:`cosim.fmu.keys`), the platforms and the
compiling (:mod:`cosim.fmu.toolchains`), one FMU's packing (:mod:`cosim.fmu.pack`) and
reference run (:mod:`cosim.fmu.reference`), the observer's gain parameters
(:mod:`cosim.fmu.gains`), the per-user cache (:mod:`cosim.fmu.cache`), the declared limits
kept in it (:mod:`cosim.fmu.limits`) and the reference pages (:mod:`cosim.fmu.pages`). The
Python references that the tests compare the C with are the test suite's (``tests/oracles``),
not the package's.

Public API::

    build_fmus(out_dir=None, observer_starts=None, models=MODELS, *, force=False, params=None)
        -> dict[str, Path]   # {"pwm": .../PwmSignal.fmu, "road": ..., "qov": ..., "observer": ...}
    cache_dir() -> Path      # the per-user cache (cosim.data.cache); builds go to its fmus/
    load_declaration(model, params=None, starts=None) -> ModelDeclaration
    gain_starts(L) -> dict[str, float]   # 5x2 gain -> {"L_11": ..., "L_52": ...}
"""

from cosim.data.cache import cache_dir
from cosim.fmu.build import (
    BuildError,
    build_fmus,
    declarations,
    gain_names,
    gain_starts,
)
from cosim.fmu.cache import CacheError, fmu_cache_dir
from cosim.fmu.declaration import (
    FMU_SRC,
    MODELS,
    DeclarationError,
    ModelDeclaration,
    Variable,
    load_declaration,
    model_guid,
)

#: modelIdentifier of each model folder.
IDENTIFIERS = {
    "observer": "HinfObserver",
    "qov": "QoVPlant",
    "road": "RoadProfile",
    "pwm": "PwmSignal",
    "sensor": "SensorChain",
    "fullcar": "FullVehiclePlant",
    "controller": "SemiActiveController",
    "carobserver": "FullVehicleObserver",
}

__all__ = [
    "FMU_SRC",
    "IDENTIFIERS",
    "MODELS",
    "BuildError",
    "CacheError",
    "DeclarationError",
    "ModelDeclaration",
    "Variable",
    "build_fmus",
    "cache_dir",
    "declarations",
    "fmu_cache_dir",
    "gain_names",
    "gain_starts",
    "load_declaration",
    "model_guid",
]
