"""The emulated ArduSub autopilot, in two layers.

Core (pure, time-injected, no MAVLink messages): :mod:`.autopilot` (arming, modes, failsafes,
home/origin, the loop), :mod:`.modes` (one file per flight mode, each seeing only a
:class:`.context.ModeContext`), :mod:`.mission` (storage and sequencer), :mod:`.mission_commands`
(NAV/DO start and verify), :mod:`.controllers`, :mod:`.navigation`, :mod:`.failsafe`,
:mod:`.params`, :mod:`.state`, :mod:`.events` (what the core has to tell), :mod:`.mav_numbers`
(the MAVLink enum values the core stores missions in).

Interface (the only layer that imports pymavlink): :mod:`.interface` (message dispatch),
:mod:`.commands` (MAV_CMD -> handler table), :mod:`.setpoints` (pure decoding),
:mod:`.telemetry` (one builder per message), :mod:`.streams`, :mod:`.mission_protocol`.
``tests/test_layers.py`` checks the split.
"""
