"""QGroundControl ``.plan`` files (JSON): the mission part, everything else kept.

Model: as in QGroundControl itself, ``mission.plannedHomePosition`` ``[lat, lon, alt AMSL]``
becomes item 0 (a ``NAV_WAYPOINT`` in frame 0), so a mission read from a ``.plan`` always has
``has_home = True`` and its items are numbered like QGC numbers them (home 0, first item 1).
DO_JUMP's param1 in a ``.plan`` is the ``doJumpId`` of the target; on reading it becomes that
item's seq, and the writer sets every ``doJumpId`` to the item's seq (QGC's own convention). To
upload to PX4, drop item 0 and subtract 1 from each DO_JUMP target, as QGC does.

Kept on rewrite (``Mission.meta["plan"]``): every top-level key (``geoFence``, ``rallyPoints``,
``groundStation``, unknown keys) and every key of ``mission`` other than ``items``
(``cruiseSpeed``, ``hoverSpeed``, ``firmwareType``, ``vehicleType``, ``globalPlanAltitudeMode``,
...) untouched. A SimpleItem (with its own extra keys) and a ComplexItem (survey, corridor scan,
structure scan) are written back as they were as long as the items they produced are unchanged;
otherwise the changed items are written as SimpleItems.

ComplexItems are read through the generated items QGC saves in
``TransectStyleComplexItem.Items``; a ComplexItem without them (e.g. ``fwLandingPattern``) is
refused with a message naming it. ``null`` params read as NaN and NaN writes as ``null``.
A ``.plan`` has no "current" flag: items read with ``current = 0``. Its ``geoFence`` is read
too (:func:`uavspline.mission.fence.fence_from_plan`, checked, errors with their line) into
``Mission.meta["geofence"]``, and written back unchanged.

Altitudes as QGroundControl reads them (``SimpleMissionItem::load``, ``_altitudeChanged``,
``_terrainAltChanged``; the modes are ``QGroundControlQmlGlobal::AltMode``, see
:data:`ALT_MODES`): a SimpleItem that specifies an altitude carries ``AltitudeMode``,
``Altitude`` (what the user typed, in the mode's reference) and ``AMSLAltAboveTerrain``
(terrain height + ``Altitude``, once QGC had terrain data). ``params[6]`` is what QGC uploads and
is used when set. When it is ``null``, it is what QGC would put there: ``AMSLAltAboveTerrain`` in
mode 3 (calculated above terrain, frame 0), ``Altitude`` in every other mode. Mode 3 with neither
is refused (the terrain height is not in the file; QGC itself will not upload such an item).
A ``plannedHomePosition`` altitude of ``null`` (QGC without a terrain height for home) reads as
0 m, the value QGC's ``PlannedHomePositionAltitude`` has then and uploads as item 0; it writes
back as ``null`` while home is unchanged.

Written back in QGC's own form: an item that is unchanged (same fields, wherever it moved)
is written as the JSON object it was read from (``doJumpId`` = its new seq; a DO_JUMP's target
updated), so a QGC plan read and written is the same JSON; a new or changed item is a SimpleItem
as QGC saves one, with ``AltitudeMode``/``Altitude``/``AMSLAltAboveTerrain`` when its command
specifies an altitude (mode from the frame: 0 -> 2 absolute, 3 -> 1 relative, 10 -> 4 terrain
frame; ``AMSLAltAboveTerrain`` ``null``, as QGC has it without terrain data).
"""
from __future__ import annotations

import bisect
import copy
import json
import json.decoder
import json.scanner
import math
import os
from dataclasses import fields, replace
from operator import attrgetter
from typing import Any

from uavspline.errors import MissionFormatError
from uavspline.mission.fence import fence_from_plan
from uavspline.mission.formats._io import atomic_write_text, read_text
from uavspline.mission.home import with_home
from uavspline.mission.model import DO_JUMP, FRAME_GLOBAL, NAV_WAYPOINT, Mission, MissionItem
from uavspline.mission.validate import validate_mission

