"""Geometry: pure numerics over float64 arrays (corners, curvature bounding, B-splines,
turns, the 3D path, densification). Knows nothing of missions, files or vehicles."""

#: Accepted values of the ``turns`` switch of :func:`uavspline.smooth_mission` (here, not in
#: :mod:`uavspline.geometry.turns`, so checking an option does not load the outside-turn planner).
TURN_MODES = ("fidelity", "outside", "inside")
