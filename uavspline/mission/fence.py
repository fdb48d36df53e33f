"""Geofences: read from a QGroundControl ``.plan`` or from the vehicle, and the path checked inside.

A :class:`Geofence` is a list of zones: polygons and circles, each an inclusion zone (the
aircraft must stay inside) or an exclusion zone (it must stay out). Two sources:

* a ``.plan``'s ``geoFence`` (QGC's ``GeoFenceController``, version 2; version 1 or none is
  ignored, as QGC ignores it, another version refused): ``polygons``, each
  ``{"inclusion": bool, "polygon": [[lat, lon], ...]}``, and ``circles``, each
  ``{"inclusion": bool, "circle": {"center": [lat, lon], "radius": m}}``;
* the vehicle's fence, downloaded over the mission protocol with mission_type FENCE
  (:func:`uavspline.mavlink.transfer.download_mission`): MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
  (5001) / _EXCLUSION (5002), one item per vertex, param1 = the polygon's vertex count;
  MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (5003) / _EXCLUSION (5004), param1 = radius (m);
  MAV_CMD_NAV_FENCE_RETURN_POINT (5000) is not a zone and is skipped.

Zones are numbered per kind in the order of their source ("inclusion polygon 0", "exclusion
circle 1"), as QGC lists them; a vehicle zone also names its fence item seqs.

:func:`check_route` tests polylines in a mission's local east/north frame exactly (every
segment against every zone: endpoints inside/outside, edge crossings, distance to a circle's
centre); :func:`path_violation` applies it to a smoothed mission: the dense route the vehicle
flies (home first when it takes off, DO_JUMP legs, loiter circles) and the continuous curve
of every run, sampled at most :data:`CURVE_STEP_M` apart. A polygon is a flat polygon in that
frame (under 100 km from the origin the projection's scale error is below 4e-5, well under a
metre): ArduPilot too tests its fence in a flat local approximation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from uavspline.errors import InfeasibleError, MissionFormatError

FENCE_RETURN_POINT = 5000
FENCE_POLYGON_INCLUSION = 5001
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
FENCE_COMMANDS = frozenset({FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                            FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION})

#: Longest chord between two points of a smoothed curve that is checked against the fence (m).
CURVE_STEP_M = 10.0

#: Loiter commands and the param holding their radius (0: the vehicle's WP_LOITER_RAD).
LOITER_RADIUS_PARAM = {17: "param3", 18: "param3", 19: "param3", 31: "param2"}
#: ArduPlane's WP_LOITER_RAD default (m), for a loiter item with radius 0.
DEFAULT_LOITER_RADIUS_M = 60.0


class GeofenceError(InfeasibleError):
    """The smoothed path leaves an inclusion zone or enters an exclusion zone of the geofence.

    Parameters
    ----------
    message : str
        One line: the waypoint nearest the violation, the zone, by how much.
    seq : int or None
        The drawn waypoint nearest the violation.
    zone : FenceZone or None
        The zone violated.
    """

    exit_code = 9

    def __init__(self, message: str, seq: int | None = None, zone: "FenceZone | None" = None):
        super().__init__(message, seq=seq)
        self.zone = zone


@dataclass(frozen=True)
class FenceZone:
    """One fence zone.

    Attributes
    ----------
    kind : {"polygon", "circle"}
    index : int
        Its number among the fence's zones of the same kind (0-based).
    inclusion : bool
        True: the aircraft must stay inside; False: it must stay outside.
    lat_deg, lon_deg : tuple of float
        A polygon's vertices in order (not closed), or a circle's centre (one value each).
    radius_m : float
        A circle's radius (0 for a polygon).
    items : tuple of int
        The vehicle fence item seqs that made it (empty for a ``.plan`` zone).
    """

    kind: str
    index: int
    inclusion: bool
    lat_deg: tuple
    lon_deg: tuple
    radius_m: float = 0.0
    items: tuple = ()

    @property
    def name(self) -> str:
        where = ""
        if self.items:
            a, b = self.items[0], self.items[-1]
            where = f" (fence item {a})" if a == b else f" (fence items {a}-{b})"
        return f"{'inclusion' if self.inclusion else 'exclusion'} {self.kind} {self.index}{where}"


@dataclass(frozen=True)
class Geofence:
    """The zones of a fence and where they came from (``source``, for messages)."""

    zones: tuple
    source: str = ""

    def __len__(self) -> int:
        return len(self.zones)

    def __bool__(self) -> bool:
        return bool(self.zones)


# --- reading ---------------------------------------------------------------------------------

def _number(v: Any, what: str, path, line) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise MissionFormatError(f"{what} is not a number: {v!r}", path=path, line=line)
    return float(v)


def _lat_lon(pair: Any, what: str, path, line) -> tuple[float, float]:
    if not isinstance(pair, list) or len(pair) < 2:
        raise MissionFormatError(f"{what} is not [lat, lon]: {pair!r}", path=path, line=line)
    lat = _number(pair[0], f"{what} latitude", path, line)
    lon = _number(pair[1], f"{what} longitude", path, line)
    if not -90.0 <= lat <= 90.0:
        raise MissionFormatError(f"{what}: latitude {lat!r} out of range [-90, 90]", path=path, line=line)
    if not -180.0 <= lon <= 180.0:
        raise MissionFormatError(f"{what}: longitude {lon!r} out of range [-180, 180]", path=path, line=line)
    return lat, lon


def fence_from_plan(geo: Any, path: str | None = None,
                    line_of: Callable[[Any, int | None], int | None] = lambda obj, default: default,
                    default_line: int | None = None) -> Geofence:
    """The zones of a ``.plan``'s ``geoFence`` object (QGC's version 2 layout, see module doc).

    Parameters
    ----------
    geo : dict
        The ``geoFence`` JSON object.
    path : str, optional
        The plan file, named in errors.
    line_of : callable(obj, default) -> int or None
        The 1-based line of a JSON object (the plan reader's line bookkeeping).

    Raises
    ------
    MissionFormatError
        A polygon with fewer than 3 vertices, a circle without a positive radius, a missing or
        non-boolean ``inclusion``, coordinates that are not numbers or out of range.
    """
    line = line_of(geo, default_line)
    if not isinstance(geo, dict):
        raise MissionFormatError("geoFence is not a JSON object", path=path, line=line)
    zones = []
    version = geo.get("version")
    if version is None or version == 1:
        # GeoFenceController::loadFromJson: "We just ignore old version 1 or prior data"; QGC
        # uploads no fence from such a plan, so the vehicle flies without one
        return Geofence((), source=f"the geofence in {path}" if path else "the plan's geofence")
    if version != 2:
        raise MissionFormatError(f"geoFence version {version!r} is not 2, the version QGroundControl reads",
                                 path=path, line=line)
    for key in ("polygons", "circles"):
        entries = geo.get(key, [])
        if not isinstance(entries, list):
            raise MissionFormatError(f"geoFence.{key} is not a list", path=path, line=line)
        for k, obj in enumerate(entries):
            where = f"geoFence.{key}[{k}]"
            oline = line_of(obj, line)
            if not isinstance(obj, dict):
                raise MissionFormatError(f"{where} is not a JSON object", path=path, line=oline)
            inclusion = obj.get("inclusion")
            if not isinstance(inclusion, bool):
                raise MissionFormatError(f"{where}: inclusion is not true/false: {inclusion!r}",
                                         path=path, line=oline)
            if key == "polygons":
                vertices = obj.get("polygon")
                if not isinstance(vertices, list) or len(vertices) < 3:
                    n = len(vertices) if isinstance(vertices, list) else 0
                    raise MissionFormatError(f"{where}: a fence polygon needs at least 3 vertices, has {n}",
                                             path=path, line=oline)
                ll = [_lat_lon(v, f"{where} vertex {j}", path, oline) for j, v in enumerate(vertices)]
                zones.append(FenceZone("polygon", k, inclusion, tuple(p[0] for p in ll), tuple(p[1] for p in ll)))
            else:
                circle = obj.get("circle")
                if not isinstance(circle, dict):
                    raise MissionFormatError(f"{where}: no 'circle' object", path=path, line=oline)
                lat, lon = _lat_lon(circle.get("center"), f"{where} center", path, line_of(circle, oline))
                r = _number(circle.get("radius"), f"{where} radius", path, line_of(circle, oline))
                if r <= 0:
                    raise MissionFormatError(f"{where}: radius {r:g} m is not positive", path=path,
                                             line=line_of(circle, oline))
                zones.append(FenceZone("circle", k, inclusion, (lat,), (lon,), r))
    return Geofence(tuple(zones), source=f"the geofence in {path}" if path else "the plan's geofence")


def fence_from_items(items, source: str = "the vehicle's fence") -> Geofence:
    """The zones of fence mission items (MAV_CMD_NAV_FENCE_*, see module doc).

    Raises
    ------
    MissionFormatError
        An item that is not a fence command, a polygon whose vertex items disagree on its
        vertex count or are fewer than it, a polygon of fewer than 3 vertices, a circle without
        a positive radius, or a position out of range.
    """
    zones = []
    counts = {"polygon": 0, "circle": 0}
    items = list(items)
    i = 0
    while i < len(items):
        it = items[i]
        cmd = int(it.command)
        if cmd not in FENCE_COMMANDS:
            raise MissionFormatError(f"fence item {it.seq}: command {cmd} is not a fence item (5000-5004)")
        if cmd == FENCE_RETURN_POINT:
            i += 1
            continue
        if cmd in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            r = float(it.param1)
            if not (math.isfinite(r) and r > 0):
                raise MissionFormatError(f"fence item {it.seq}: circle radius (param1) {r!r} is not positive")
            _check_item_position(it)
            zones.append(FenceZone("circle", counts["circle"], cmd == FENCE_CIRCLE_INCLUSION,
                                   (float(it.lat_deg),), (float(it.lon_deg),), r, (int(it.seq),)))
            counts["circle"] += 1
            i += 1
            continue
        n = float(it.param1)
        if not (math.isfinite(n) and n.is_integer() and n >= 3):
            raise MissionFormatError(f"fence item {it.seq}: polygon vertex count (param1) {n!r} is not a "
                                     "whole number >= 3")
        n = int(n)
        group = items[i:i + n]
        if len(group) < n or any(int(g.command) != cmd or float(g.param1) != n for g in group):
            raise MissionFormatError(f"fence items {it.seq}-{items[min(i + n, len(items)) - 1].seq}: polygon of "
                                     f"{n} vertices (param1) without {n} consecutive vertex items of command {cmd}")
        for g in group:
            _check_item_position(g)
        zones.append(FenceZone("polygon", counts["polygon"], cmd == FENCE_POLYGON_INCLUSION,
                               tuple(float(g.lat_deg) for g in group), tuple(float(g.lon_deg) for g in group),
                               0.0, tuple(int(g.seq) for g in group)))
        counts["polygon"] += 1
        i += n
    return Geofence(tuple(zones), source=source)


def _check_item_position(it) -> None:
    lat, lon = float(it.lat_deg), float(it.lon_deg)
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0 and math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise MissionFormatError(f"fence item {it.seq}: position {lat!r}, {lon!r} out of range")


def fence_of_mission(mission) -> Geofence | None:
    """The geofence a mission read from a ``.plan`` carries (None when it has none)."""
    fence = (mission.meta or {}).get("geofence")
    return fence if fence else None


# --- geometry in the local frame --------------------------------------------------------------

@dataclass(frozen=True)
class _LocalZone:
    zone: FenceZone
    poly: np.ndarray | None  # (k, 2) east/north, not closed
    centre: np.ndarray | None  # (2,)
    radius_m: float


def _localise(fence: Geofence, frame) -> list:
    out = []
    for z in fence.zones:
        e, n, _ = frame.geodetic_to_enu(np.asarray(z.lat_deg), np.asarray(z.lon_deg), np.zeros(len(z.lat_deg)))
        pts = np.column_stack([np.atleast_1d(e), np.atleast_1d(n)])
        if z.kind == "polygon":
            out.append(_LocalZone(z, pts, None, 0.0))
        else:
            out.append(_LocalZone(z, None, pts[0], z.radius_m))
    return out


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of ``points`` (n, 2) lie inside the polygon ``poly`` (k, 2)."""
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    Q = np.asarray(poly, dtype=float)
    inside = np.zeros(len(P), dtype=bool)
    x, y = P[:, 0], P[:, 1]
    for a, b in zip(Q, np.roll(Q, -1, axis=0)):
        (xa, ya), (xb, yb) = a, b
        if ya == yb:
            continue  # a horizontal edge never crosses the ray
        straddle = (ya > y) != (yb > y)
        x_cross = xa + (y - ya) * (xb - xa) / (yb - ya)
        inside ^= straddle & (x < x_cross)
    return inside


def _distance_to_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point (n, 2) to the nearest of the segments a[j] -> b[j] (m, 2)."""
    best = np.full(len(points), np.inf)
    d = b - a
    L2 = np.einsum("ij,ij->i", d, d)
    for j in range(len(a)):
        w = points - a[j]
        if L2[j] > 0:
            w = w - np.clip((w @ d[j]) / L2[j], 0.0, 1.0)[:, None] * d[j]
        np.minimum(best, np.hypot(w[:, 0], w[:, 1]), out=best)
    return best


def _orient(ox, oy, sx, sy, tx, ty):
    """Sign of the cross product (s - o) x (t - o)."""
    return np.sign((sx - ox) * (ty - oy) - (sy - oy) * (tx - ox))


def _segments_cross(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each segment p[i] -> q[i] (n, 2): does it touch or cross any segment a[j] -> b[j]?

    Edge by edge: the segments whose bounding box meets the edge's are tested exactly
    (orientation signs; touching counts), the rest cannot meet it."""
    hit = np.zeros(len(p), dtype=bool)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    for (ax, ay), (bx, by) in zip(a, b):
        cand = np.flatnonzero((hi[:, 0] >= min(ax, bx)) & (lo[:, 0] <= max(ax, bx))
                              & (hi[:, 1] >= min(ay, by)) & (lo[:, 1] <= max(ay, by)) & ~hit)
        if cand.size == 0:
            continue
        px, py, qx, qy = p[cand, 0], p[cand, 1], q[cand, 0], q[cand, 1]
        o1, o2 = _orient(px, py, qx, qy, ax, ay), _orient(px, py, qx, qy, bx, by)
        o3, o4 = _orient(ax, ay, bx, by, px, py), _orient(ax, ay, bx, by, qx, qy)
        # within the boxes, a zero orientation is a touch (collinear points lie on the other segment
        # when both boxes overlap... checked per point below)
        proper = (o1 * o2 < 0) & (o3 * o4 < 0)
        touch = ((o1 == 0) & _in_box(ax, ay, px, py, qx, qy)) | ((o2 == 0) & _in_box(bx, by, px, py, qx, qy)) \
            | ((o3 == 0) & _in_box(px, py, ax, ay, bx, by)) | ((o4 == 0) & _in_box(qx, qy, ax, ay, bx, by))
        hit[cand[proper | touch]] = True
    return hit


def _in_box(wx, wy, ux, uy, vx, vy):
    """Is w within the bounding box of u -> v (broadcast)?"""
    return ((np.minimum(ux, vx) <= wx) & (wx <= np.maximum(ux, vx))
            & (np.minimum(uy, vy) <= wy) & (wy <= np.maximum(uy, vy)))


@dataclass(frozen=True)
class Violation:
    """The first place, along a route, where it breaks a zone.

    Attributes
    ----------
    zone : FenceZone
    segment : int
        Index of the route's first segment that breaks it.
    point_en : ndarray (2,)
        Where: the first point of that segment found outside an inclusion zone (or inside an
        exclusion zone), else the segment's point nearest the zone's boundary crossing.
    depth_m : float
        How far the route gets beyond the zone's boundary (its sampled points; 0 when only a
        segment crosses a corner of the zone between them).
    """

    zone: FenceZone
    segment: int
    point_en: np.ndarray
    depth_m: float


def check_route(route_en: np.ndarray, fence: Geofence, frame=None, *, zones_local: list | None = None,
                step_m: float = CURVE_STEP_M, segments: np.ndarray | None = None) -> Violation | None:
    """The first zone the polyline ``route_en`` (n, 2, local east/north metres) breaks, or None.

    A segment breaks an inclusion zone when an endpoint is outside it or (polygon) it crosses
    the boundary; an exclusion zone when an endpoint is inside it, it crosses its boundary, or
    (circle) it passes within the radius of the centre. Exact on the segments; ``depth_m`` is
    measured on points at most ``step_m`` apart along the route. ``segments``: indices of the
    only segments to test (default all).
    """
    R = np.asarray(route_en, dtype=float).reshape(-1, 2)
    zl = zones_local if zones_local is not None else _localise(fence, frame)
    if len(R) == 0 or not zl:
        return None
    if len(R) == 1:
        R = np.vstack([R, R])
    seg = np.arange(len(R) - 1) if segments is None else np.asarray(segments, dtype=int)
    if seg.size == 0:
        return None
    p, q = R[seg], R[seg + 1]
    first: Violation | None = None
    for z in zl:
        bad = _breaking_segments(z, p, q)
        if not bad.any():
            continue
        k = int(seg[int(np.argmax(bad))])
        if first is not None and k >= first.segment:
            continue
        # depth on the route's broken segments only, sampled every step_m
        broken = seg[bad]
        sub = np.empty((2 * broken.size, 2))
        sub[0::2], sub[1::2] = R[broken], R[broken + 1]
        pts, owner = _densify_pairs(sub, step_m)
        depth = _beyond(z, pts)
        mine = broken[owner] == k
        if np.any(depth[mine] > 0):
            point = pts[np.flatnonzero(mine & (depth > 0))[0]]
        else:
            point = _crossing_point(z, R[k], R[k + 1])
        first = Violation(z.zone, k, point, float(depth.max()))
    return first


def _densify_pairs(ends: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points at most ``step_m`` apart along each segment ends[2j] -> ends[2j+1] (both ends
    included) and the segment (j) each belongs to."""
    a, b = ends[0::2], ends[1::2]
    d = b - a
    k = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / step_m).astype(int)) + 1
    owner = np.repeat(np.arange(len(a)), k)
    start = np.repeat(np.cumsum(k) - k, k)
    t = (np.arange(owner.size) - start) / (k[owner] - 1)
    return a[owner] + t[:, None] * d[owner], owner


def _breaking_segments(z: _LocalZone, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Which segments p[i] -> q[i] break zone ``z`` (see :func:`check_route`)."""
    if z.poly is not None:
        lo, hi = z.poly.min(axis=0), z.poly.max(axis=0)
        s_lo, s_hi = np.minimum(p, q), np.maximum(p, q)
        meets_box = np.all(s_hi >= lo, axis=1) & np.all(s_lo <= hi, axis=1)
        ends = np.concatenate([p, q])
        inside = np.zeros(len(ends), dtype=bool)
        in_box = np.all((ends >= lo) & (ends <= hi), axis=1)  # outside the box is outside
        if in_box.any():
            inside[in_box] = points_in_polygon(ends[in_box], z.poly)
        in_p, in_q = inside[:len(p)], inside[len(p):]
        crosses = np.zeros(len(p), dtype=bool)
        idx = np.flatnonzero(meets_box)
        if idx.size:
            crosses[idx] = _segments_cross(p[idx], q[idx], z.poly, np.roll(z.poly, -1, axis=0))
        if z.zone.inclusion:
            return ~in_p | ~in_q | crosses
        return in_p | in_q | crosses
    c, r = z.centre, z.radius_m
    if z.zone.inclusion:  # a disc is convex: a segment is inside iff both its ends are
        return (np.hypot(*(p - c).T) > r) | (np.hypot(*(q - c).T) > r)
    d = q - p
    L2 = np.einsum("ij,ij->i", d, d)
    t = np.divide(np.einsum("ij,ij->i", c - p, d), L2, out=np.zeros_like(L2), where=L2 > 0)
    near = p + np.clip(t, 0.0, 1.0)[:, None] * d
    return np.hypot(*(near - c).T) < r


def _boundary_distance(z: _LocalZone, pts: np.ndarray) -> np.ndarray:
    """Distance from each point to the zone's boundary."""
    if z.poly is not None:
        return _distance_to_segments(pts, z.poly, np.roll(z.poly, -1, axis=0))
    return np.abs(np.hypot(*(pts - z.centre).T) - z.radius_m)


def _beyond(z: _LocalZone, pts: np.ndarray) -> np.ndarray:
    """How far each point is on the wrong side of the zone's boundary (0 where it is fine)."""
    if z.poly is not None:
        inside = points_in_polygon(pts, z.poly)
        wrong = ~inside if z.zone.inclusion else inside
        out = np.zeros(len(pts))
        if wrong.any():
            out[wrong] = _distance_to_segments(pts[wrong], z.poly, np.roll(z.poly, -1, axis=0))
        return out
    dist = np.hypot(*(pts - z.centre).T)
    return np.maximum(0.0, dist - z.radius_m) if z.zone.inclusion else np.maximum(0.0, z.radius_m - dist)


def _crossing_point(z: _LocalZone, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A point of segment a -> b on the zone's wrong side or boundary (for the message)."""
    t = np.linspace(0.0, 1.0, 1001)
    pts = a + t[:, None] * (b - a)
    depth = _beyond(z, pts)
    if np.any(depth > 0):
        return pts[int(np.argmax(depth > 0))]
    if z.poly is not None:
        d = _distance_to_segments(pts, z.poly, np.roll(z.poly, -1, axis=0))
    else:
        d = np.abs(np.hypot(*(pts - z.centre).T) - z.radius_m)
    return pts[int(np.argmin(d))]


# --- the smoothed mission against a fence ----------------------------------------------------

def flown_route(mission) -> tuple[list, list]:
    """The polylines the vehicle flies through ``mission``'s items, as item indices.

    Returns ``(routes, loiters)``: ``routes`` a list of index lists (the positioned nav items
    in order, starting at home when the mission starts with a takeoff, whose own lat/lon
    ArduPlane does not fly to: it climbs out from where it stands, as the fidelity's drawn
    route has it; each DO_JUMP with a non-zero repeat adds the leg from the nav item before it
    to its target); ``loiters`` the indices of loiter items (flown as circles around their
    position).
    """
    from uavspline.mission.model import DO_JUMP, NAV_TAKEOFF, NAV_VTOL_TAKEOFF

    items = mission.items
    first = 1 if mission.has_home else 0
    route = []
    loiters = []
    first_nav = next((it for it in items[first:] if it.is_nav), None)
    home = mission.home
    if (home is not None and home.has_position and first_nav is not None
            and first_nav.command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF)):
        route.append(0)
    extra = []
    for i in range(first, len(items)):
        it = items[i]
        if it.is_nav and it.has_position and it.command != NAV_TAKEOFF:
            route.append(i)
            if it.command in LOITER_RADIUS_PARAM:
                loiters.append(i)
        elif it.command == DO_JUMP and float(it.param2) != 0 and route:
            t = int(it.param1)
            while t < len(items) and not (items[t].is_nav and items[t].has_position):
                t += 1
            if t < len(items) and route[-1] != t:
                extra.append([route[-1], t])
    return [route] + extra, loiters


def _loiter_circle(item, frame, n: int = 72) -> np.ndarray:
    r = abs(float(getattr(item, LOITER_RADIUS_PARAM[item.command])))
    if not math.isfinite(r) or r == 0:
        r = DEFAULT_LOITER_RADIUS_M
    e, n_, _ = frame.geodetic_to_enu(np.array([item.lat_deg]), np.array([item.lon_deg]), np.zeros(1))
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return np.column_stack([e[0] + r * np.cos(a), n_[0] + r * np.sin(a)])


def _positions_en(mission, frame) -> np.ndarray:
    items = mission.items
    lat = np.array([it.lat_deg for it in items], dtype=float)
    lon = np.array([it.lon_deg for it in items], dtype=float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    en = np.full((len(items), 2), np.nan)
    if ok.any():
        e, n, _ = frame.geodetic_to_enu(lat[ok], lon[ok], np.zeros(int(ok.sum())))
        en[ok] = np.column_stack([e, n])
    return en


def _curve_segments_near(curve: np.ndarray, dense, zl: list) -> np.ndarray:
    """The curve's sample segments that could break a zone although the chords between the
    curve's points at the dense waypoints do not.

    The curve between two such points (samples ``dense.indices[j]`` and ``[j+1]``) stays within
    ``deviation_h_max_m`` of their chord, so within ``deviation + L/2`` of the point it starts at
    (L the chord's length): when that point is further than this (+ 0.5 m) from every zone's
    boundary, the piece cannot reach a boundary and lies on the point's side, which the check of
    those chords has judged. Only the other pieces are tested sample by sample.
    """
    idx = np.asarray(dense.indices, dtype=int)
    if idx.size < 2:
        return np.empty(0, dtype=int)
    W = curve[idx]
    dev = float(dense.deviation_h_max_m) if math.isfinite(dense.deviation_h_max_m) else math.inf
    reach = dev + 0.5 + 0.5 * np.hypot(*np.diff(W, axis=0).T)
    near = np.zeros(len(W) - 1, dtype=bool)
    for z in zl:
        d = _boundary_distance(z, W)
        near |= d[:-1] <= reach
    if not near.any():
        return np.empty(0, dtype=int)
    lo, hi = idx[:-1][near], idx[1:][near]
    return np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])


def path_violation(result, fence: Geofence, step_m: float = CURVE_STEP_M) -> tuple[str, Violation, int] | None:
    """Where a :func:`uavspline.smooth_mission` result breaks ``fence``: ``(what, violation,
    item)`` with ``what`` ``"dense route"``, ``"curve"`` or ``"loiter"`` (``item``: the loiter
    item's index in the smoothed mission, else -1), or None when it stays inside."""
    from uavspline.mission.geo import frame_for_mission

    frame = result.frame if result.frame is not None else frame_for_mission(result.mission)
    zl = _localise(fence, frame)
    if not zl:
        return None
    en = _positions_en(result.mission, frame)
    routes, loiters = flown_route(result.mission)
    found = []
    for r in routes:
        v = check_route(en[r], fence, zones_local=zl, step_m=step_m)
        if v is not None:
            found.append(("dense route", v, -1))
            break
    for rr in result.runs:
        if rr.path is None or rr.dense is None:
            continue
        S = rr.path.samples
        curve = np.column_stack([S.east_m, S.north_m])
        # the curve's points at the dense waypoints (where the waypoints were before placement
        # moved them inward), then the pieces between them that come near a boundary
        v = check_route(curve[np.asarray(rr.dense.indices, dtype=int)], fence, zones_local=zl, step_m=step_m)
        segs = _curve_segments_near(curve, rr.dense, zl)
        if v is None and segs.size:
            v = check_route(curve, fence, zones_local=zl, step_m=step_m, segments=segs)
        if v is not None:
            found.append(("curve", v, -1))
            break
    for i in loiters:
        v = check_route(_loiter_circle(result.mission.items[i], frame), fence, zones_local=zl, step_m=step_m)
        if v is not None:
            found.append(("loiter", v, i))
            break
    return found[0] if found else None


def check_smoothed(result, fence: Geofence | None, step_m: float = CURVE_STEP_M) -> None:
    """Raise :class:`GeofenceError` when the smoothed mission leaves ``fence`` (see module doc).

    The message names the drawn waypoint nearest the violation, the zone, how far beyond its
    boundary the path gets, and whether the drawn legs themselves already break it.
    """
    if not fence:
        return
    hit = path_violation(result, fence, step_m)
    if hit is None:
        return
    from uavspline.mission.geo import frame_for_mission

    what, v, item = hit
    frame = result.frame if result.frame is not None else frame_for_mission(result.mission)
    drawn = result.original
    en = _positions_en(drawn, frame)
    nav = [i for i, it in enumerate(drawn.items) if it.is_nav and it.has_position
           and not (drawn.has_home and i == 0)]
    near = v.point_en if item < 0 else _positions_en(result.mission, frame)[item]  # a loiter: its centre
    seq = None
    if nav:
        d = np.hypot(*(en[nav] - near).T)
        seq = int(drawn.items[nav[int(np.argmin(d))]].seq)
    lat, lon, _ = frame.enu_to_geodetic(np.array([v.point_en[0]]), np.array([v.point_en[1]]), np.zeros(1))
    zone = v.zone
    verb = "leaves" if zone.inclusion else "enters"
    depth = f" by {v.depth_m:.1f} m" if v.depth_m > 0 else ""
    if what == "loiter":
        why = "the loiter is flown as drawn: move it or shrink its radius"
    else:
        drawn_routes, _ = flown_route(drawn)
        zl = _localise(Geofence((zone,)), frame)
        drawn_breaks = any(check_route(en[r], fence, zones_local=zl) is not None for r in drawn_routes)
        why = ("the drawn legs break it too" if drawn_breaks else
               "the drawn legs stay clear of it: the turn there needs more room than the fence leaves "
               "(a tighter turn radius, or the waypoint moved away from the fence)")
    where = f"seq {seq}: " if seq is not None else ""
    kind = {"dense route": "the smoothed mission", "curve": "the smoothed path",
            "loiter": "its loiter circle"}[what]
    raise GeofenceError(f"{where}{kind} {verb} {zone.name} of {fence.source}{depth} near "
                        f"{float(lat[0]):.6f}, {float(lon[0]):.6f}; {why}", seq=seq, zone=zone)


__all__ = ["FENCE_CIRCLE_EXCLUSION", "FENCE_CIRCLE_INCLUSION", "FENCE_POLYGON_EXCLUSION",
           "FENCE_POLYGON_INCLUSION", "FENCE_RETURN_POINT", "FenceZone", "Geofence", "GeofenceError",
           "Violation", "check_route", "check_smoothed", "download_fence", "fence_from_items", "fence_from_plan",
           "fence_of_mission", "flown_route", "path_violation", "points_in_polygon"]