#: QGroundControl's altitude modes (``QGroundControlQmlGlobal::AltMode``, the ``AltitudeMode`` of
#: a SimpleItem and the plan's ``globalPlanAltitudeMode``).
ALT_MODES = {
    0: "mixed",                      # a plan whose items each have their own mode
    1: "relative",                   # frame 3: Altitude above home
    2: "absolute",                   # frame 0: Altitude AMSL
    3: "calculated above terrain",   # frame 0: params[6] = AMSLAltAboveTerrain = terrain + Altitude
    4: "terrain frame",              # frame 10: Altitude above terrain, the autopilot follows it
    5: "none",                       # a distance unrelated to the ground
}
ALT_MODE_CALC_ABOVE_TERRAIN = 3

#: The mode QGC gives an item by its frame (its constructor from a vehicle's item; the int
#: frames as their plain twins).
MODE_OF_FRAME = {0: 2, 5: 2, 3: 1, 6: 1, 10: 4, 11: 4}

#: Commands whose SimpleItem QGC saves with the altitude keys (``specifiesCoordinate`` or
#: ``specifiesAltitudeOnly`` in its MavCmdInfoCommon.json).
QGC_SPECIFIES_ALTITUDE = frozenset({16, 17, 18, 19, 21, 22, 31, 81, 82, 84, 85, 179, 189, 195, 201,
                                    30, 113})

_ALT_KEYS = ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")


class _Obj(dict):
    """A JSON object that remembers the 1-based line it starts on."""

    line: int | None = None


def loads_with_lines(text: str) -> Any:
    """``json.loads`` whose objects are dicts with a ``.line`` attribute (1-based)."""
    newlines = [i for i, c in enumerate(text) if c == "\n"]

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):
        s, end = s_and_end
        obj, new_end = json.decoder.JSONObject(s_and_end, strict, scan_once, object_hook,
                                               object_pairs_hook, memo)
        if isinstance(obj, _Obj):
            obj.line = bisect.bisect_left(newlines, end - 1) + 1
        return obj, new_end

    dec = json.JSONDecoder(object_pairs_hook=_Obj)
    dec.parse_object = parse_object
    dec.scan_once = json.scanner.py_make_scanner(dec)
    return dec.decode(text)


def _line(obj: Any, default: int | None) -> int | None:
    return getattr(obj, "line", None) or default


def _num(v: Any, what: str, path, line) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionFormatError(f"{what} is not a number: {v!r}", path=path, line=line)
    return float(v)


def _int(v: Any, what: str, path, line) -> int:
    f = _num(v, what, path, line)
    if not (math.isfinite(f) and f.is_integer()):
        raise MissionFormatError(f"{what} is not an integer: {v!r}", path=path, line=line)
    return int(f)


def _simple_item(obj: Any, where: str, path, default_line) -> tuple[MissionItem, int | None, float | None]:
    """(item with seq 0, its doJumpId or None, DO_JUMP target doJumpId or None)."""
    line = _line(obj, default_line)
    if not isinstance(obj, dict):
        raise MissionFormatError(f"{where} is not a JSON object", path=path, line=line)
    command = _int(obj.get("command"), f"{where}: command", path, line)
    frame = _int(obj.get("frame"), f"{where}: frame", path, line)
    params = obj.get("params")
    if not isinstance(params, list):
        raise MissionFormatError(f"{where}: params is missing or not a list", path=path, line=line)
    if len(params) == 4 and isinstance(obj.get("coordinate"), list):  # version 1 items
        coord = obj["coordinate"]
        if len(coord) != 3:
            raise MissionFormatError(f"{where}: coordinate has {len(coord)} values, expected 3",
                                     path=path, line=line)
        params = list(params) + list(coord)
    if len(params) != 7:
        raise MissionFormatError(f"{where}: params has {len(params)} values, expected 7", path=path, line=line)
    p = [_num(v, f"{where}: params[{k}]", path, line) for k, v in enumerate(params)]
    auto = obj.get("autoContinue", True)
    if not isinstance(auto, (bool, int)):
        raise MissionFormatError(f"{where}: autoContinue is not a boolean: {auto!r}", path=path, line=line)
    jump_id = obj.get("doJumpId")
    jump_id = None if jump_id is None else _int(jump_id, f"{where}: doJumpId", path, line)
    alt_m = p[6] if math.isfinite(p[6]) else _qgc_param7(obj, p[6], where, path, line)
    item = MissionItem(seq=0, command=command, frame=frame, current=0,
                       param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                       lat_deg=p[4], lon_deg=p[5], alt_m=alt_m, autocontinue=int(bool(auto)))
    return item, jump_id, (p[0] if command == DO_JUMP else None)


