"""Mission items at the precision a vehicle stores them.

A vehicle does not keep the floats a ground station sends. ArduPilot (``AP_Mission``) keeps a
position item's latitude and longitude as integer 1e-7 degrees and its altitude as an integer
number of centimetres, computed as ``(int32)(z * 100.0f)`` from the float32 ``z`` of
MISSION_ITEM_INT: the altitude is cut toward zero, so 84.20883 m is held as 84.20 m, and even
an exact centimetre such as 38.67 m (float32 38.66999817) can be held one centimetre low.
A NAV_WAYPOINT's acceptance radius (param2) and its param3 are whole metres in one byte
(a negative value wraps to 255); its param1 and param4 are not stored by ArduPlane at all.
(Measured on ArduPlane 4.7 SITL; ``AP_Mission::mavlink_int_to_mission_cmd``.)

So that what the product keeps, reports and compares is what the vehicle flies:

* :func:`mission_to_vehicle_precision` rounds every stored field to what the vehicle will hold
  (altitudes to the nearest centimetre, not cut: see below);
* :func:`ardupilot_wire_alt` is the float the uploader sends for an altitude, chosen so that
  ArduPilot's truncation stores exactly the centimetre the mission holds;
* :func:`ardupilot_alt_cm_stored` emulates ArduPilot's conversion (tests and comparisons).

Examples
--------
>>> ardupilot_alt_cm_stored(84.20883)
8420
>>> ardupilot_alt_cm_stored(ardupilot_wire_alt(38.67))
3867
>>> round(ardupilot_wire_alt(38.67) * 100, 3)
3867.25
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from uavspline.mission.model import Mission, MissionItem, xy_scale

#: Commands ArduPilot stores with a Location (lat/lon int 1e-7 deg, alt int cm):
#: ``AP_Mission::stored_in_location``.
ARDUPILOT_LOCATION_COMMANDS: frozenset[int] = frozenset({
    16,   # NAV_WAYPOINT
    17,   # NAV_LOITER_UNLIM
    18,   # NAV_LOITER_TURNS
    19,   # NAV_LOITER_TIME
    21,   # NAV_LAND
    22,   # NAV_TAKEOFF
    30,   # NAV_CONTINUE_AND_CHANGE_ALT
    31,   # NAV_LOITER_TO_ALT
    82,   # NAV_SPLINE_WAYPOINT
    84,   # NAV_VTOL_TAKEOFF
    85,   # NAV_VTOL_LAND
    92,   # NAV_GUIDED_ENABLE
    94,   # NAV_PAYLOAD_PLACE
    179,  # DO_SET_HOME
    189,  # DO_LAND_START
    191,  # DO_GO_AROUND
    201,  # DO_SET_ROI
})

#: (command, field) pairs ArduPlane stores as a whole number of metres in one byte.
ARDUPILOT_BYTE_FIELDS: frozenset[tuple[int, str]] = frozenset({(16, "param2"), (16, "param3")})

_F100 = np.float32(100.0)


def ardupilot_alt_cm_stored(z_m):
    """The altitude ArduPilot stores for a MISSION_ITEM_INT ``z``, in integer centimetres.

    ``(int32)(float32(z) * 100.0f)``: float32 arithmetic, cut toward zero.
    Array-like in, ndarray out (a Python int for a scalar).
    """
    z32 = np.asarray(z_m, dtype=np.float64).astype(np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        cm = np.trunc(z32 * _F100).astype(np.int64)
    return int(cm) if cm.ndim == 0 else cm


def alt_cm(alt_m):
    """The nearest whole centimetre of ``alt_m`` (half to even), as an integer."""
    cm = np.rint(np.asarray(alt_m, dtype=np.float64) * 100.0).astype(np.int64)
    return int(cm) if cm.ndim == 0 else cm


def _nearest_cm_m(alt_m: float) -> float:
    """``alt_m`` at its nearest whole centimetre, in metres (the decimal the vehicle holds)."""
    return round(alt_m * 100.0) / 100.0


def ardupilot_wire_alt(alt_m: float) -> float:
    """The ``z`` to send so that ArduPilot stores ``alt_m`` rounded to the nearest centimetre.

    ``cm / 100`` itself is not safe: its float32 times 100 can land just below ``cm`` and be cut
    to ``cm - 1`` (about 6 % of centimetre values). A quarter centimetre further from zero
    survives the float32 rounding and the truncation for every centimetre from -2 km to 20 km
    (tested). Non-finite values are returned unchanged (the vehicle refuses them).
    """
    if not math.isfinite(alt_m):
        return alt_m
    cm = round(alt_m * 100.0)
    if cm == 0:
        return 0.0
    return float(np.float32((cm + (0.25 if cm > 0 else -0.25)) / 100.0))


def byte_field(v: float) -> float:
    """ArduPilot's ``MIN(255, (uint16_t)v)``: cut toward zero; a negative value wraps to 255."""
    if not math.isfinite(v):
        return v
    t = math.trunc(v)
    return 255.0 if t < 0 else float(min(255, t))


