"""FMI 3.0 arrays (issue 24): the gains and the per-corner quantities are one array variable
each with its dimensions, a wrong number of values is refused naming the variable and both
sizes, and an array set from fmpy or by the master is the FMI 2.0 scalars."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.fmu.declaration import ModelDeclaration
from cosim.fmu.fmi3 import FMI3_VR_OFFSET
from cosim.fmu.reference import run_reference
from cosim.master.fmi_versions import array_elements, array_start

ARRAYS = {
    "observer": {"L": (5, 2), "L_bias": (6, 2), "schedule_u": (9,), "L_schedule": (8, 5, 2),
                 "L_bank": (3, 9, 5, 2), "bank_schedule_points": (3,)},
    "carobserver": {"K": (43, 15), "m_s": (4,), "acc_s_fitted": (4,), "F_D_hat": (4,)},
    "fullcar": {"m_s": (4,), "m_us": (4,), "z_r": (4,), "u": (4,), "F_D": (4,),
                "u_eff": (4,)},
}


@pytest.mark.parametrize("model", sorted(ARRAYS))
def test_arrays_are_one_variable_with_their_dimensions(fmus3: dict[str, Path],
                                                       decls: dict[str, ModelDeclaration],
                                                       model: str) -> None:
    root = ET.fromstring(zipfile.ZipFile(fmus3[model]).read("modelDescription.xml"))
    found = {el.get("name"): el for el in root.find("ModelVariables")}
    for name, shape in ARRAYS[model].items():
        el = found[name]
        assert tuple(int(d.get("start")) for d in el.findall("Dimension")) == shape
        (note,) = el.iter("Annotation")
        elements = note.text.split()
        assert len(elements) == math.prod(shape)
        if el.get("causality") != "output":  # outputs have no start
            assert len(el.get("start").split()) == len(elements)
        first = decls[model].variable(elements[0])
        assert int(el.get("valueReference")) == first.vr + FMI3_VR_OFFSET[first.type]
        assert not set(elements) & set(found)  # no scalar aliases
    if model == "observer":  # row-major: the last index the fastest
        (note,) = found["L"].iter("Annotation")
        assert note.text.split()[:3] == ["L_11", "L_12", "L_21"]
    if model == "carobserver":
        (note,) = found["K"].iter("Annotation")
        assert note.text.split()[14:16] == ["K_z_def_fl_warp", "K_z_def_fr_acc_s_fl"]


def _init(h: Any) -> None:
    """Back to Initialization Mode after a refusal (fmi3Reset leaves the Error state)."""
    h.s.reset()
    h.s.enterInitializationMode(startTime=0.0)


def test_wrong_array_sizes_are_refused_naming_the_variable_and_both_sizes(host: Any) -> None:
    h = host("observer", init=False)
    L, acc_s, points = h.vr["L"], h.vr["acc_s"], h.vr["bank_schedule_points"]
    assert h.refused(h.s.setFloat64, [L], [0.0] * 7) == \
        "fmi3SetFloat64: L has 10 elements, 7 values given"
    _init(h)
    assert h.refused(h.s.getFloat64, [L], 11) == \
        "fmi3GetFloat64: L has 10 elements, 11 values given"
    _init(h)
    assert h.refused(h.s.getFloat64, [acc_s, L], 10) == \
        "fmi3GetFloat64: 10 values given for 2 variables of 11 elements (L has 10)"
    _init(h)
    assert h.refused(h.s.getFloat64, [acc_s], 2) == \
        "fmi3GetFloat64: acc_s has 1 element, 2 values given"
    _init(h)
    assert h.refused(h.s.setInt32, [points], [1, 1]) == \
        "fmi3SetInt32: bank_schedule_points has 3 elements, 2 values given"
    _init(h)
    assert h.refused(h.s.getInt32, [points], 4) == \
        "fmi3GetInt32: bank_schedule_points has 3 elements, 4 values given"
    _init(h)
    # an array's other elements have no FMI 3.0 value reference of their own
    assert h.refused(h.s.getFloat64, [L + 1], 1) == \
        f"fmi3GetFloat64: unknown value reference {L + 1}"
    _init(h)
    assert h.s.getInt32([points], 3) == [int(x) for x in
                                         next(v for v in h.md.modelVariables
                                              if v.name == "bank_schedule_points").start.split()]
    # each element under the FMI 2.0 rules, with their messages (the element's name)
    start = array_start(next(v for v in h.md.modelVariables if v.name == "L"))
    h.s.setFloat64([L], start)
    h.s.setFloat64([L], start)  # the kept request
    assert h.refused(h.s.setFloat64, [L], [*start[:3], math.nan, *start[4:]]) == \
        "fmi3SetFloat64: L_22 set to non-finite value nan at t=0"
    _init(h)
    h.s.exitInitializationMode()
    assert h.refused(h.s.setFloat64, [L], start) == \
        "fmi3SetFloat64: fixed parameter L_11 cannot be set in state StepComplete"


def test_a_gain_array_set_from_fmpy_is_the_fmi2_scalars(fmus: dict[str, Path],
                                                        fmus3: dict[str, Path],
                                                        decls: dict[str, ModelDeclaration]
                                                        ) -> None:
    """fmpy.simulate_fmu sets an FMI 3.0 array from a list (start_values): the observer's
    gain L as one array changes the estimate exactly as its ten FMI 2.0 scalars do."""
    from fmpy import simulate_fmu

    from cosim.fmu.reference import stimuli_array

    d = decls["observer"]
    names = [f"L_{i}{j}" for i in range(1, 6) for j in range(1, 3)]
    gain = [0.95 * float(d.variable(n).start) for n in names]  # A - L C stays Hurwitz
    outputs = [v.name for v in d.of("output")]

    def run(fmu: Path, starts: dict[str, Any]) -> np.ndarray:
        return simulate_fmu(str(fmu), start_time=0.0, stop_time=d.stop_time,
                            step_size=d.step_size, output_interval=d.step_size,
                            input=stimuli_array(d), output=outputs, start_values=starts,
                            fmi_type="CoSimulation")

    r2 = run(fmus["observer"], dict(zip(names, gain, strict=True)))
    r3 = run(fmus3["observer"], {"L": gain})
    base = run_reference(d, fmus3["observer"])
    for name in outputs:
        assert r2[name].tobytes() == r3[name].tobytes(), name
    assert r3["F_D_hat"].tobytes() != base["F_D_hat"].tobytes()  # the gain is used


def test_the_master_sets_array_elements_given_by_fmi2_name_as_whole_arrays(
        fmus3: dict[str, Path]) -> None:
    """cosim.master names variables as FMI 2.0 does: elements given as parameters are set with
    their array, the others at their starts; an element is connected as its array allows."""
    from cosim.master.fmi_versions import parameter_sets
    from cosim.master.instance import Instance
    from cosim.master.system import Component, SystemDefinitionError

    md = read_model_description(str(fmus3["observer"]))
    variables = {v.name: v for v in md.modelVariables}
    sets = parameter_sets(variables, array_elements(md, fmus3["observer"]),
                          {"L_12": 1.5, "m_s": 3.0, "L_51": -2.0}, lambda v, x, n: x)
    start = array_start(variables["L"])
    assert [(v.name, n) for v, _, n in sets] == [("L", "L"), ("m_s", "m_s")]
    assert sets[0][1] == [start[0], 1.5, *start[2:8], -2.0, start[9]]
    assert sets[1][1] == [3.0]
    inst = Instance(Component("obs", fmus3["observer"], {"L_22": 0.5}))
    try:
        array, k = inst.elements["L_22"]
        assert (array.name, k) == ("L", 3)
        with pytest.raises(SystemDefinitionError, match=r"obs\.L_11 is an element of the array "
                           r"L, a parameter, not a input \(connection\)"):
            inst.variable("L_11", ("input",), "connection")
        with pytest.raises(SystemDefinitionError, match="has no parameter 'L_61'"):
            inst.override({"L_61": 1.0})
    finally:
        inst.free()


@pytest.mark.parametrize(("array", "message"), [
    ('name = "m_s"\nelements = "m_s_{c}"\nrepeat = { c = ["fl", "xx"] }\ndescription = "d"',
     r"array #1 \('m_s'\): element m_s_xx is not a declared variable"),
    ('name = "mix"\nelements = "{n}"\nrepeat = { n = ["m_s_fl", "noise_seed"] }\n'
     'description = "d"', r"element noise_seed is a fixed Integer parameter, m_s_fl a fixed "
     r"Real parameter: the elements of an array are alike"),
    ('name = "k_s"\nelements = "m_s_{c}"\nrepeat = { c = ["fl", "fr"] }\ndescription = "d"',
     r"array k_s: the name is taken"),
    ('name = "m"\nelements = "m_s_{c}"\nrepeat = { c = ["fl"] }\ndescription = "d"\n'
     'unit = "kg"', r"an array has exactly the keys"),
    ('name = "m"\nelements = "m_s"\nrepeat = { c = ["fl"] }\ndescription = "d"',
     r"elements must be a name holding \{c\}"),
])
def test_bad_array_declarations_are_refused_naming_the_array(tmp_path: Path, array: str,
                                                            message: str) -> None:
    from cosim.fmu.declaration import FMU_SRC, DeclarationError, load_declaration

    src = (FMU_SRC / "fullcar" / "variables.toml").read_text()
    src = src[:src.index("[[array]]")]  # the declared arrays off, one bad one on
    bad = tmp_path / "fullcar"
    bad.mkdir()
    (bad / "variables.toml").write_text(src + "[[array]]\n" + array + "\n")
    with pytest.raises(DeclarationError, match=message):
        load_declaration(bad)
    taken = src + ('[[array]]\nname = "a"\nelements = "m_s_{c}"\nrepeat = { c = ["fl"] }\n'
                   'description = "d"\n[[array]]\nname = "b"\nelements = "m_s_{c}"\n'
                   'repeat = { c = ["fl", "fr"] }\ndescription = "d"\n')
    (bad / "variables.toml").write_text(taken)
    with pytest.raises(DeclarationError, match="element m_s_fl is already in array a"):
        load_declaration(bad)