def _qgc_param7(obj: dict, param7: float, where: str, path, line) -> float:
    """The altitude QGC flies for a SimpleItem whose ``params[6]`` is null (see module doc)."""
    if not any(key in obj for key in _ALT_KEYS):
        return param7
    mode_v = obj.get("AltitudeMode")
    mode = None if mode_v is None else _int(mode_v, f"{where}: AltitudeMode", path, line)
    if mode is not None and mode not in ALT_MODES:
        raise MissionFormatError(f"{where}: AltitudeMode {mode} is not one of QGroundControl's "
                                 f"(0-{max(ALT_MODES)})", path=path, line=line)
    altitude = _num(obj.get("Altitude"), f"{where}: Altitude", path, line)
    amsl = _num(obj.get("AMSLAltAboveTerrain"), f"{where}: AMSLAltAboveTerrain", path, line)
    if mode == ALT_MODE_CALC_ABOVE_TERRAIN:
        if math.isfinite(amsl):
            return amsl
        raise MissionFormatError(
            f"{where}: AltitudeMode 3 (calculated above terrain) with params[6] and AMSLAltAboveTerrain "
            f"null: the terrain height under it, which QGroundControl adds to Altitude ({altitude:g} m), "
            "is not in the plan; open it in QGroundControl with terrain data and save it again",
            path=path, line=line)
    return altitude


