"""uavspline: make fixed-wing UAV missions flyable.

Curvature-bounded cubic B-spline smoothing of waypoint missions (the segment method),
per plane: horizontal (bank limit) and vertical (pull-up / push-over limit).
"""
from uavspline.errors import (
    InfeasibleError,
    InputError,
    LinkError,
    MissionFormatError,
    ParamFormatError,
    TransferError,
    UavsplineError,
)
from uavspline.mission import Mission, MissionItem
from uavspline.formats import read_mission, write_mission
from uavspline.validate import validate_mission
from uavspline.geo import LocalFrame, frame_for_mission
from uavspline.limits import Limits, read_param_file
from uavspline.pipeline import SmoothMissionResult, smooth_mission

__version__ = "0.1.0"

__all__ = [
    "InfeasibleError",
    "InputError",
    "Limits",
    "LocalFrame",
    "LinkError",
    "Mission",
    "MissionFormatError",
    "MissionItem",
    "ParamFormatError",
    "TransferError",
    "UavsplineError",
    "read_mission",
    "validate_mission",
    "write_mission",
    "__version__",
    "frame_for_mission",
    "read_param_file",
    "SmoothMissionResult",
    "smooth_mission",
]

from uavspline.corner import peak_curvature  # noqa: E402
from uavspline.smooth import SmoothResult, smooth_polyline  # noqa: E402

__all__ += ["SmoothResult", "peak_curvature", "smooth_polyline"]

from uavspline.logs import FlightLog, read_dataflash, read_log, read_tlog  # noqa: E402
from uavspline.score import FlightScore, score_flight  # noqa: E402
from uavspline.flysim import FlyParams, fly  # noqa: E402

__all__ += ["FlightLog", "FlightScore", "FlyParams", "fly", "read_dataflash", "read_log",
            "read_tlog", "score_flight"]
