"""Identification of the damper from a rig recording (``cosim identify``).

- :mod:`cosim.identify.plant` — the QoVPlant FMU stepped over a recording's road and duty;
- :mod:`cosim.identify.models` — the damper structures a fit can take (tanh, tanh with the lag
  on the field, Bouc-Wen, Spencer) and what each fits;
- :mod:`cosim.identify.recording` — the recording's checks and split into a fit and a
  validation part;
- :mod:`cosim.identify.nuisances` — what a fit adjusts beside the parameters: the duty's delay
  and the plant's initial state;
- :mod:`cosim.identify.search` — one candidate's least-squares problem: its coordinates
  (logarithms, bounded), its weighted residual, and the search that holds what ends on a
  bound there;
- :mod:`cosim.identify.fit` — the output-error least-squares fit, standard errors,
  correlations, the ranking;
- :mod:`cosim.identify.identifiability` — the fit's warnings: values at a bound, parameters
  the data do not determine, confounded pairs, residuals far from white;
- :mod:`cosim.identify.uncertainty` — standard errors that hold when the residuals are
  coloured (autocorrelation-consistent), profile intervals, confounded combinations;
- :mod:`cosim.identify.independent` — recordings of an independent quarter car (not the
  FMU's C), the test data of the identification;
- :mod:`cosim.identify.report` — the parameter file, the report, the residual figure;
- :mod:`cosim.identify.example` — recordings made by the package's own plant (the shipped
  ``identify_example.csv``).

It reads recordings as ``cosim replay`` does (:mod:`cosim.hil.replay`), scores with
:mod:`cosim.experiments.metrics` and writes parameter files that
:func:`~cosim.design.parameter_file.load_parameter_file` reads, so the result drives
``cosim design --params``, ``cosim build --design`` and ``cosim replay --design`` unchanged.
"""
