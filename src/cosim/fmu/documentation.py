"""``documentation/index.html`` of an FMU: the model, its variables (from the declaration),
what a tool user needs, the paper and the project's readings of it.
"""

from __future__ import annotations

import html

from cosim import __version__
from cosim.fmu.declaration import ModelDeclaration
from cosim.fmu.fmi3 import FMI3_TYPE, fmi3_variables, fmi3_vr
from cosim.fmu.generate import LOG_CATEGORIES, PAPER, number_text

#: What the FMI 3.0 variant's documentation adds to the interface above.
FMI3_HTML = """<p>This is the FMI 3.0 co-simulation variant, built from the same declaration as
the FMI 2.0 FMU and bit-identical to it: the FMI 2.0 functions named above are its fmi3
counterparts (fmi3GetFloat64, fmi3SetFloat64, fmi3ExitInitializationMode, ...), with the same
checks and messages. Value references are unique across types: a Float64 keeps the FMI 2.0
reference, an Int32 has 1000000000 added, a Boolean 2000000000; <code>time</code> (vr 0) is
the independent variable. No event mode, no early return, no clocks. A quantity that is an
array (a gain matrix, a per-corner parameter) is one array variable here, its value reference
its first element's: the table names each element as NAME[i, j] (row-major, from 0); getting
or setting it takes all its elements.</p>
"""

#: The project's readings of the paper (errata and gaps), in every FMU's documentation.
DECISIONS_HTML = """<h2>Readings of the paper</h2>
<ol>
<li>State vector x = [z_def, dz_s, t_def, dz_us, F_ER] with dz_us the absolute unsprung velocity,
t_def = z_us - z_r the tire deflection and the road input w1 = dz_r (road velocity), so that
dB = [0 0 -1 0 0]^T: the only reading under which the paper's matrix A makes sense.</li>
<li>F_NL = f_c tanh(a_vel dz_def + a_disp z_def): Table 1 gives a1 = 21 as the velocity
coefficient and a2 = 13 1/m as the displacement coefficient; eq (3) prints them swapped.</li>
<li>The observer omits the term dB w1 of eq (8): the road is unknown. F_NL is evaluated at the
estimate.</li>
<li>U is a PWM duty cycle in [0, 1] (Table 1's 10 % is 0.10).</li>
<li>Sensor noise y = C x + dC w2, dC = [0.1, 0.005] m/s2, w2 unit-variance white noise at the
sample rate, independent per sensor, seeded.</li>
<li>Minimising gamma in LMI (19) alone drives L to infinity; the design adds the disk
|lambda| &lt; radius to the half plane Re lambda &lt; -alpha and verifies every design.</li>
<li>Disturbance channels: the paper's lumped scalar w, or road and sensor noise separately
(the default).</li>
<li>Performance output: the damper-force error (the default) or the paper's whole error
vector (I_n).</li>
</ol>"""


#: What a user of the FMUs in another tool needs, on every FMU's page (the README says the same).
TOOL_USE_HTML = """<h2>Using these FMUs in another tool</h2>
<h3>New gains</h3>
<p>The observer's gain is the start value of its parameters <code>L_11</code> ...
<code>L_52</code> (row: state z_def, dz_s, t_def, dz_us, F_ER; column 1: acc_s, 2: acc_us), plus
<code>L_&lt;state&gt;_1</code> and <code>L_&lt;state&gt;_2</code> for the states a structure
option adds; a duty schedule adds the gains of its points 2 ... N as <code>L&lt;k&gt;_*</code>
and their duties as <code>schedule_u&lt;k&gt;</code>, and a bank its other designs as
<code>b&lt;b&gt;_*</code>. To change them, design and build again: <code>cosim design [options]
--json d.json</code> prints and verifies the design, then <code>cosim build --design d.json
--out DIR</code> writes FMUs whose start values are that design's (gains, structure,
<code>design_step</code>, sub-step, schedule). They are fixed parameters, settable before
initialization, but a schedule has up to 198 gains: take them from the design record. A gain
whose error does not decay, a schedule that does not cover [0, 1] or does not increase, and a
bank with two designs for one sample time are refused by fmi2ExitInitializationMode.</p>
<h3>Other vehicle parameters need a new design</h3>
<p>The gain is computed for the Table 1 values of the observer's model. Changing a mass, a
stiffness or the damper's parameters in the observer without a new gain leaves a gain designed
for another vehicle: redesign with the new values, <code>cosim design --params new.toml --json
d.json</code>, then <code>cosim build --params new.toml --design d.json</code> (the plant's and
the observer's start values both come from the file).</p>
<h3>Sample time</h3>
<p>The FMUs built without a design carry the default design at 1, 2, 5 and 10 ms and take, at
every step, the one made for that step (a step with no design of its own takes the nearest,
warned once). A design of your own (<code>design_step</code> Ts &gt; 0) is optimal at steps of
Ts, and another step is taken and warned about once: design for your rate with <code>cosim
design --sample-time Ts</code>, or for several rates and build them into one FMU with
<code>cosim build --design</code> repeated. A continuous gain (<code>design_step</code> 0) runs
at any step; it is tested from 0.1 to 10 ms. A tool that steps faster than the observer samples
sets <code>sampling = 1</code>: the observer then samples every design_step on its own
clock. A sliver step, shorter than 1e-6 of the design step (a master whose accumulated time
falls just short of its stop time makes one), is no sample: the estimate holds, without a
warning.</p>
<h3>Signs and units of the accelerations</h3>
<p>acc_s and acc_us are in m/s2, positive upwards (the axis of z_s, z_us and the road height
z_r), and gravity is removed: they are deviations from the static equilibrium, 0 at rest. A
vertical accelerometer that reads 1 g at rest needs that reading subtracted first.</p>
<h3>input_hold: which value for which tool</h3>
<p>What decides is when the observer's inputs are sampled. A master that gives every FMU its
inputs at the start of the communication step (Jacobi: libcosim, fmpy's SSP runner, the
container of <code>cosim export-container</code>) needs <code>input_hold = 0</code>. A master
that steps the plant first and hands the observer the sample at the end of the step
(Gauss-Seidel, as cosim's own master does), and a rig that delivers each sample before the step
to its time, can use <code>input_hold = 1</code>. In Simulink (FMU Import block),
OpenModelica/OMSimulator or any tool whose order you do not know, use 0: it is right under
either order, at the cost of half a step of delay (0.17 N RMS force error against 0.046 N with
the interpolation, 5-45 Hz at 1 ms, continuous gain); with a sensor filter or delay it is the
better choice anyway.</p>
<h3>Platforms and compiling</h3>
<p>The FMUs hold <code>binaries/linux64</code>; <code>cosim build --platform
linux64,win64</code> adds <code>binaries/win64</code> DLLs cross-compiled with mingw-w64
(Debian: gcc-mingw-w64-x86-64). For any other platform, <code>sources/</code> holds all the C
(C99, no dependency beyond libm) and a CMakeLists.txt: <code>cmake -S sources -B build
&amp;&amp; cmake --build build --config Release</code> puts the library in
<code>build/binaries/&lt;platform&gt;/</code>; copy that folder into the FMU's
<code>binaries/</code> and zip the FMU again.</p>"""


