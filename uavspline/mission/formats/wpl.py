"""QGC WPL 110 (``.waypoints``, ``.txt``): the plain-text mission format of Mission Planner,
MAVProxy and QGroundControl.

Layout: a header line ``QGC WPL 110``, then one line per item with 12 fields,
``seq current frame command param1 param2 param3 param4 x(lat) y(lon) z(alt) autocontinue``.

Reading accepts tabs or spaces between fields, CRLF line ends, a UTF-8 BOM, blank lines, and
comment lines starting with ``#`` (MAVProxy writes and skips these). Comments are kept in
``Mission.meta["comments"]`` as ``(item_index, text)`` pairs: the comment stood just before item
``item_index`` (``len(items)`` for comments after the last item); the writer puts them back before
that same item, even when the mission was renumbered or smoothed in between (see
:func:`place_comments`).

Writing uses tabs, ``\\n`` line ends, latitude/longitude with at least 8 decimals and every
other value with at least 6, each with as many more digits as needed to read back the exact
same float64 (the common ``%f`` rounds positions to 1e-6 degrees, up to 5 cm).

Home rule: a WPL file is ArduPilot-style (``Mission.has_home = True``, item 0 is home) when
its item 0 is a ``NAV_WAYPOINT`` (16) in an absolute-altitude frame (0 GLOBAL or 5 GLOBAL_INT),
which is how Mission Planner, MAVProxy and QGroundControl write home. Otherwise it is
PX4-style: no home, item 0 is a real mission item.
"""
from __future__ import annotations

import os
import re
from typing import Any

import numpy as np

from uavspline.errors import MissionFormatError
from uavspline.mission.formats._io import atomic_write_text, read_text
from uavspline.mission.home import with_home
from uavspline.mission.model import NAV_WAYPOINT, Mission, MissionItem
from uavspline.mission.validate import validate_mission

HEADER = "QGC WPL 110"
N_FIELDS = 12
_FIELD_NAMES = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
                "latitude (x)", "longitude (y)", "altitude (z)", "autocontinue")
_INT_FIELDS = (0, 1, 2, 3, 11)
# Python's float() also takes "1_000" and other spellings no ground station writes.
_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE)
HOME_FRAMES = (0, 5)


def is_home_like(item: MissionItem) -> bool:
    """True when ``item`` looks like the home item ground stations write at seq 0."""
    return item.command == NAV_WAYPOINT and item.frame in HOME_FRAMES


def _parse_number(tok: str, col: int, path, line: int) -> float:
    if not _NUMBER.fullmatch(tok):
        raise MissionFormatError(f"{_FIELD_NAMES[col]} (column {col + 1}) is not a number: {tok!r}",
                                 path=path, line=line)
    return float(tok)


def _parse_int(tok: str, col: int, path, line: int) -> int:
    v = _parse_number(tok, col, path, line)
    if not (np.isfinite(v) and v.is_integer()):
        raise MissionFormatError(f"{_FIELD_NAMES[col]} (column {col + 1}) is not an integer: {tok!r}",
                                 path=path, line=line)
    return int(v)


def parse_wpl(text: str, path: str | None = None) -> Mission:
    """Parse QGC WPL 110 text into a validated :class:`Mission`.

    Parameters
    ----------
    text : str
        The whole file.
    path : str, optional
        Where it came from, for error messages.

    Raises
    ------
    MissionFormatError
        With the path and the 1-based line number.
    """
    path = None if path is None else str(path)
    rows = text.split("\n")
    if text.strip() == "":
        raise MissionFormatError("empty file (expected the header 'QGC WPL 110')", path=path, line=1)
    header = rows[0].strip()
    if header != HEADER:
        if re.fullmatch(r"QGC WPL (PB )?\d+", header):
            raise MissionFormatError(f"unsupported version {header!r} (only 'QGC WPL 110' is read)",
                                     path=path, line=1)
        raise MissionFormatError(f"wrong header {header[:40]!r}, expected 'QGC WPL 110'", path=path, line=1)
    items: list[MissionItem] = []
    lines: list[int] = []
    comments: list[tuple[int, str]] = []
    for lineno, raw in enumerate(rows[1:], start=2):
        row = raw.rstrip("\r")
        stripped = row.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            comments.append((len(items), stripped[1:].strip()))
            continue
        toks = stripped.split()
        if len(toks) != N_FIELDS:
            raise MissionFormatError(f"wrong column count {len(toks)}, expected {N_FIELDS}",
                                     path=path, line=lineno)
        vals: list[Any] = []
        for col, tok in enumerate(toks):
            if col in _INT_FIELDS:
                vals.append(_parse_int(tok, col, path, lineno))
            else:
                vals.append(_parse_number(tok, col, path, lineno))
        seq, current, frame, command, p1, p2, p3, p4, x, y, z, autocontinue = vals
        items.append(MissionItem(seq=seq, command=command, frame=frame, current=current,
                                 param1=p1, param2=p2, param3=p3, param4=p4,
                                 lat_deg=x, lon_deg=y, alt_m=z, autocontinue=autocontinue))
        lines.append(lineno)
    # A header without items is an empty mission (what a vehicle with no mission backs up to).
    has_home = bool(items) and is_home_like(items[0])
    meta: dict[str, Any] = {"format": "wpl"}
    if comments:
        meta["comments"] = comments
        meta["comment_items"] = [items[i] if i < len(items) else None for i, _ in comments]
    mission = Mission(items=tuple(items), has_home=has_home, meta=meta)
    return validate_mission(mission, path=path, lines=lines, allow_empty=True)


