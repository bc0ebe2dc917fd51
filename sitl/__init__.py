"""ArduSub-style SITL emulator: pure vehicle physics (dynamics, thrusters, battery, environment,
sensors, the fixed-step :class:`sitl.simulation.Simulation`) wrapped by the autopilot and the
MAVLink server (``python -m sitl`` / ``companion-sitl``)."""
