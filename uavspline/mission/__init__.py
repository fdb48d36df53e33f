"""Missions: the model (items, frames, commands), validation, formats, runs, the local frame,
vehicle precision, fidelity measures and the smoothing pipeline. Uses geometry; knows no
MAVLink link."""
from uavspline.mission.model import *  # noqa: F401,F403  (the model is also ``uavspline.mission``)

#: The lane orders :func:`uavspline.mission.lanes.order_lanes` knows (the CLI's ``--lane-order``;
#: here, not in lanes.py, so checking an option does not load the lane recogniser).
LANE_ORDERS = ("as-drawn", "alternate", "shortest")
