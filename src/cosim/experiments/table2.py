"""Table 2 of the paper, reproduced: the six experiments with three observer designs.

``default`` is the scenario's design (the package default: the discrete design of the
parameter file's ``[design]``);
``continuous`` is cosim 0.1's default, LMI (19) with separate channels and the force output
on eq (7); ``paper`` is the literal design of the paper: lumped w of eq (19), I_n performance
output, alpha = 10, with the default pole disk (without a disk the LMI is ill-posed:
minimising gamma drives the gain to infinity). Its gamma's infimum 0 is taken as the limit:
the gain that cancels w exactly, at the analytic centre of the region LMIs
(:mod:`cosim.design.decoupled`), the same under every BLAS kernel.
"""

from __future__ import annotations

import csv
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.data import paper_table2_file
from cosim.data.output import atomic_write, output_folder, write_text
from cosim.design import ObserverDesign
from cosim.design.cache import design_for
from cosim.design.settings import DesignSettings
from cosim.errors import CosimUserError, DesignError
from cosim.experiments.experiment import ExperimentResult, ensure_fmus, run_experiment
from cosim.experiments.scenario import Scenario, load_scenario, shipped_scenarios

if TYPE_CHECKING:
    from cosim.experiments.plots import FigureWriter

PAPER_TABLE2 = paper_table2_file()
DESIGNS = ("default", "continuous", "paper")


@dataclass(frozen=True)
class Table2Row:
    test: int
    scenario: str
    description: str
    paper_esr: float  # Table 2, simulation
    paper_nrmse: float  # Table 2, simulation, fraction
    esr: dict[str, float | None]  # design name -> ESR (None: design refused)
    nrmse: dict[str, float | None]


def paper_table2() -> dict[int, tuple[float, float]]:
    """{test: (ESR, NRMSE as a fraction)} of Table 2's simulation columns."""
    try:
        raw = tomllib.loads(PAPER_TABLE2.read_text(encoding="utf-8"))
        return {int(r["test"]): (float(r["esr_sim"]), float(r["nrmse_sim"]) / 100.0)
                for r in raw["test"]}
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise CosimUserError(f"{PAPER_TABLE2}: cannot read the paper's Table 2 ({exc})"
                             ) from None


def default_within_paper(fmus: dict[str, Path], settings: dict[str, Any] | None = None
                         ) -> bool:
    """True when the default design (with ``settings`` over each scenario's) keeps ESR and
    NRMSE of all six tests at or below Table 2's simulation columns."""
    from cosim.design.settings import settings_from

    paper = paper_table2()
    for k, path in enumerate(shipped_scenarios(), start=1):
        sc = load_scenario(path)
        s = settings_from(settings or {}, base=sc.design)
        run = run_experiment(sc, design=design_for(sc.params, s, sc.step), fmus=fmus,
                             progress=False)
        if not (run.esr <= paper[k][0] and run.nrmse <= paper[k][1]):
            return False
    return True


def literal_paper_settings(scenario: Scenario) -> DesignSettings:
    """The paper's own design: eq (19) lumped w, I_n output, alpha = 10, default disk."""
    return DesignSettings(alpha=10.0, radius=scenario.design.radius, formulation="paper",
                          performance="states")


def continuous_settings(scenario: Scenario) -> DesignSettings:
    """cosim 0.1's default: LMI (19) with separate channels and the force output, on eq (7)."""
    return replace(scenario.design, time="continuous", model_error_weight=0.0,
                   damper_lag="force", filter_cutoff=0.0, bias_states=False)


def run_table2(out_dir: str | Path, *, progress: Callable[[str], None] | None = None,
               figures: bool = True, fmus: dict[str, Path] | None = None,
               params: str | Path | None = None) -> tuple[list[Table2Row], dict[str, str]]:
    """Run the six scenarios with the three designs; write table2.md, table2.csv and figures.

    ``fmus`` are used as they are (default: the cached default build); ``params`` is a
    parameter file replacing the scenarios' own.

    Returns the rows and {design name: refusal reason} for designs that did not verify.
    """
    out = output_folder(out_dir, "Table 2")  # before six runs, not after
    paper = paper_table2()
    fmus = fmus if fmus is not None else ensure_fmus()
    writer = None
    if figures:  # renders in other processes while the runs go on
        from cosim.experiments.plots import FigureWriter

        writer = FigureWriter()
    try:
        rows, refused = _run_all(out, paper, fmus, params, progress, writer)
    except BaseException:  # a failure or an interrupt: the figure workers stop at once
        if writer is not None:
            writer.abandon()
        raise
    if writer is not None:
        writer.close()
    write_table2(rows, out, refused)
    return rows, refused


