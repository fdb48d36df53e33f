"""The mission model: items, frames and commands.

A :class:`Mission` is an immutable sequence of :class:`MissionItem` records that keep every
field of a MAVLink ``MISSION_ITEM_INT`` (seq, current, frame, command, param1-7, autocontinue).
Positions are kept in degrees (``lat_deg``, ``lon_deg``) and metres (``alt_m``) in the item's own
frame; conversions to the integer 1e7 form happen at the edges (MAVLink, files).

ArduPilot missions carry the home position as item 0 (``Mission.has_home``); PX4 missions
do not. NAV items whose lat and lon are both 0 mean "the current position" (a takeoff from
where the aircraft stands) and are never treated as a point on the map.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from operator import attrgetter
from typing import Any, Iterable, Mapping

import numpy as np

# MAV_CMD numbers used by the pipeline (common.xml).
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TURNS = 18
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_CONTINUE_AND_CHANGE_ALT = 30
NAV_LOITER_TO_ALT = 31
NAV_SPLINE_WAYPOINT = 82
NAV_VTOL_TAKEOFF = 84
NAV_VTOL_LAND = 85
NAV_DELAY = 93
NAV_LAST = 95  # MAV_CMD_NAV_LAST: every command below it is a navigation command
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_LAND_START = 189

# MAV_FRAME numbers seen in real missions.
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11

#: The int and non-int variants of a frame mean the same altitude reference.
FRAME_ALT_REFERENCE = {0: "amsl", 5: "amsl", 3: "relative", 6: "relative", 10: "terrain", 11: "terrain"}

#: Frames whose x/y are local metres * 1e4 (MISSION_ITEM_INT); every other frame: degrees * 1e7.
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 20, 21})

#: Commands whose x / y (param5 / param6) are not a position: MISSION_ITEM_INT carries them as
#: the plain integer, not as degrees * 1e7. ArduPilot's exceptions when it converts MISSION_ITEM
#: (AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT: DO_DIGICAM_CONFIGURE 202,
#: DO_DIGICAM_CONTROL 203, DO_GIMBAL_MANAGER_PITCHYAW 1000, NAV_ATTITUDE_TIME 42703), and
#: NAV_SCRIPT_TIME 42702, whose arg3 / arg4 it stores as int16 of x / y (a shot command 1 sent
#: as 10000000 is held as 128, a script argument 13 as -23424; ArduPlane SITL, rust-aerobatics).
RAW_XY_COMMANDS = frozenset({202, 203, 1000, 42702, 42703})


def xy_scale(frame: int, command: int) -> float:
    """What MISSION_ITEM_INT's x / y are the item's ``lat_deg`` / ``lon_deg`` times: 1 for a
    command in :data:`RAW_XY_COMMANDS` or an item in MAV_FRAME_MISSION (2: its params are not
    coordinates), 1e4 for a local frame (metres), else 1e7 (degrees)."""
    if int(command) in RAW_XY_COMMANDS or int(frame) == FRAME_MISSION:
        return 1.0
    return 1e4 if int(frame) in LOCAL_FRAMES else 1e7


def is_nav_command(command: int) -> bool:
    """True for MAV_CMD_NAV_* commands (those below MAV_CMD_NAV_LAST)."""
    return int(command) < NAV_LAST


@dataclass(frozen=True)
class MissionItem:
    """One mission item, every field of MISSION_ITEM_INT kept.

    ``lat_deg``/``lon_deg``/``alt_m`` are param5/6/7 (x/y/z). For commands that are not
    positions these hold whatever the item carries there, unchanged.
    """

    seq: int
    command: int
    frame: int = FRAME_GLOBAL_RELATIVE_ALT
    current: int = 0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    autocontinue: int = 1

    def _key(self) -> tuple:
        # NaN marks an unused param in PX4/QGC missions; two items that both carry NaN there
        # are the same item (plain float comparison would make every such round trip unequal).
        return tuple("nan" if isinstance(v, float) and v != v else v
                     for v in (getattr(self, f.name) for f in fields(self)))

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def is_nav(self) -> bool:
        return is_nav_command(self.command)

    @property
    def has_position(self) -> bool:
        """A NAV item with a real horizontal position (lat = lon = 0 means "here")."""
        return self.is_nav and not (self.lat_deg == 0.0 and self.lon_deg == 0.0) and self.frame != FRAME_MISSION

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)


@dataclass(frozen=True)
class Mission:
    """An immutable mission.

    Parameters
    ----------
    items : tuple of MissionItem
        In sequence order; ``items[i].seq == i``.
    has_home : bool
        True when item 0 is the home position (ArduPilot convention).
    meta : mapping
        Format-specific content that has no place in the items but must survive a rewrite
        (comment lines, the geofence and rally sections of a ``.plan``). Not compared.
    """

    items: tuple[MissionItem, ...]
    has_home: bool = True
    meta: Mapping[str, Any] = field(default_factory=dict, compare=False)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self):
        return iter(self.items)

    @property
    def home(self) -> MissionItem | None:
        return self.items[0] if self.has_home and self.items else None

    @classmethod
    def from_items(cls, items: Iterable[MissionItem], has_home: bool = True,
                   meta: Mapping[str, Any] | None = None) -> "Mission":
        """Build a mission, renumbering ``seq`` to 0..n-1 in the given order."""
        items = tuple(it.with_seq(i) for i, it in enumerate(items))
        return cls(items=items, has_home=has_home, meta=dict(meta or {}))


#: (items, {field name: column}) of the last items :func:`item_column` read.
_last_columns: tuple | None = None


def item_column(items: tuple, name: str) -> np.ndarray:
    """Field ``name`` of every item as a read-only float64 array.

    Validation and the run split both read a few fields of every item of a mission; for tens
    of thousands of items reading them once, not per use, matters. The columns of the last
    ``items`` tuple asked for are kept (a tuple of frozen items cannot change; it is held,
    so its identity stays its own); any other sequence is read every time.

    Raises
    ------
    TypeError, ValueError
        A value that is not a number.
    """
    global _last_columns
    if not isinstance(items, tuple):
        return np.fromiter(map(attrgetter(name), items), dtype=np.float64, count=len(items))
    last = _last_columns
    if last is None or last[0] is not items:
        last = (items, {})
        _last_columns = last
    col = last[1].get(name)
    if col is None:
        col = np.fromiter(map(attrgetter(name), items), dtype=np.float64, count=len(items))
        col.setflags(write=False)
        last[1][name] = col
    return col
