"""ArduSub-style SITL emulator: pure vehicle physics (dynamics, thrusters, battery, environment,
sensors, the fixed-step :class:`sitl.simulation.Simulation`) wrapped by the autopilot and the
MAVLink server (``python -m sitl`` / ``companion-sitl``).

Layer rule (README "Layout", enforced by ``tests/test_layers.py``): the emulator is a stand-in
autopilot and shares only file formats with the companion: the error root
(``companion.errors``), mission and map files (``companion.mission.spec``,
``companion.planning.grid``), the log format (``companion.recording.foxglove``, ``.schemas``,
``.naming``) and the MAVLink transport (``companion.mavlink.link``, ``.signing``,
``.signing_args``). Frames and geodesy are its own (:mod:`sitl.geodesy`). Programs start it as
a child process with :class:`lab.launch.EmulatorProcess`.
"""
