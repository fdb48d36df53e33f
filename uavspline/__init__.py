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
    "Mission": "uavspline.mission.model",
    "MissionItem": "uavspline.mission.model",
    "read_mission": "uavspline.mission.formats",
    "write_mission": "uavspline.mission.formats",
    "validate_mission": "uavspline.mission.validate",
    "LocalFrame": "uavspline.mission.geo",
    "frame_for_mission": "uavspline.mission.geo",
    "Limits": "uavspline.mission.limits",
    "read_param_file": "uavspline.mission.limits",
    "SmoothMissionResult": "uavspline.mission.pipeline",
    "SmoothOptions": "uavspline.mission.pipeline",
    "smooth_mission": "uavspline.mission.pipeline",
    "peak_curvature": "uavspline.geometry.corner",
    "SmoothResult": "uavspline.geometry.smooth",
    "smooth_polyline": "uavspline.geometry.smooth",
    "FlightLog": "uavspline.mavlink.logs",
    "read_dataflash": "uavspline.mavlink.logs",
    "read_log": "uavspline.mavlink.logs",
    "read_tlog": "uavspline.mavlink.logs",
    "FlightScore": "uavspline.flight.score",
    "score_flight": "uavspline.flight.score",
    "FlyParams": "uavspline.flight.flysim",
    "fly": "uavspline.flight.flysim",
}

if TYPE_CHECKING:  # what type checkers and editors see; at run time __getattr__ loads these
    from uavspline.geometry.corner import peak_curvature
    from uavspline.flight.flysim import FlyParams, fly
    from uavspline.mission.formats import read_mission, write_mission
    from uavspline.mission.geo import LocalFrame, frame_for_mission
    from uavspline.mission.limits import Limits, read_param_file
    from uavspline.mavlink.logs import FlightLog, read_dataflash, read_log, read_tlog
    from uavspline.mission.model import Mission, MissionItem
    from uavspline.mission.pipeline import SmoothMissionResult, SmoothOptions, smooth_mission
    from uavspline.flight.score import FlightScore, score_flight
    from uavspline.geometry.smooth import SmoothResult, smooth_polyline
    from uavspline.mission.validate import validate_mission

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
            # `import uavspline; uavspline.mission.pipeline` worked while __init__ imported everything
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


# --- the modules' old flat paths (before the layers), kept importable for one release -------
#: old module -> its place now; ``import uavspline.transfer`` gives ``uavspline.mavlink.transfer``
#: itself (the same module object, so monkeypatching and isinstance keep working).
_MOVED: dict[str, str] = {
    "uavspline.corner": "uavspline.geometry.corner",
    "uavspline.bound": "uavspline.geometry.bound",
    "uavspline.smooth": "uavspline.geometry.smooth",
    "uavspline.ppoly": "uavspline.geometry.ppoly",
    "uavspline.turns": "uavspline.geometry.turns",
    "uavspline.path": "uavspline.geometry.path",
    "uavspline.densify": "uavspline.geometry.densify",
    "uavspline.arcs": "uavspline.geometry.arcs",
    "uavspline.placement": "uavspline.geometry.placement",
    "uavspline.turnplan": "uavspline.geometry.turnplan",
    "uavspline.validate": "uavspline.mission.validate",
    "uavspline.home": "uavspline.mission.home",
    "uavspline.runs": "uavspline.mission.runs",
    "uavspline.limits": "uavspline.mission.limits",
    "uavspline.precision": "uavspline.mission.precision",
    "uavspline.geo": "uavspline.mission.geo",
    "uavspline.pipeline": "uavspline.mission.pipeline",
    "uavspline.feasibility": "uavspline.mission.feasibility",
    "uavspline.fidelity": "uavspline.mission.fidelity",
    "uavspline.plot": "uavspline.mission.plot",
    "uavspline.formats": "uavspline.mission.formats",
    "uavspline.fence": "uavspline.mission.fence",
    "uavspline.lanes": "uavspline.mission.lanes",
    "uavspline.wire": "uavspline.mavlink.wire",
    "uavspline.link": "uavspline.mavlink.link",
    "uavspline.transfer": "uavspline.mavlink.transfer",
    "uavspline.safeupload": "uavspline.mavlink.safeupload",
    "uavspline.params": "uavspline.mavlink.params",
    "uavspline.sim": "uavspline.mavlink.sim",
    "uavspline.relay": "uavspline.mavlink.relay",
    "uavspline.replay": "uavspline.mavlink.replay",
    "uavspline.logs": "uavspline.mavlink.logs",
    "uavspline.score": "uavspline.flight.score",
    "uavspline.flysim": "uavspline.flight.flysim",
    "uavspline.logplot": "uavspline.flight.logplot",
    "uavspline.sitl": "uavspline.flight.sitl",
    "uavspline.sitlflights": "uavspline.flight.sitlflights",
    "uavspline.airframe": "uavspline.flight.airframe",
    "uavspline.segments": "uavspline.flight.segments",
}


class _MovedModules:
    """A meta-path finder and loader that serves each old module name as its new module."""

    @staticmethod
    def _target(fullname: str) -> str | None:
        if fullname in _MOVED:
            return _MOVED[fullname]
        head, _, tail = fullname.partition(".formats.")  # uavspline.formats.wpl and the like
        if head == "uavspline" and tail:
            return f"uavspline.mission.formats.{tail}"
        return None

    def find_spec(self, fullname, path=None, target=None):
        new = self._target(fullname)
        if new is None:
            return None
        import importlib.util

        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        module = importlib.import_module(self._target(spec.name))
        self._spec = module.__spec__  # the import system overwrites it: put it back below
        return module

    def exec_module(self, module):
        module.__spec__ = self._spec


import sys as _sys  # noqa: E402

_sys.meta_path.insert(0, _MovedModules())  # before an editable install's finder
del _sys
