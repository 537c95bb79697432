"""The robustness suite: rig-like plants that are not the observer's model, every estimator
on the same samples, and the report (``cosim robustness``).

- :mod:`cosim.robustness.spec` — the suite spec: cases, one-effect-removed ablations,
  estimators (the package's designs and the Kalman baselines, their frozen settings);
- :mod:`cosim.robustness.run` — each case's physics once, then every estimator on its samples;
- :mod:`cosim.robustness.report` — Markdown, CSV, the targets' tally and figures;
- :mod:`cosim.robustness.duty` — the estimation error per duty bin, per estimator;
- :mod:`cosim.robustness.tune` — the one-time grid search of the noise settings.
"""

from cosim.lazy import lazy_exports

_EXPORTS = {
    **dict.fromkeys(("format_report", "targets", "write_report"), "cosim.robustness.report"),
    **dict.fromkeys(("CaseResult", "evaluate", "prepare", "run_case", "run_suite"),
                    "cosim.robustness.run"),
    **dict.fromkeys(("Case", "EstimatorSpec", "Suite", "load_suite"), "cosim.robustness.spec"),
}

__all__ = ["Case", "CaseResult", "EstimatorSpec", "Suite", "evaluate", "format_report",
           "load_suite", "prepare", "run_case", "run_suite", "targets", "write_report"]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
