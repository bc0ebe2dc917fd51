"""Companion computer for ArduSub-style underwater vehicles.

Planning (APF-AC and reference planners), MAVLink routing and mission execution, ADRC control,
and MCAP logging. See README.md for the layout.
"""

__version__ = "0.1.0"