def parse_plan(text: str, path: str | None = None) -> Mission:
    """Parse a QGroundControl ``.plan`` into a validated :class:`Mission` (see module doc).

    Raises
    ------
    MissionFormatError
        With the path and the 1-based line of the offending JSON object.
    """
    path = None if path is None else str(path)
    if text.strip() == "":
        raise MissionFormatError("empty file (expected a QGroundControl plan, JSON)", path=path, line=1)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFormatError(f"not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    try:
        return _from_doc(doc, path)
    except MissionFormatError:
        # Parse again, slowly, keeping each object's line, to say where the problem is.
        return _from_doc(loads_with_lines(text), path)


def _from_doc(doc: Any, path: str | None) -> Mission:
    if not isinstance(doc, dict):
        raise MissionFormatError("not a QGroundControl plan (top level is not an object)", path=path, line=1)
    if doc.get("fileType") != "Plan":
        raise MissionFormatError(f"wrong fileType {doc.get('fileType')!r}, expected 'Plan'",
                                 path=path, line=_line(doc, 1))
    mission_obj = doc.get("mission")
    if not isinstance(mission_obj, dict):
        raise MissionFormatError("no 'mission' object in the plan", path=path, line=_line(doc, 1))
    mline = _line(mission_obj, 1)
    home = mission_obj.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise MissionFormatError("mission.plannedHomePosition is missing or not [lat, lon, alt]",
                                 path=path, line=mline)
    hlat, hlon, halt = (_num(v, "mission.plannedHomePosition", path, mline) for v in home)
    for name, v in (("latitude", hlat), ("longitude", hlon)):
        if not math.isfinite(v):
            raise MissionFormatError(f"mission.plannedHomePosition: {name} is null", path=path, line=mline)
    home_alt_null = not math.isfinite(halt)
    if home_alt_null:
        halt = 0.0  # QGC's PlannedHomePositionAltitude without a terrain height (see module doc)
    raw_items = mission_obj.get("items")
    if not isinstance(raw_items, list):
        raise MissionFormatError("mission.items is missing or not a list", path=path, line=mline)

    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL,
                         lat_deg=hlat, lon_deg=hlon, alt_m=halt)]
    lines: list[int | None] = [mline]
    jump_ids: list[int | None] = [0]
    jump_targets: list[tuple[int, float]] = []  # (index in items, target doJumpId)
    simple_json: dict[int, dict] = {}  # seq -> the SimpleItem's JSON as read
    complex_items: list[dict] = []
    for k, obj in enumerate(raw_items):
        where = f"mission.items[{k}]"
        line = _line(obj, mline)
        kind = obj.get("type") if isinstance(obj, dict) else None
        if kind == "SimpleItem":
            item, jid, target = _simple_item(obj, where, path, mline)
            simple_json[len(items)] = obj
            if target is not None:
                jump_targets.append((len(items), target))
            items.append(item)
            lines.append(line)
            jump_ids.append(jid)
        elif kind == "ComplexItem":
            name = obj.get("complexItemType", "?")
            transect = obj.get("TransectStyleComplexItem")
            generated = transect.get("Items") if isinstance(transect, dict) else None
            if not isinstance(generated, list) or not generated:
                raise MissionFormatError(
                    f"{where}: ComplexItem {name!r} has no generated items (only survey-style items saved "
                    "with TransectStyleComplexItem.Items can be read); convert it to plain waypoints in "
                    "QGroundControl first", path=path, line=line)
            start = len(items)
            for j, sub in enumerate(generated):
                swhere = f"{where} ({name}) Items[{j}]"
                if not isinstance(sub, dict) or sub.get("type", "SimpleItem") != "SimpleItem":
                    raise MissionFormatError(f"{swhere} is not a SimpleItem", path=path, line=_line(sub, line))
                item, jid, target = _simple_item(sub, swhere, path, line)
                if target is not None:
                    jump_targets.append((len(items), target))
                items.append(item)
                lines.append(_line(sub, line))
                jump_ids.append(jid)
            complex_items.append({"start": start, "count": len(items) - start, "json": _plain(obj)})
        else:
            raise MissionFormatError(f"{where}: unknown item type {kind!r} (expected SimpleItem or ComplexItem)",
                                     path=path, line=line)
    items = [it.with_seq(i) for i, it in enumerate(items)]

    # DO_JUMP param1 names a doJumpId; turn it into a seq. Without doJumpIds, QGC numbering
    # (home 0, first item 1) is the seq itself.
    id_to_seq: dict[int, int] = {}
    for seq, jid in enumerate(jump_ids):
        if jid is None or seq == 0:
            continue
        if jid in id_to_seq:
            raise MissionFormatError(f"item {seq}: duplicate doJumpId {jid} (also item {id_to_seq[jid]})",
                                     path=path, line=lines[seq])
        id_to_seq[jid] = seq
    for idx, target in jump_targets:
        if math.isfinite(target) and float(target).is_integer() and int(target) in id_to_seq:
            items[idx] = replace(items[idx], param1=float(id_to_seq[int(target)]))
        elif id_to_seq or not (math.isfinite(target) and float(target).is_integer()):
            shown = int(target) if math.isfinite(target) and float(target).is_integer() else target
            raise MissionFormatError(f"item {idx}: DO_JUMP to missing item (doJumpId {shown})",
                                     path=path, line=lines[idx])

    # What is written back unchanged as long as the items it belongs to are unchanged.
    for c in complex_items:
        c["items"] = tuple(items[c["start"]:c["start"] + c.pop("count")])
    # By seq (the same place) first, then by content (an item that moved when others were inserted).
    # (json.loads made these objects; they are never changed, the writer copies what it edits)
    by_seq = {seq: (_content_key(items[seq]), obj) for seq, obj in simple_json.items()}
    originals: dict[tuple, dict] = {}
    for key, obj in by_seq.values():
        originals.setdefault(key, obj)
    geofence = None
    if doc.get("geoFence") is not None:
        geofence = fence_from_plan(doc["geoFence"], path, _line, mline)
    top = _plain({key: v for key, v in doc.items() if key != "mission"})
    mission_rest = _plain({key: v for key, v in mission_obj.items() if key != "items"})
    meta = {"format": "plan", "geofence": geofence,
            "plan": {"top": top, "mission": mission_rest, "complex": complex_items,
                     "by_seq": by_seq, "originals": originals,
                     "home_alt_null": (items[0] if home_alt_null else None)}}
    mission = Mission(items=tuple(items), has_home=True, meta=meta)
    return validate_mission(mission, path=path, lines=lines)


_CONTENT_FIELDS = attrgetter(*(f.name for f in fields(MissionItem) if f.name != "seq"))


def _content_key(it: MissionItem) -> tuple:
    """Every field but seq, NaN made comparable (as :class:`MissionItem` compares)."""
    return tuple("nan" if v != v else v for v in _CONTENT_FIELDS(it))