def _run_all(out: Path, paper: dict[int, tuple[float, float]], fmus: dict[str, Path],
             params: str | Path | None, progress: Callable[[str], None] | None,
             writer: FigureWriter | None) -> tuple[list[Table2Row], dict[str, str]]:
    """The rows of the six scenarios (three designs each); the default design's figures
    queued on ``writer``."""
    rows: list[Table2Row] = []
    refused: dict[str, str] = {}
    for path in shipped_scenarios():
        sc = load_scenario(path, None if params is None else
                           {"scenario.params": str(Path(params).resolve())})
        designs: dict[str, ObserverDesign | None] = {}
        for name, settings in (("default", sc.design), ("continuous", continuous_settings(sc)),
                               ("paper", literal_paper_settings(sc))):
            try:
                designs[name] = design_for(sc.params, settings)
            except DesignError as exc:
                designs[name] = None
                refused[name] = str(exc)
        results: dict[str, ExperimentResult | None] = {}
        for name, d in designs.items():
            if progress:
                progress(f"{sc.name}: {sc.description} - {name} design")
            results[name] = None if d is None else run_experiment(
                sc, design=d, fmus=fmus, progress=False)
        if writer is not None and results["default"] is not None:
            _figures(results["default"], out, writer)
        p_esr, p_nrmse = paper[sc.test]
        rows.append(Table2Row(
            test=sc.test, scenario=sc.name, description=sc.description, paper_esr=p_esr,
            paper_nrmse=p_nrmse,
            esr={n: (r.esr if r else None) for n, r in results.items()},
            nrmse={n: (r.nrmse if r else None) for n, r in results.items()}))
    return rows, refused


def _figures(res: ExperimentResult, out: Path, writer: FigureWriter) -> None:
    sc = res.scenario
    writer.submit(res.result.data, out, sc.name, title=f"Test {sc.test}: {sc.description}",
                  metric_start=sc.metric_start, esr=res.esr, nrmse=res.nrmse,
                  design=res.design.label())


def format_table2(rows: list[Table2Row], refused: dict[str, str] | None = None) -> str:
    """Markdown table: paper simulation column beside ours, the three designs."""
    lines = [
        "| test | scenario | ESR paper | ESR default | ESR cosim 0.1 continuous "
        "| ESR literal paper design | NRMSE paper | NRMSE default "
        "| NRMSE cosim 0.1 continuous | NRMSE literal paper design |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        esr = " | ".join(_cell(r.esr[n], r.paper_esr, "{:.4f}") for n in DESIGNS)
        nrmse = " | ".join(_cell(r.nrmse[n], r.paper_nrmse, "{:.2%}") for n in DESIGNS)
        lines.append(f"| {r.test} | {r.description} | {r.paper_esr:.4f} | {esr} "
                     f"| {100 * r.paper_nrmse:.2f} % | {nrmse} |")
    met = sum(1 for r in rows for v, p in ((r.esr["default"], r.paper_esr),
                                           (r.nrmse["default"], r.paper_nrmse))
              if v is not None and v <= p)
    lines += ["", f"Default design at or below the paper's simulation value: {met} of "
              f"{2 * len(rows)} entries (ESR and NRMSE of six tests). Metric window: t >= 1 s."]
    for name, why in (refused or {}).items():
        lines.append(f"The {name} design was refused: {why}")
    return "\n".join(lines)


def write_table2(rows: list[Table2Row], out: Path, refused: dict[str, str]) -> None:
    def table(fh: Any) -> None:
        w = csv.writer(fh)
        w.writerow(["test", "scenario", "esr_paper", "esr_default", "esr_continuous",
                    "esr_paper_design", "nrmse_paper", "nrmse_default", "nrmse_continuous",
                    "nrmse_paper_design"])
        for r in rows:
            w.writerow([r.test, r.scenario, r.paper_esr, *(r.esr[n] for n in DESIGNS),
                        r.paper_nrmse, *(r.nrmse[n] for n in DESIGNS)])

    write_text(out / "table2.md", format_table2(rows, refused) + "\n", what="Table 2")
    atomic_write(out / "table2.csv", table, what="Table 2")


def _cell(value: float | None, paper: float, fmt: str) -> str:
    if value is None:
        return "refused"
    mark = "" if value <= paper else " (above)"
    return fmt.format(value) + mark
