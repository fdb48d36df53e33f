"""Converting between ArduPilot-style missions (home at seq 0) and PX4-style ones (no home).

ArduPilot keeps home as mission item 0 and QGroundControl's model (``.plan`` files, WPL files
it writes) does the same for every autopilot; PX4 vehicles hold no home item. Going from one to
the other shifts every item's seq by one, so DO_JUMP targets (param1) shift too.
"""
from __future__ import annotations

from dataclasses import replace

from uavspline.errors import InputError
from uavspline.mission.model import DO_JUMP, FRAME_GLOBAL, NAV_WAYPOINT, Mission, MissionItem


def with_home(mission: Mission, lat_deg: float | None = None, lon_deg: float | None = None,
              alt_m: float = 0.0) -> Mission:
    """The mission with a home item (NAV_WAYPOINT, frame 0) put in front, DO_JUMP targets + 1.

    Without a position, home goes at the first item with a position (altitude ``alt_m``,
    AMSL), or at 0/0 ("not set") when there is none. A mission that already has a home is
    returned unchanged.
    """
    if mission.has_home:
        return mission
    if lat_deg is None or lon_deg is None:
        first = next((it for it in mission.items if it.has_position), None)
        lat_deg, lon_deg = (first.lat_deg, first.lon_deg) if first is not None else (0.0, 0.0)
    home = MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL, lat_deg=float(lat_deg),
                       lon_deg=float(lon_deg), alt_m=float(alt_m))
    shifted = [replace(it, param1=it.param1 + 1) if it.command == DO_JUMP else it for it in mission.items]
    return Mission.from_items([home] + shifted, has_home=True, meta=mission.meta)


def without_home(mission: Mission) -> Mission:
    """The mission without its home item (for PX4), DO_JUMP targets − 1.

    Raises
    ------
    InputError
        When a DO_JUMP targets the home item itself. A mission without home is returned unchanged.
    """
    if not mission.has_home:
        return mission
    items = []
    for it in mission.items[1:]:
        if it.command == DO_JUMP:
            if it.param1 < 1:
                raise InputError(f"item {it.seq}: DO_JUMP to item {it.param1:g}, the home item")
            it = replace(it, param1=it.param1 - 1)
        items.append(it)
    return Mission.from_items(items, has_home=False, meta=mission.meta)


__all__ = ["with_home", "without_home"]