def _plain(v: Any) -> Any:
    """Deep copy of JSON data with plain dicts (drops the line bookkeeping)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def read_plan(path: str | os.PathLike) -> Mission:
    """Read a QGroundControl ``.plan`` file. See :func:`parse_plan`."""
    return parse_plan(read_text(path), path=str(path))


def _json_num(x: float) -> Any:
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        raise MissionFormatError(f"value {x} cannot be written to a .plan (JSON has no infinity)")
    return int(x) if x.is_integer() and abs(x) < 2 ** 53 else x


def _simple_json(it: MissionItem, original: dict | None = None) -> dict:
    """The SimpleItem of ``it`` as QGC saves it; ``original`` is the JSON it was read from when
    ``it`` is unchanged (written as it was, renumbered)."""
    if original is not None:
        obj = dict(original)  # shallow: only the copy's own keys are set below
        obj["doJumpId"] = int(it.seq)
        if it.command == DO_JUMP:
            # the target's seq, which is its doJumpId
            obj["params"] = [_json_num(it.param1)] + list(original["params"][1:])
        return obj
    params = [it.param1, it.param2, it.param3, it.param4, it.lat_deg, it.lon_deg, it.alt_m]
    obj: dict[str, Any] = {"autoContinue": bool(it.autocontinue), "command": int(it.command),
                           "doJumpId": int(it.seq), "frame": int(it.frame),
                           "params": [_json_num(p) for p in params], "type": "SimpleItem"}
    mode = MODE_OF_FRAME.get(int(it.frame))
    if it.command in QGC_SPECIFIES_ALTITUDE and mode is not None:
        # SimpleMissionItem::save; without terrain data QGC has no AMSLAltAboveTerrain (NaN)
        obj.update({"AltitudeMode": mode, "Altitude": _json_num(it.alt_m), "AMSLAltAboveTerrain": None})
    return dict(sorted(obj.items()))  # QGC writes keys sorted


def _default_plan(mission: Mission) -> tuple[dict, dict]:
    top = {"fileType": "Plan",
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "groundStation": "uavspline",
           "rallyPoints": {"points": [], "version": 2},
           "version": 1}
    rest = {"cruiseSpeed": 15, "firmwareType": 3 if mission.has_home else 12, "hoverSpeed": 5,
            "vehicleType": 1, "version": 2}
    return top, rest


def format_plan(mission: Mission) -> str:
    """The ``.plan`` JSON text of ``mission`` (validated first). See the module doc."""
    validate_mission(mission, allow_empty=True)
    info = (mission.meta or {}).get("plan") or {}
    if not mission.has_home:
        # plannedHomePosition is required; use the first positioned item, altitude unknown (0).
        mission = with_home(mission)
    top, rest = (copy.deepcopy(info["top"]), copy.deepcopy(info["mission"])) if info else _default_plan(mission)
    items = mission.items
    home = items[0]
    complex_at = {c["start"]: c for c in info.get("complex", ())}
    by_seq, originals = info.get("by_seq", {}), info.get("originals", {})
    out_items: list[dict] = []
    i = 1
    while i < len(items):
        c = complex_at.get(i)
        if c is not None and tuple(items[i:i + len(c["items"])]) == c["items"]:
            out_items.append(copy.deepcopy(c["json"]))
            i += len(c["items"])
            continue
        same, key = by_seq.get(i), _content_key(items[i]) if originals else None
        original = same[1] if same is not None and same[0] == key else originals.get(key)
        out_items.append(_simple_json(items[i], original))
        i += 1
    rest["items"] = out_items
    home_alt = math.nan if info.get("home_alt_null") == home else home.alt_m
    rest["plannedHomePosition"] = [_json_num(home.lat_deg), _json_num(home.lon_deg), _json_num(home_alt)]
    top["mission"] = dict(sorted(rest.items()))
    top = dict(sorted(top.items()))
    return json.dumps(top, indent=4, allow_nan=False) + "\n"


def write_plan(mission: Mission, path: str | os.PathLike) -> None:
    """Write ``mission`` as a QGroundControl ``.plan``, atomically (temp file + ``os.replace``)."""
    try:
        text = format_plan(mission)
    except MissionFormatError as exc:
        raise MissionFormatError(f"refusing to write an invalid mission: {exc.message}", path=str(path)) from None
    atomic_write_text(path, text)


# The names uavspline.mission.formats dispatches to.
read = read_plan
write = write_plan
