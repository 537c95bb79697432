"""The reference result an FMU carries (FMI-LS-REF): the freshly built FMU run with fmpy over
its declared reference experiment, with the stimuli and the manifest, in :data:`LS_REF`."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from cosim.fmu.declaration import ModelDeclaration
from cosim.fmu.toolchains import BuildError

LS_REF = "extra/org.fmi-standard.fmi-ls-ref"

def stimuli_array(decl: ModelDeclaration) -> np.ndarray | None:
    """The reference-run input signal (fmpy structured array, linear between points)."""
    if not decl.stimuli:
        return None
    times = sorted({t for pts in decl.stimuli.values() for t, _ in pts})
    dtype = [("time", np.float64)] + [(n, np.float64) for n in decl.stimuli]
    arr = np.zeros(len(times), dtype=dtype)
    arr["time"] = times
    for n, pts in decl.stimuli.items():
        ts, vs = zip(*pts, strict=True)
        arr[n] = np.interp(times, ts, vs)
    return arr


def stimuli_array3(decl: ModelDeclaration) -> np.ndarray | None:
    """:func:`stimuli_array` as the FMI 3.0 variant takes it: an array input with any
    element stimulated is one field of its shape, its other elements at their starts."""
    from cosim.fmu.fmi3 import fmi3_variables

    flat = stimuli_array(decl)
    if flat is None:
        return None
    fields: list[tuple[str, list[str | float]]] = []
    for v3 in fmi3_variables(decl):
        names = [e.name for e in v3.elements]
        if any(n in decl.stimuli for n in names):
            fields.append((v3.name, [n if n in decl.stimuli else float(e.start or 0.0)
                                     for n, e in zip(names, v3.elements, strict=True)]))
    shapes = {v3.name: v3.shape for v3 in fmi3_variables(decl)}
    dtype = [("time", np.float64)] + [(n, np.float64, shapes[n]) if shapes[n] else
                                      (n, np.float64) for n, _ in fields]
    arr = np.zeros(len(flat), dtype=dtype)
    arr["time"] = flat["time"]
    for name, columns in fields:
        values = np.stack([flat[c] if isinstance(c, str) else np.full(len(flat), c)
                           for c in columns], axis=1)
        arr[name] = values.reshape(arr[name].shape)
    return arr


def run_reference(decl: ModelDeclaration, fmu: Path) -> np.ndarray:
    """Run ``fmu`` with fmpy over the declared reference experiment; return the result. An
    FMI 3.0 FMU's arrays are inputs and outputs of their shape (:func:`stimuli_array3`)."""
    from fmpy import simulate_fmu

    from cosim.fmu.fmi3 import fmi3_variables

    with zipfile.ZipFile(fmu) as z:
        fmi3 = b'fmiVersion="3.0"' in z.read("modelDescription.xml")[:400]
    outputs = ([v3.name for v3 in fmi3_variables(decl) if v3.first.causality == "output"]
               if fmi3 else [v.name for v in decl.of("output")])
    return simulate_fmu(
        str(fmu),
        start_time=0.0,
        stop_time=decl.stop_time,
        step_size=decl.step_size,
        output_interval=decl.step_size,
        input=stimuli_array3(decl) if fmi3 else stimuli_array(decl),
        output=outputs,
        fmi_type="CoSimulation",
    )


def write_reference(decl: ModelDeclaration, fmu: Path, dest: Path) -> None:
    """Write the FMI-LS-REF manifest, stimuli and reference CSV of ``fmu`` into ``dest``."""
    from fmpy.util import write_csv

    try:
        result = run_reference(decl, fmu)
    except Exception as exc:
        raise BuildError(f"reference run of {fmu.name} failed: {exc}") from exc
    ref_name = f"{decl.identifier}-ref.csv"
    write_csv(str(dest / ref_name), result)
    with zipfile.ZipFile(fmu) as z:
        fmi3 = b'fmiVersion="3.0"' in z.read("modelDescription.xml")[:400]
    stim = stimuli_array3(decl) if fmi3 else stimuli_array(decl)
    stim_xml = ""
    if stim is not None:
        write_csv(str(dest / f"{decl.identifier}-in.csv"), stim)
        stim_xml = f'\n    <Stimuli source="{decl.identifier}-in.csv"/>'
    (dest / "fmi-ls-manifest.xml").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        "<fmiReferences\n"
        '  xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"\n'
        '  fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"\n'
        '  fmi-ls:fmi-ls-version="1.0.0-rc.1"\n'
        '  fmi-ls:fmi-ls-description="Layered Standard providing reference stimuli and '
        'results for an FMU.">\n'
        f'  <Experiment name="default" description="Default experiment, parameters at their '
        f'start values" startTime="0.0" stopTime="{decl.stop_time!r}" '
        f'stepSize="{decl.step_size!r}" tolerance="1e-12">{stim_xml}\n'
        f'    <References source="{ref_name}"/>\n'
        "  </Experiment>\n"
        "</fmiReferences>\n"
    )
