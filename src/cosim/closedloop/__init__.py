"""The observer in the loop: semi-active control laws fed the true or the estimated damper
force, beside fixed duties (``cosim closedloop``).

- :mod:`cosim.closedloop.run` — one scenario's runs (each law with each force, fixed duties),
  their comfort, road-holding and estimation figures and the loop's stability check;
- :mod:`cosim.closedloop.report` — ``closedloop.md``, ``closedloop.csv``, the figures.
"""

#: The scenarios ``cosim closedloop`` runs without arguments: rough roads and bumps, the
#: paper's plant and the rig-like one.
DEFAULT_SCENARIOS = ("loop_rough", "loop_bumps", "loop_rig_rough", "loop_rig_bumps")