def item_to_vehicle_precision(it: MissionItem, flavour: str = "generic") -> MissionItem:
    """One item as the vehicle will hold it (see :func:`mission_to_vehicle_precision`)."""
    s = xy_scale(it.frame, it.command)
    changes = {}
    for name in ("lat_deg", "lon_deg"):
        v = getattr(it, name)
        if math.isfinite(v):
            q = round(v * s) / s  # MISSION_ITEM_INT carries x/y as integers for every command
            if q != v:
                changes[name] = q
    stored_alt = (it.command in ARDUPILOT_LOCATION_COMMANDS) if flavour == "ardupilot" else it.is_nav
    if stored_alt and math.isfinite(it.alt_m):
        q = _nearest_cm_m(it.alt_m)
        if q != it.alt_m:
            changes["alt_m"] = q
    if flavour == "ardupilot":
        for cmd, name in ARDUPILOT_BYTE_FIELDS:
            if it.command == cmd:
                v = getattr(it, name)
                q = byte_field(v)
                if q != v and not (v != v and q != q):
                    changes[name] = q
    if not changes:
        return it
    return MissionItem(**{**it.__dict__, **changes})


def mission_to_vehicle_precision(mission: Mission, flavour: str = "generic") -> Mission:
    """``mission`` with every stored field at the precision the vehicle keeps.

    Parameters
    ----------
    mission : Mission
    flavour : {"ardupilot", "px4", "generic"}
        ``"ardupilot"``: lat/lon to 1e-7 degrees (1e-4 m in local frames) for every item, the
        altitude of every command ArduPilot stores with a location
        (:data:`ARDUPILOT_LOCATION_COMMANDS`) to the nearest centimetre (the uploader makes
        ArduPilot keep exactly that centimetre: :func:`ardupilot_wire_alt`), and a
        NAV_WAYPOINT's param2/param3 as the whole metres 0-255 ArduPilot keeps. Fields
        ArduPilot does not store (a NAV_WAYPOINT's param1/param4) are left as they are: the
        comparison ignores them, and the file keeps what the user wrote.
        Any other flavour: lat/lon to 1e-7 degrees and NAV altitudes to the centimetre, which
        every autopilot holds exactly (PX4 keeps float32 metres, MAVSDK the wire's float32).

    Returns
    -------
    Mission
        The same object when nothing changes. Idempotent.

    Examples
    --------
    >>> from uavspline.mission.model import Mission, MissionItem
    >>> m = Mission((MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0),
    ...              MissionItem(seq=1, command=16, frame=3, param2=52.6, lat_deg=-35.000000049,
    ...                          lon_deg=149.1, alt_m=84.20883)), has_home=True)
    >>> q = mission_to_vehicle_precision(m, "ardupilot").items[1]
    >>> q.lat_deg, q.alt_m, q.param2
    (-35.0, 84.21, 52.0)
    """
    items = tuple(item_to_vehicle_precision(it, flavour) for it in mission.items)
    if all(a is b for a, b in zip(items, mission.items)):
        return mission
    return replace(mission, items=items)


def snap_ardupilot_readback(it: MissionItem) -> MissionItem:
    """An item read back from ArduPilot with its location altitude snapped to the centimetre it
    holds (the read-back's float32 of ``cm / 100`` is not the decimal; ``round(z * 100)``
    recovers the stored integer exactly)."""
    if it.command in ARDUPILOT_LOCATION_COMMANDS and math.isfinite(it.alt_m):
        q = _nearest_cm_m(it.alt_m)
        if q != it.alt_m:
            return MissionItem(**{**it.__dict__, "alt_m": q})
    return it
