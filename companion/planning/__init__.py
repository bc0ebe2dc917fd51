"""Grid path planning: maps, the five planners, and path-to-waypoint conversion.

Every planner is a pure function over a :class:`~companion.planning.grid.GridMap`; cells are
``(row, col)`` with row 0 the northern row (the first line of a text map file).
"""