def read_wpl(path: str | os.PathLike) -> Mission:
    """Read a QGC WPL 110 file. See :func:`parse_wpl`."""
    return parse_wpl(read_text(path), path=str(path))


def format_number(x: float, min_digits: int) -> str:
    """Positional decimal with at least ``min_digits`` decimals that reads back exactly."""
    x = float(x)
    if not np.isfinite(x):
        return "nan" if x != x else ("inf" if x > 0 else "-inf")
    if x == 0.0:
        x = 0.0  # no "-0.00000000"
    r = repr(x)  # the shortest text that reads back as x
    if "e" not in r:
        decimals = len(r) - r.index(".") - 1
        return r + "0" * (min_digits - decimals) if decimals < min_digits else r
    return np.format_float_positional(x, unique=True, trim="k", min_digits=min_digits)


def format_item(it: MissionItem) -> str:
    """One tab-separated WPL line (no line end)."""
    fields = [str(int(it.seq)), str(int(it.current)), str(int(it.frame)), str(int(it.command))]
    fields += [format_number(p, 6) for p in (it.param1, it.param2, it.param3, it.param4)]
    fields += [format_number(it.lat_deg, 8), format_number(it.lon_deg, 8), format_number(it.alt_m, 6)]
    fields.append(str(int(it.autocontinue)))
    return "\t".join(fields)


def _same_item(a: MissionItem, b: MissionItem) -> bool:
    return a.with_seq(0) == b.with_seq(0)


def place_comments(mission: Mission) -> dict[int, list[str]]:
    """Where each kept comment goes: ``{index of the item it precedes: [text, ...]}``.

    A comment stays before the item it preceded when read (``meta["comment_items"]``), found by
    content ignoring seq, so comments follow their items through renumbering and smoothing; a
    comment whose item is gone goes where the comment before it went (order is kept), and one
    without a recorded item goes at its recorded index.
    """
    meta = mission.meta or {}
    comments = list(meta.get("comments", ()))
    anchors = list(meta.get("comment_items", ()))
    items = mission.items
    n = len(items)
    placed: dict[int, list[str]] = {}
    pos = 0  # comments stay in order: never place one before the previous one
    for k, (idx, text) in enumerate(comments):
        # a comment is one line: a newline inside would become a malformed item line
        one_line = " ".join(str(text).splitlines())
        idx = min(max(int(idx), 0), n)
        anchor = anchors[k] if k < len(anchors) else "unknown"
        if anchor == "unknown":
            where = max(idx, pos)
        elif anchor is None:  # comment after the last item
            where = n
        elif idx < n and idx >= pos and items[idx] == anchor:
            where = idx
        else:
            where = next((j for j in range(pos, n) if _same_item(items[j], anchor)), pos)
        placed.setdefault(where, []).append(one_line)
        pos = where
    return placed


def format_wpl(mission: Mission, comments: bool = True) -> str:
    """The QGC WPL 110 text of ``mission`` (validated first), comments back in their places.

    QGroundControl refuses files with comment lines (MAVProxy and pymavlink skip them); pass
    ``comments=False`` to leave them out.
    """
    validate_mission(mission, allow_empty=True)
    if mission.items and not mission.has_home and is_home_like(mission.items[0]):
        # Written as is, item 0 would read back as home (and ArduPilot would overwrite it):
        # put a home in front as QGroundControl does, so the items keep their meaning.
        mission = with_home(mission)
    placed = place_comments(mission) if comments else {}
    out = [HEADER]
    for i, it in enumerate(mission.items):
        out += [f"# {c}" if c else "#" for c in placed.get(i, ())]
        out.append(format_item(it))
    out += [f"# {c}" if c else "#" for c in placed.get(len(mission.items), ())]
    return "\n".join(out) + "\n"


def write_wpl(mission: Mission, path: str | os.PathLike, comments: bool = True) -> None:
    """Write ``mission`` as QGC WPL 110, atomically (temp file + ``os.replace``).

    A PX4-style mission (``has_home=False``) is written as it is, without inventing a home,
    unless its item 0 would read back as home (a NAV_WAYPOINT in frame 0 or 5): then a home is
    put in front (see :func:`uavspline.mission.home.with_home`) and DO_JUMP targets shift by one.
    ``comments=False`` leaves out the comment lines kept in ``mission.meta["comments"]``.
    """
    try:
        text = format_wpl(mission, comments=comments)
    except MissionFormatError as exc:
        raise MissionFormatError(f"refusing to write an invalid mission: {exc.message}", path=str(path)) from None
    atomic_write_text(path, text)


# The names uavspline.mission.formats dispatches to.
read = read_wpl
write = write_wpl
