"""Validation of a whole :class:`~uavspline.mission.Mission`, once, at the public edges.

Every reader calls :func:`validate_mission` on what it parsed, and every writer calls it on what
it is about to write, so a file uavspline writes is always one it can read back. Syntax errors
(header, column count, non-numeric fields) are found by the readers themselves; this module
checks what is wrong with the items whatever format they came from.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from uavspline.errors import MissionFormatError
from uavspline.mission.model import (DO_JUMP, DO_LAND_START, FRAME_MISSION, NAV_LAST, Mission, MissionItem,
                               is_nav_command, item_column)

#: NAV commands whose x/y/z are not a position (their lat/lon fields are unused).
NAV_WITHOUT_POSITION = frozenset({
    20,  # NAV_RETURN_TO_LAUNCH
    30,  # NAV_CONTINUE_AND_CHANGE_ALT (only z is used, as an altitude)
    83,  # NAV_ALTITUDE_WAIT
    92,  # NAV_GUIDED_ENABLE
    93,  # NAV_DELAY
})

#: DO commands that carry a position in x/y/z which the autopilot uses.
DO_WITH_POSITION = frozenset({DO_LAND_START})

#: DO commands whose x/y, when finite, are latitude/longitude (range-checked only).
DO_WITH_OPTIONAL_POSITION = frozenset({
    179,  # DO_SET_HOME
    192,  # DO_REPOSITION
    195,  # DO_SET_ROI_LOCATION
    201,  # DO_SET_ROI
})


def needs_position(item: MissionItem) -> bool:
    """True when the autopilot reads a latitude/longitude/altitude from ``item``."""
    if item.frame == FRAME_MISSION:
        return False
    if is_nav_command(item.command):
        return item.command not in NAV_WITHOUT_POSITION
    return item.command in DO_WITH_POSITION


def _is_int(x: float) -> bool:
    return math.isfinite(x) and float(x).is_integer()


def validate_mission(mission: Mission, path: str | None = None,
                     lines: Sequence[int] | None = None, *, allow_empty: bool = False) -> Mission:
    """Check a mission's items; return it unchanged when valid.

    Checks: at least one item; ``items[i].seq == i`` (no gaps, no repeats); command, frame,
    current and autocontinue within their MAVLink widths; finite, in-range
    latitude/longitude and a finite altitude on every item that needs a position (lat = lon = 0
    means "current position" and is allowed); DO_JUMP (177) targets (param1 = target seq) that
    exist, are not the home item and are not the jump itself, and repeat counts (param2) that
    are integers >= -1.

    Parameters
    ----------
    mission : Mission
        The mission to check.
    path : str, optional
        File the mission was read from (or is written to); named in every error.
    lines : sequence of int, optional
        1-based line number of each item in that file, for the error message.
    allow_empty : bool
        Accept a mission without items (a vehicle's empty mission; files read and written
        allow it, the smoothing pipeline does not).

    Returns
    -------
    Mission
        ``mission`` itself.

    Raises
    ------
    MissionFormatError
        On the first problem found, naming the path, the line (when known) and the item's seq.
    """
    items = mission.items
    if not items and allow_empty:
        return mission
    if not items:
        raise MissionFormatError("mission has no items", path=path, line=None if lines is None else 1)

    def err(i: int, msg: str) -> MissionFormatError:
        line = lines[i] if lines is not None and i < len(lines) else None
        return MissionFormatError(f"item {i}: {msg}", path=path, line=line)

    jumps = _jumps_if_rest_valid(items)
    if jumps is not None:
        # every other check passed (vectorised); the DO_JUMPs are checked one by one below
        for i in jumps:
            _check_jump(mission, i, items[i], err)
        return mission
    for i, it in enumerate(items):
        if it.seq != i:
            if it.seq > i:
                raise err(i, f"sequence gap: expected seq {i}, got {it.seq}")
            raise err(i, f"sequence out of order: expected seq {i}, got {it.seq}")
    for i, it in enumerate(items):
        # the MAVLink field widths: command uint16, frame/current/autocontinue uint8
        for name, v, top in (("command", it.command, 65535), ("frame", it.frame, 255),
                             ("current", it.current, 255), ("autocontinue", it.autocontinue, 255)):
            if not 0 <= int(v) <= top:
                raise err(i, f"{name} {int(v)} out of range [0, {top}]")
        lat, lon, alt = float(it.lat_deg), float(it.lon_deg), float(it.alt_m)
        if needs_position(it):
            for name, v in (("latitude", lat), ("longitude", lon), ("altitude", alt)):
                if not math.isfinite(v):
                    raise err(i, f"{name} is {v} but command {it.command} needs a position")
        if needs_position(it) or (it.command in DO_WITH_OPTIONAL_POSITION
                                  and math.isfinite(lat) and math.isfinite(lon)):
            if not -90.0 <= lat <= 90.0:
                raise err(i, f"latitude {lat!r} out of range [-90, 90]")
            if not -180.0 <= lon <= 180.0:
                raise err(i, f"longitude {lon!r} out of range [-180, 180]")
        if it.command == DO_JUMP:
            _check_jump(mission, i, it, err)
    return mission


def _jumps_if_rest_valid(items) -> list | None:
    """The per-item checks of :func:`validate_mission` but the DO_JUMP ones, on arrays.

    Returns the indices of the DO_JUMP items when every other check passes, else None (the
    item loop then finds and reports the first problem): tens of thousands of items are
    checked in a few milliseconds instead of a Python loop over each.
    """
    n = len(items)
    try:
        cols = {name: item_column(items, name)
                for name in ("seq", "command", "frame", "current", "autocontinue",
                             "lat_deg", "lon_deg", "alt_m")}
    except (TypeError, ValueError):
        return None
    if not np.array_equal(cols["seq"], np.arange(n)):
        return None
    with np.errstate(invalid="ignore"):
        for name, top in (("command", 65535), ("frame", 255), ("current", 255), ("autocontinue", 255)):
            v = np.trunc(cols[name])  # int() of the loop
            if not np.all((v >= 0) & (v <= top)):
                return None
        cmd, frame = cols["command"], cols["frame"]
        lat, lon, alt = cols["lat_deg"], cols["lon_deg"], cols["alt_m"]
        nav = np.trunc(cmd) < NAV_LAST  # is_nav_command: int(command) < NAV_LAST
        needs = (frame != FRAME_MISSION) & np.where(
            nav, ~np.isin(cmd, list(NAV_WITHOUT_POSITION)), np.isin(cmd, list(DO_WITH_POSITION)))
        if not np.all(np.isfinite(lat[needs]) & np.isfinite(lon[needs]) & np.isfinite(alt[needs])):
            return None
        ranged = needs | (np.isin(cmd, list(DO_WITH_OPTIONAL_POSITION)) & np.isfinite(lat) & np.isfinite(lon))
        if not np.all((lat[ranged] >= -90.0) & (lat[ranged] <= 90.0)
                      & (lon[ranged] >= -180.0) & (lon[ranged] <= 180.0)):
            return None
    return np.nonzero(cmd == DO_JUMP)[0].tolist()


def _check_jump(mission: Mission, i: int, it: MissionItem, err) -> None:
    """The checks of one DO_JUMP item (raises ``err(i, ...)``)."""
    items = mission.items
    target, repeat = float(it.param1), float(it.param2)
    if not _is_int(target):
        raise err(i, f"DO_JUMP target (param1) {target!r} is not an item number")
    t = int(target)
    if not 0 <= t < len(items):
        raise err(i, f"DO_JUMP to missing item {t} (mission has items 0..{len(items) - 1})")
    if t == 0 and mission.has_home:
        raise err(i, "DO_JUMP to item 0, which is the home position")
    if t == i:
        raise err(i, "DO_JUMP targets itself")
    if not (_is_int(repeat) and repeat >= -1):
        raise err(i, f"DO_JUMP repeat count (param2) {repeat!r} is not an integer >= -1")
