"""uavspline: make fixed-wing UAV missions flyable.

Curvature-bounded cubic B-spline smoothing of waypoint missions (the segment method),
per plane: horizontal (bank limit) and vertical (pull-up / push-over limit).

The public names below are loaded on first use (PEP 562 module ``__getattr__``): importing
``uavspline`` or ``uavspline.cli`` costs no scipy, matplotlib, pyproj or pymavlink, so
``uavspline --help`` and ``uavspline check`` start in a fraction of the time. ``from uavspline
import smooth_polyline`` and ``uavspline.smooth_mission(...)`` work as if loaded eagerly.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

# errors.py imports nothing heavy; the error classes are what callers catch, so load them now.
from uavspline.errors import (
    InfeasibleError,
    InputError,
    LinkError,
    MissionFormatError,
    ParamFormatError,
    TransferError,
    UavsplineError,
)

__version__ = "0.1.0"

#: public name -> the module that defines it (imported on first access)
_LAZY: dict[str, str] = {
    "Mission": "uavspline.mission",
    "MissionItem": "uavspline.mission",
    "read_mission": "uavspline.formats",
    "write_mission": "uavspline.formats",
    "validate_mission": "uavspline.validate",
    "LocalFrame": "uavspline.geo",
    "frame_for_mission": "uavspline.geo",
    "Limits": "uavspline.limits",
    "read_param_file": "uavspline.limits",
    "SmoothMissionResult": "uavspline.pipeline",
    "SmoothOptions": "uavspline.pipeline",
    "smooth_mission": "uavspline.pipeline",
    "peak_curvature": "uavspline.corner",
    "SmoothResult": "uavspline.smooth",
    "smooth_polyline": "uavspline.smooth",
    "FlightLog": "uavspline.logs",
    "read_dataflash": "uavspline.logs",
    "read_log": "uavspline.logs",
    "read_tlog": "uavspline.logs",
    "FlightScore": "uavspline.score",
    "score_flight": "uavspline.score",
    "FlyParams": "uavspline.flysim",
    "fly": "uavspline.flysim",
}

if TYPE_CHECKING:  # what type checkers and editors see; at run time __getattr__ loads these
    from uavspline.corner import peak_curvature
    from uavspline.flysim import FlyParams, fly
    from uavspline.formats import read_mission, write_mission
    from uavspline.geo import LocalFrame, frame_for_mission
    from uavspline.limits import Limits, read_param_file
    from uavspline.logs import FlightLog, read_dataflash, read_log, read_tlog
    from uavspline.mission import Mission, MissionItem
    from uavspline.pipeline import SmoothMissionResult, SmoothOptions, smooth_mission
    from uavspline.score import FlightScore, score_flight
    from uavspline.smooth import SmoothResult, smooth_polyline
    from uavspline.validate import validate_mission

__all__ = [
    "InfeasibleError",
    "InputError",
    "LinkError",
    "MissionFormatError",
    "ParamFormatError",
    "TransferError",
    "UavsplineError",
    "__version__",
    *_LAZY,
]


def __getattr__(name: str):
    """Load a public name, or a submodule accessed as an attribute, on first use."""
    module = _LAZY.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value  # later accesses skip this hook
        return value
    if not name.startswith("__"):
        try:
            # `import uavspline; uavspline.pipeline` worked while __init__ imported everything
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
