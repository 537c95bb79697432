"""The observer on live or recorded samples, and real-time pacing.

- :mod:`cosim.hil.protocol` — the UDP packet format (version 1);
- :mod:`cosim.hil.bridge` — the rig bridge (``cosim hil``);
- :mod:`cosim.hil.rig_emulator` — a scenario's plant played over UDP (``cosim rig-emulator``);
- :mod:`cosim.hil.replay` — the observer FMU on a recorded CSV (``cosim replay``), and the
  per-sample stepper the bridge shares;
- :mod:`cosim.hil.realtime` — wall-clock pacing and lateness (``cosim run --realtime``).
"""
