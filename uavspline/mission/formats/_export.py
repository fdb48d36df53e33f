"""What the viewing exports (KML, GeoJSON) share: the mission's legs, paths given as arrays."""
from __future__ import annotations

from typing import Any

import numpy as np

from uavspline.errors import InputError
from uavspline.mission.geo import is_usable_position
from uavspline.mission.model import FRAME_ALT_REFERENCE, Mission, MissionItem
from uavspline.mission.validate import validate_mission

COMMAND_NAMES = {16: "WAYPOINT", 17: "LOITER_UNLIM", 18: "LOITER_TURNS", 19: "LOITER_TIME",
                 20: "RETURN_TO_LAUNCH", 21: "LAND", 22: "TAKEOFF", 30: "CONTINUE_AND_CHANGE_ALT",
                 31: "LOITER_TO_ALT", 82: "SPLINE_WAYPOINT", 84: "VTOL_TAKEOFF", 85: "VTOL_LAND",
                 93: "DELAY", 177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 189: "DO_LAND_START"}


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(int(command), f"CMD_{int(command)}")


def leg_items(mission: Mission) -> list[MissionItem]:
    """The positioned items the aircraft flies through, in order (home and 0/0 items left out)."""
    home = mission.home
    return [it for it in mission.items if it is not home and is_usable_position(it)]


def altitude_reference(mission: Mission) -> tuple[str, float]:
    """(``"absolute"`` or ``"relative"``, offset to add) for showing the mission's altitudes.

    All-AMSL items are absolute as they are; all home-relative items become absolute by adding
    a usable AMSL home's altitude; anything else (terrain frames, mixed, no home) is shown
    relative to the ground with the altitudes unchanged.
    """
    refs = {FRAME_ALT_REFERENCE.get(it.frame, "other") for it in leg_items(mission)}
    home = mission.home
    if refs == {"amsl"}:
        return "absolute", 0.0
    if refs == {"relative"} and home is not None and is_usable_position(home) \
            and FRAME_ALT_REFERENCE.get(home.frame) == "amsl":
        return "absolute", float(home.alt_m)
    return "relative", 0.0


def as_path(name: str, path: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(lat, lon, alt)`` arrays from a ``(lat, lon, alt)`` tuple, an ``(n, 3)`` array or a Mission."""
    if path is None:
        return None
    if isinstance(path, Mission):
        items = leg_items(path)
        return (np.array([it.lat_deg for it in items], float), np.array([it.lon_deg for it in items], float),
                np.array([it.alt_m for it in items], float))
    if isinstance(path, np.ndarray) and path.ndim == 2 and path.shape[1] == 3:
        lat, lon, alt = path[:, 0], path[:, 1], path[:, 2]
    else:
        try:
            lat, lon, alt = path
        except (TypeError, ValueError):
            raise InputError(f"{name} must be (lat, lon, alt) arrays, an (n, 3) array or a Mission") from None
    lat, lon, alt = (np.asarray(a, dtype=float).ravel() for a in (lat, lon, alt))
    if not (lat.shape == lon.shape == alt.shape):
        raise InputError(f"{name}: lat, lon, alt have different lengths {lat.size}, {lon.size}, {alt.size}")
    for axis, a in (("lat", lat), ("lon", lon), ("alt", alt)):
        if not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise InputError(f"{name}: {axis}[{i}] is {float(a[i])!r}; every value must be finite")
    if np.any(np.abs(lat) > 90) or np.any(np.abs(lon) > 180):
        raise InputError(f"{name}: latitude or longitude out of range")
    return lat, lon, alt


def check_mission(mission: Mission) -> Mission:
    return validate_mission(mission, allow_empty=True)
