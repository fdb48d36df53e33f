"""Missions: the model (items, frames, commands), validation, formats, runs, the local frame,
vehicle precision, fidelity measures and the smoothing pipeline. Uses geometry; knows no
MAVLink link."""
from uavspline.mission.model import *  # noqa: F401,F403  (the model is also ``uavspline.mission``)
