"""uavspline: make fixed-wing UAV missions flyable.

Curvature-bounded cubic B-spline smoothing of waypoint missions (the segment method),
per plane: horizontal (bank limit) and vertical (pull-up / push-over limit).
"""
from uavspline.errors import (
    InfeasibleError,
    InputError,
    LinkError,
    MissionFormatError,
    TransferError,
    UavsplineError,
)
from uavspline.mission import Mission, MissionItem

__version__ = "0.1.0"

__all__ = [
    "InfeasibleError",
    "InputError",
    "LinkError",
    "Mission",
    "MissionFormatError",
    "MissionItem",
    "TransferError",
    "UavsplineError",
    "__version__",
]

from uavspline.corner import peak_curvature  # noqa: E402
from uavspline.smooth import SmoothResult, smooth_polyline  # noqa: E402

__all__ += ["SmoothResult", "peak_curvature", "smooth_polyline"]