def documentation_html(decl: ModelDeclaration, fmi: int = 2) -> str:
    """documentation/index.html: the model, its variables (from the declaration), the paper;
    for FMI 3.0 (``fmi=3``) with its value references and a note on what differs."""
    rows = []
    where: dict[str, tuple[str, int]] = {}  # FMI 3.0: an array's elements, NAME[i, j], vr
    for v3 in fmi3_variables(decl) if fmi == 3 else []:
        for k, e in enumerate(v3.elements if v3.shape else ()):
            index = []
            for n in reversed(v3.shape):
                index.insert(0, str(k % n))
                k //= n
            where[e.name] = (f"{e.name} = {v3.name}[{', '.join(index)}]", v3.vr)
    for v in decl.variables:
        start = "" if v.start is None else number_text(v.start)
        rng = ""
        if v.min is not None or v.max is not None:
            lo = "" if v.min is None else number_text(v.min)
            hi = "" if v.max is None else number_text(v.max)
            rng = f"[{lo}, {hi}]"
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{html.escape(str(c))}</td>"
                for c in (*where.get(v.name, (v.name, v.vr if fmi == 2 else fmi3_vr(v))),
                          v.type if fmi == 2 else FMI3_TYPE[v.type], v.causality,
                          v.variability, v.unit or "", start, rng, v.description)
            )
            + "</tr>"
        )
    return f"""<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{decl.identifier}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px;font-size:90%}}
</style></head>
<body>
<h1>{decl.identifier}</h1>
<p>{html.escape(decl.description)}</p>
{decl.documentation}
<h2>Interface</h2>
<p>FMI 2.0 co-simulation, variable communication step size (every step integrates exactly
over the given communicationStepSize), get/set and serialize FMU state (a pointer-free,
versioned, checksummed byte image, re-validated when it is set or deserialized), many instances
per process. Non-finite inputs or parameters and unknown value references return fmi2Error with a
log message naming the variable. An input outside its range (the range column below, its
plausibility limits) returns fmi2Error, unless it is saturated (then one warning). Invalid
parameters, a parameter outside its range included, are reported by fmi2ExitInitializationMode
(or the first fmi2GetReal of Initialization Mode). Every value fmi2GetReal returns is finite.
Log categories:
{", ".join(n for n, _ in LOG_CATEGORIES)}.</p>
{FMI3_HTML if fmi == 3 else ""}<h2>Variables</h2>
<table>
<tr><th>name</th><th>vr</th><th>type</th><th>causality</th><th>variability</th><th>unit</th>
<th>start</th><th>range</th><th>description</th></tr>
{chr(10).join(rows)}
</table>
{TOOL_USE_HTML}
<h2>Reference</h2>
<p>Paper: {PAPER}. Equation and table numbers above are the paper's; where the paper is
ambiguous or in error, the reading used is stated where it matters and listed below. A
reference result of a short run is in <code>extra/org.fmi-standard.fmi-ls-ref/</code>.</p>
{DECISIONS_HTML}
<p>Generated by cosim {__version__} from <code>fmu_src/{decl.name}/variables.toml</code>.</p>
</body>
</html>
"""
