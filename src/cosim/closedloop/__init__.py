"""The observer in the loop: semi-active control laws fed the true or the estimated damper
force, beside fixed duties (``cosim closedloop``).

- :mod:`cosim.closedloop.run` — one scenario's runs (each law with each force, fixed duties),
  their comfort, road-holding and estimation figures and the loop's stability check;
- :mod:`cosim.closedloop.report` — ``closedloop.md``, ``closedloop.csv``, the figures;
- :mod:`cosim.closedloop.command` — the command.
"""
