"""Survey lanes: recognised in a mission, and flown in another order.

A *lane* is a straight stretch of plain waypoints flown to cover an area: a QGroundControl
survey's transect, the legs a Mission Planner grid flies with the camera triggering, or simply
one of several parallel long legs joined by short connectors. A :class:`LaneSet` is a group of
such lanes flown one after the other.

Recognition (:func:`recognise_lanes`) works on *chains*: maximal sequences of positioned plain
``NAV_WAYPOINT`` items of one frame with nothing between them that changes the flight (another
nav command, DO_JUMP, DO_LAND_START). A chain's legs are merged into *straights* (consecutive
legs within :data:`COLLINEAR_DEG` and :data:`COLLINEAR_M` of one line), and the straights are
cut where the camera starts or stops. Lanes come from, by priority:

``plan``
    a QGroundControl ``.plan`` ComplexItem with ``TransectStyleComplexItem`` (a survey; the
    mission's ``meta["plan"]["complex"]``): its straights parallel to the longest;
``camera``
    camera items: DO_SET_CAM_TRIGG_DIST (206, param1 > 0 starts triggering, 0 stops it) and
    DO_DIGICAM_CONTROL (203, a shot at the waypoint before it): the straights flown with the
    camera on (or with a shot at both ends) parallel to the longest of them;
``geometry``
    no camera item: straights of at least :data:`LANE_MIN_TURN_RADII` turn radii, parallel or
    anti-parallel within :data:`PARALLEL_DEG`, at least :data:`MIN_LANES_GEOMETRY` of them (a
    circuit's two long sides are no survey).

Consecutive lanes belong to one set when the lanes are at distinct offsets across the lane
axis (:data:`DISTINCT_M`), overlap along it, and the connector between them stays at
the lane ends: the next lane starts at the end where the last one stopped and no connector
waypoint comes back into the area by more than :data:`CONNECTOR_FRACTION` of the shorter lane.

Order (:func:`order_lanes`): ``as-drawn`` (nothing changes), ``alternate`` (QGroundControl's
"fly alternate transects", Mission Planner's "alternate lanes": every other lane out, the ones
between on the way back, directions alternating: each turn spans two lane spacings; where two
spacings are still under two turn radii, every k-th lane in k passes, the stride of least length
up to the first k with k spacings >= two turn radii; only where the spacing is under two turn
radii, else the set stays as drawn) and ``shortest`` (the order
and directions of least total length at the turn radius: lanes plus Dubins turns between them,
from the waypoint before the set and to the one after it; exact (Held-Karp) for up to
:data:`EXACT_MAX_LANES` lanes, else the best of greedy orders, the alternate ones and the
drawn one). A reordered set's lanes keep their items: their waypoints (flown in reverse when
the lane is), the turnaround waypoints collinear with them (QGC's turnaround distance) and the
DO items after each of them (a reversed lane's DO groups keep their rank: the camera still
starts at the lane's first waypoint and stops at its last). Connector waypoints are dropped (the
turn geometry joins one lane's end to the next lane's start); DO items between lanes keep their
place between the k-th and (k+1)-th lane flown. Camera items that start and stop the camera once
for the whole set (not per lane) stay at the set's start and end. DO_JUMP targets are
renumbered: a jump to the set's first item goes to the set's new first item.

Pure: missions in, missions out, no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from uavspline.errors import InputError
from uavspline.mission import LANE_ORDERS  # defined with the package (a light import), named here too
from uavspline.mission.model import (DO_JUMP, DO_LAND_START, NAV_LAST, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT,
                               Mission, item_column)

__all__ = ["Lane", "LaneSet", "LaneOrderResult", "LANE_ORDERS", "recognise_lanes", "lane_ends", "order_lanes",
           "order_length_m", "dubins_length_m"]

#: MAV_CMD numbers of the camera items lanes are recognised from.
DO_DIGICAM_CONTROL = 203
DO_SET_CAM_TRIGG_DIST = 206
CAMERA_COMMANDS = frozenset({DO_DIGICAM_CONTROL, DO_SET_CAM_TRIGG_DIST})


#: A geometric lane is at least this many turn radii long (a shorter leg is a connector).
LANE_MIN_TURN_RADII = 4.0
#: Lanes of one set are parallel or anti-parallel within this (degrees).
PARALLEL_DEG = 5.0
#: Consecutive legs are one straight when their directions differ by less than this (degrees) ...
COLLINEAR_DEG = 3.0
#: ... and every waypoint between lies within this of the straight's chord (m).
COLLINEAR_M = 3.0
#: Legs shorter than this have no direction of their own (a waypoint drawn twice, or rounded to
#: 1e-7 degrees): only their distance from the straight counts, so such a waypoint goes with the
#: straight before it (a turnaround point under 0.5 m before a lane is the connector's, not the
#: lane's). Below the lanes' least distance apart.
_DIRECTIONLESS_M = 0.5
#: A geometric lane set has at least this many lanes; camera and plan sets at least two.
MIN_LANES_GEOMETRY = 3
MIN_LANES_MARKED = 2
#: A connector's waypoints come back into the area (along the lane axis) by at most this share
#: of the shorter lane, and the next lane starts within it of where the last one ended.
CONNECTOR_FRACTION = 0.5
#: Lanes of one set lie at least this far apart across the lane axis (m): a line flown again is
#: no new lane (search patterns fly lanes 10 m apart, whatever the turn radius).
DISTINCT_M = 2.0
#: With camera or plan marks, a lane is at least this share of the set's longest (or
#: :data:`LANE_MIN_TURN_RADII` turn radii, whichever is less): a polygon's last transect may be short.
MARKED_MIN_FRACTION = 0.25
#: ``shortest`` is exact (Held-Karp over lane subsets and directions) up to this many lanes.
EXACT_MAX_LANES = 10
#: Above it, the next lane is the cheapest of at least this many nearest unflown ones.
GREEDY_NEIGHBOURS = 12
#: Up to this many lanes the greedy orders start from every lane (else from three).
GREEDY_ALL_STARTS_MAX = 100
#: Sets of more lanes are flown as drawn (the heuristic's turns grow with lanes x starts).
MAX_ORDERED_LANES = 400
#: A reordering must save at least this much (m) to replace the drawn order.
MIN_SAVING_M = 1.0


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class Lane:
    """One survey lane.

    Attributes
    ----------
    first, last : int
        Item indices of the lane's first and last waypoint (as drawn).
    first_seq, last_seq : int
        Their seqs.
    start_en_m, end_en_m : tuple of float
        East, north (m) of the first and last waypoint in the recognition frame.
    heading_rad : float
        Compass heading flown along the lane as drawn (0 north, clockwise, in [0, 2 pi)).
    length_m : float
        Distance from the first to the last waypoint.
    block : tuple of int
        ``(start, stop)``: the item indices (half-open) that move with the lane when the set is
        reordered: its waypoints, collinear turnaround waypoints before and after it, and the
        DO items that follow each of them.
    nodes : tuple of int
        Item indices of the block's waypoints, in order.
    """

    first: int
    last: int
    first_seq: int
    last_seq: int
    start_en_m: tuple
    end_en_m: tuple
    heading_rad: float
    length_m: float
    block: tuple
    nodes: tuple


@dataclass(frozen=True)
class LaneSet:
    """Lanes flown one after the other.

    Attributes
    ----------
    lanes : tuple of Lane
        In drawn order.
    spacing_m : float
        Median distance between neighbouring lane lines (lanes sorted across the lane axis).
    between : tuple of tuple of int
        For each pair of consecutive lanes, the item indices between the first's block and the
        second's (connector waypoints and DO items); ``len(lanes) - 1`` entries.
    source : str
        ``"plan"``, ``"camera"`` or ``"geometry"``: what the lanes were recognised from.
    axis_rad : float
        Compass heading of the lane axis, in [0, pi).
    offsets_m : tuple of float
        Each lane's offset across the axis (m), from the first lane.
    per_lane_camera : bool
        Every lane's block has its own camera items (they move with it); otherwise camera
        items start and stop the camera for the whole set and stay at its start and end.
    """

    lanes: tuple
    spacing_m: float
    between: tuple
    source: str
    axis_rad: float
    offsets_m: tuple
    per_lane_camera: bool

    @property
    def region(self) -> tuple:
        """``(start, stop)``: the item indices (half-open) the set occupies."""
        return self.lanes[0].block[0], self.lanes[-1].block[1]


@dataclass(frozen=True)
class LaneOrderResult:
    """Result of :func:`order_lanes`.

    Attributes
    ----------
    mission : Mission
        The mission with every set in the order flown (``is`` the input when nothing changed).
    sets : tuple of LaneSet
        The lane sets recognised in the input.
    flown : tuple of tuple
        Per set, the lanes in flown order as ``(lane index, reversed)`` pairs.
    orders : tuple of str
        Per set, the order flown (``"as-drawn"``, ``"alternate"`` or ``"shortest"``).
    lengths_m : tuple of dict
        Per set, order name -> total length at the turn radius (m), None where not computed.
    exact : tuple of bool
        Per set, whether ``shortest`` is proven least (Held-Karp) or the best of heuristics.
    notes : tuple of str
        Per set, why it was left as drawn (empty when reordered or as asked).
    origin : ndarray of int
        For each output item, the index of the input item it is.
    requested : str
    turn_radius_m : float
    strides : tuple of int
        Per set, the stride of the ``alternate`` order (2: every other lane).
    """

    mission: Mission
    sets: tuple
    flown: tuple
    orders: tuple
    lengths_m: tuple
    exact: tuple
    notes: tuple
    origin: np.ndarray
    requested: str
    turn_radius_m: float
    strides: tuple = ()

    def to_dict(self) -> dict:
        """JSON-ready: the ``lane_order`` block of the smoothing report (seqs of the input)."""
        rows = []
        for s, flown, order, lengths, exact, note, stride in zip(self.sets, self.flown, self.orders, self.lengths_m,
                                                                 self.exact, self.notes, self.strides):
            rows.append({
                "source": s.source, "lanes": len(s.lanes), "spacing_m": s.spacing_m,
                "spacing_turn_radii": s.spacing_m / self.turn_radius_m,
                "axis_deg": math.degrees(s.axis_rad),
                "lane_length_mean_m": float(np.mean([ln.length_m for ln in s.lanes])),
                "lane_seqs": [[ln.first_seq, ln.last_seq] for ln in s.lanes],
                "order": order,
                "flown": [{"lane": i, "reversed": bool(r), "first_seq": s.lanes[i].last_seq if r else s.lanes[i].first_seq,
                           "last_seq": s.lanes[i].first_seq if r else s.lanes[i].last_seq} for i, r in flown],
                "length_m": dict(lengths), "shortest_exact": bool(exact), "alternate_stride": int(stride),
                "note": note or None,
            })
        return {"requested": self.requested, "turn_radius_m": self.turn_radius_m,
                "reordered": self.mission is not None and any(o != "as-drawn" for o in self.orders),
                "sets": rows}


# --------------------------------------------------------------------------- Dubins paths


def dubins_length_m(p0, theta0_rad: float, p1, theta1_rad: float, radius_m: float) -> float:
    """Length (m) of the shortest Dubins path between two poses (:func:`uavspline.geometry.turns.dubins_shortest`).

    Parameters
    ----------
    p0, p1 : (2,) array_like
        East, north (m).
    theta0_rad, theta1_rad : float
        Directions of travel, mathematical angle (from east, counter-clockwise).
    radius_m : float
        Turn radius (> 0).
    """
    from uavspline.geometry.turns import dubins_shortest

    _, segments = dubins_shortest((float(p0[0]), float(p0[1]), theta0_rad), (float(p1[0]), float(p1[1]), theta1_rad),
                                  radius_m)
    return float(sum(length for _, length in segments))


# --------------------------------------------------------------------------- recognition


def _chains(mission: Mission, positioned: np.ndarray) -> list:
    """Lists of item indices of positioned plain waypoints flown one after the other."""
    items = mission.items
    cmd = item_column(items, "command")
    frame = item_column(items, "frame")
    p1 = item_column(items, "param1")
    auto = item_column(items, "autocontinue")
    first = 1 if mission.has_home else 0
    chains, cur = [], []
    for i in range(first, len(items)):
        c = int(cmd[i])
        if c < NAV_LAST:
            plain = c == NAV_WAYPOINT and positioned[i] and not (p1[i] > 0) and auto[i] != 0
            if plain and (not cur or frame[cur[-1]] == frame[i]):
                cur.append(i)
                continue
            if len(cur) >= 2:
                chains.append(cur)
            cur = [i] if plain else []
        elif c in (DO_JUMP, DO_LAND_START):
            if len(cur) >= 2:
                chains.append(cur)
            cur = []
    if len(cur) >= 2:
        chains.append(cur)
    return chains


def _straights(P: np.ndarray) -> list:
    """(k0, k1) point index pairs: maximal runs of consecutive legs along one line."""
    n = len(P)
    out = []
    k0 = 0
    tol = math.radians(COLLINEAR_DEG)
    while k0 < n - 1:
        k1 = k0 + 1
        while k1 < n - 1:
            chord = P[k1 + 1] - P[k0]
            L = math.hypot(*chord)
            leg = P[k1 + 1] - P[k1]
            if L <= 0:
                break
            first = P[k0 + 1] - P[k0]
            if any(math.hypot(*g) > _DIRECTIONLESS_M and abs(math.atan2(chord[0] * g[1] - chord[1] * g[0], float(np.dot(chord, g))))
                   > tol for g in (leg, first)):
                break  # (the first leg too: a short hop across is no part of the next lane)
            u = chord / L
            Q = P[k0 + 1:k1 + 1] - P[k0]
            cross = np.abs(Q[:, 0] * u[1] - Q[:, 1] * u[0])
            along = Q @ u
            if cross.max(initial=0.0) > COLLINEAR_M or along.min(initial=0.0) < -COLLINEAR_M or \
                    along.max(initial=0.0) > L + COLLINEAR_M:
                break
            k1 += 1
        out.append((k0, k1))
        k0 = k1
    return out


def _camera_marks(mission: Mission, chain: list) -> tuple:
    """Per leg of ``chain``: photographed (camera on at its start, or a shot at both ends);
    and whether the chain's items hold any camera item."""
    items = mission.items
    start = chain[0]
    # the trigger state when the chain starts: the last 206 before it
    state = False
    for j in range(start - 1, -1, -1):
        if items[j].command == DO_SET_CAM_TRIGG_DIST:
            state = items[j].param1 > 0
            break
    on_after, shot = [], []
    any_camera = False
    for k, i in enumerate(chain):
        stop = chain[k + 1] if k + 1 < len(chain) else _next_nav(mission, i)
        s = False
        for j in range(i + 1, stop):
            c = items[j].command
            if c == DO_SET_CAM_TRIGG_DIST:
                state = items[j].param1 > 0
                any_camera = True
            elif c == DO_DIGICAM_CONTROL:
                s = True
                any_camera = True
        on_after.append(state)
        shot.append(s)
    legs = [on_after[k] or (shot[k] and shot[k + 1]) for k in range(len(chain) - 1)]
    return legs, any_camera


def _next_nav(mission: Mission, i: int) -> int:
    """Index of the first nav item, DO_JUMP or DO_LAND_START after ``i`` (or len)."""
    items = mission.items
    j = i + 1
    while j < len(items) and items[j].command >= NAV_LAST and items[j].command not in (DO_JUMP, DO_LAND_START):
        j += 1
    return j


def _plan_regions(mission: Mission) -> list:
    """(start, stop) item ranges of the ``.plan`` ComplexItems with transects."""
    info = (mission.meta or {}).get("plan") or {}
    out = []
    for c in info.get("complex", ()):
        js = c.get("json") or {}
        if isinstance(js.get("TransectStyleComplexItem"), dict):
            out.append((int(c["start"]), int(c["start"]) + len(c["items"])))
    return out


def _axis(u) -> float:
    """Angle of a direction modulo pi (mathematical angle), in [0, pi)."""
    return math.atan2(u[1], u[0]) % math.pi


def recognise_lanes(mission: Mission, turn_radius_m: float, frame=None) -> tuple:
    """The survey lane sets of a mission (see the module doc for the rules).

    Parameters
    ----------
    mission : Mission
    turn_radius_m : float
        The planning turn radius (m, > 0): sets what a long leg is.
    frame : LocalFrame, optional
        East/north frame; default :func:`uavspline.mission.geo.frame_for_mission`.

    Returns
    -------
    tuple of LaneSet
        In mission order.
    """
    from uavspline.mission.runs import _positioned_mask

    R = float(turn_radius_m)
    if not (math.isfinite(R) and R > 0):
        raise InputError(f"turn_radius_m must be a positive number of metres, got {turn_radius_m}")
    positioned = _positioned_mask(mission.items)
    chains = _chains(mission, positioned)
    if not chains:
        return ()
    if frame is None:
        from uavspline.mission.geo import frame_for_mission
        frame = frame_for_mission(mission)
    lat, lon = item_column(mission.items, "lat_deg"), item_column(mission.items, "lon_deg")
    regions = _plan_regions(mission)
    sets = []
    for chain in chains:
        idx = np.asarray(chain)
        e, n, _ = frame.geodetic_to_enu(lat[idx], lon[idx], np.zeros(len(idx)))
        P = np.column_stack([e, n])
        photographed, any_camera = _camera_marks(mission, chain)
        in_region = [next((r for r, (a, b) in enumerate(regions) if a <= chain[k] < b), -1) for k in range(len(chain))]
        # pieces: straights cut where the camera state or the plan region changes
        pieces = []  # (k0, k1, straight id)
        for sid, (s0, s1) in enumerate(_straights(P)):
            k0 = s0
            for k in range(s0 + 1, s1):
                if photographed[k] != photographed[k - 1] or in_region[k + 1] != in_region[k]:
                    pieces.append((k0, k, sid))
                    k0 = k
            pieces.append((k0, s1, sid))
        sets.extend(_sets_of_chain(mission, chain, P, pieces, photographed, any_camera, in_region, R))
    sets.sort(key=lambda s: s.lanes[0].first)
    return tuple(sets)


def _sets_of_chain(mission, chain, P, pieces, photographed, any_camera, in_region, R) -> list:
    n_p = len(pieces)
    length = np.array([math.hypot(*(P[k1] - P[k0])) for k0, k1, _ in pieces])
    axis = np.array([_axis(P[k1] - P[k0]) if length[q] > 0 else 0.0 for q, (k0, k1, _) in enumerate(pieces)])
    region = np.array([in_region[k0] if in_region[k0] == in_region[k1] else -1 for k0, k1, _ in pieces])
    photo = np.array([all(photographed[k0:k1]) for k0, k1, _ in pieces])
    # per piece: what could make it a lane
    if region.max(initial=-1) >= 0:
        source = np.where(region >= 0, "plan", "camera" if any_camera else "geometry")
    else:
        source = np.full(n_p, "camera" if any_camera else "geometry")
    marked = source != "geometry"
    usable = np.where(source == "camera", photo, True) & (length > 0)
    tol = math.radians(PARALLEL_DEG)
    free = usable.copy()
    # a marked lane is measured against the longest marked straight (a connector flown with the
    # camera on is no lane because it is short next to the lanes)
    longest_marked = float(length[usable & marked].max(initial=0.0))
    out = []
    while True:
        cand = np.flatnonzero(free & (length >= np.where(marked, 0.0, LANE_MIN_TURN_RADII * R)))
        if cand.size == 0:
            break
        # the dominant axis: the candidate with most candidate length parallel to it
        q0 = int(cand[int(np.argmax(_parallel_length(axis[cand], length[cand], tol)))])
        d = np.abs(axis - axis[q0]) % math.pi
        par = (np.minimum(d, math.pi - d) <= tol) & free
        min_len = np.where(marked, min(LANE_MIN_TURN_RADII * R, MARKED_MIN_FRACTION * longest_marked),
                           LANE_MIN_TURN_RADII * R)
        lanes_q = np.flatnonzero(par & (length >= min_len)).tolist()
        free[par] = False
        for new in _group(mission, chain, P, pieces, lanes_q, source, length, R, axis[q0]):
            # a later direction's lanes are the connectors of an earlier set when inside it
            a, b = new.region
            if all(b <= s.region[0] or a >= s.region[1] for s in out):
                out.append(new)
    return out


def _parallel_length(axis, length, tol):
    """For each axis (mod pi), the total length of those within ``tol`` of it (wrapping at pi):
    sorted, with a cumulative sum, O(n log n)."""
    order = np.argsort(axis)
    a = axis[order]
    w = length[order]
    ext = np.concatenate([a - math.pi, a, a + math.pi])
    cs = np.concatenate([[0.0], np.cumsum(np.concatenate([w, w, w]))])
    hi = np.searchsorted(ext, axis + tol, side="right")
    lo = np.searchsorted(ext, axis - tol, side="left")
    return cs[hi] - cs[lo]


def _group(mission, chain, P, pieces, lanes_q, source, length, R, axis_angle) -> list:
    """Lane sets from the candidate pieces ``lanes_q`` (piece indices, mission order)."""
    u_axis = np.array([math.cos(axis_angle), math.sin(axis_angle)])
    v_axis = np.array([-u_axis[1], u_axis[0]])
    distinct = DISTINCT_M
    groups, cur, offs = [], [], []
    for q in lanes_q:
        off = float(np.dot(0.5 * (P[pieces[q][0]] + P[pieces[q][1]]), v_axis))
        if cur and not _joins(P, pieces, cur, q, off, np.asarray(offs), distinct, source):
            groups.append(cur)
            cur, offs = [], []
        cur.append(q)
        offs.append(off)
    if cur:
        groups.append(cur)
    out = []
    for g in groups:
        src = source[g[0]]
        if len(g) < (MIN_LANES_GEOMETRY if src == "geometry" else MIN_LANES_MARKED):
            continue
        out.append(_lane_set(mission, chain, P, pieces, g, str(src), u_axis, v_axis, axis_angle))
    return out


def _joins(P, pieces, cur, q, off_b, offsets, distinct, source) -> bool:
    """Whether piece ``q`` continues the set of pieces ``cur`` as its next lane."""
    a = pieces[cur[-1]]
    b = pieces[q]
    if source[cur[-1]] != source[q]:
        return False
    A0, A1, B0, B1 = P[a[0]], P[a[1]], P[b[0]], P[b[1]]
    ua = (A1 - A0) / math.hypot(*(A1 - A0))
    LA, LB = math.hypot(*(A1 - A0)), math.hypot(*(B1 - B0))
    lim = CONNECTOR_FRACTION * min(LA, LB)
    x = lambda p: float(np.dot(p - A0, ua))  # along lane A, from its start
    # the next lane starts at the end where this one stopped ...
    if abs(x(B0) - LA) > lim:
        return False
    # ... runs back over the same stretch of the axis ...
    if min(x(B0), x(B1)) >= LA or max(x(B0), x(B1)) <= 0.0:
        return False
    # ... and no connector waypoint comes back into the area
    inner = min(LA, x(B0)) - lim
    if any(x(P[k]) < inner for k in range(a[1] + 1, b[0])):
        return False
    # a new line across the axis (``offsets``: the set's lanes so far)
    return bool(np.min(np.abs(offsets - off_b)) >= distinct)


def _lane_set(mission, chain, P, pieces, g, source, u_axis, v_axis, axis_angle) -> LaneSet:
    items = mission.items
    lane_set = set(g)
    # each lane's block: extended over the pieces of its straight that are no lane, within the
    # connectors (and, for a plan survey, within its region at the set's two ends)
    ext = []
    for j, q in enumerate(g):
        lo = q
        lo_limit = g[j - 1] if j > 0 else -1
        while lo - 1 > lo_limit and pieces[lo - 1][2] == pieces[q][2] and lo - 1 not in lane_set and \
                (j > 0 or (source == "plan" and _same_region(mission, chain, pieces[lo - 1], pieces[q]))):
            lo -= 1
        hi = q
        hi_limit = g[j + 1] if j + 1 < len(g) else len(pieces)
        while hi + 1 < hi_limit and pieces[hi + 1][2] == pieces[q][2] and hi + 1 not in lane_set and \
                (j + 1 < len(g) or (source == "plan" and _same_region(mission, chain, pieces[hi + 1], pieces[q]))):
            hi += 1
        ext.append((pieces[lo][0], pieces[hi][1]))
    # the two ends' extensions must not meet (lanes on one line are not distinct, so only the
    # shared node of a straight could): a later lane's block starts after the earlier one's
    for j in range(1, len(ext)):
        if ext[j][0] < ext[j - 1][1] + 1:
            ext[j] = (max(ext[j][0], ext[j - 1][1] + 1), ext[j][1])
    lanes = []
    for q, (k0, k1) in zip(g, ext):
        a, b = pieces[q][0], pieces[q][1]
        d = P[b] - P[a]
        start = chain[k0]
        stop = chain[k1 + 1] if k1 + 1 < len(chain) else _next_nav(mission, chain[k1])
        lanes.append(Lane(first=chain[a], last=chain[b], first_seq=items[chain[a]].seq, last_seq=items[chain[b]].seq,
                          start_en_m=(float(P[a][0]), float(P[a][1])), end_en_m=(float(P[b][0]), float(P[b][1])),
                          heading_rad=math.atan2(d[0], d[1]) % (2.0 * math.pi), length_m=float(math.hypot(*d)),
                          block=(start, stop), nodes=tuple(chain[k0:k1 + 1])))
    between = tuple(tuple(range(lanes[j].block[1], lanes[j + 1].block[0])) for j in range(len(lanes) - 1))
    offsets = np.array([float(np.dot(0.5 * (np.array(ln.start_en_m) + np.array(ln.end_en_m)), v_axis)) for ln in lanes])
    offsets = offsets - offsets[0]
    gaps = np.diff(np.sort(offsets))
    spacing = float(np.median(gaps)) if gaps.size else 0.0
    per_lane = all(any(items[j].command in CAMERA_COMMANDS for j in range(*ln.block)) for ln in lanes)
    compass_axis = math.atan2(u_axis[0], u_axis[1]) % math.pi
    return LaneSet(lanes=tuple(lanes), spacing_m=spacing, between=between, source=source, axis_rad=compass_axis,
                   offsets_m=tuple(float(o) for o in offsets), per_lane_camera=per_lane)


def lane_ends(lane_sets) -> dict:
    """Item index -> ``"start"`` or ``"end"`` for every lane's first and last waypoint: where the
    turn geometry must enter a lane along its line (with a lead-in) and leave it along it.

    Parameters
    ----------
    lane_sets : iterable of LaneSet
        From :func:`recognise_lanes`.
    """
    out = {}
    for s in lane_sets:
        for ln in s.lanes:
            out[ln.first] = "start"
            out[ln.last] = "end"
    return out


def _same_region(mission, chain, piece_a, piece_b) -> bool:
    regions = _plan_regions(mission)

    def reg(k):
        return next((r for r, (a, b) in enumerate(regions) if a <= chain[k] < b), -1)

    ra = {reg(piece_a[0]), reg(piece_a[1])}
    return len(ra) == 1 and ra == {reg(piece_b[0])}


# --------------------------------------------------------------------------- orders


def _ends(lane_set: LaneSet, P_nodes) -> list:
    """Per lane and direction (state 2 i + r): start point, end point, heading (math rad), length."""
    out = []
    for i, ln in enumerate(lane_set.lanes):
        pts = P_nodes[i]
        d = np.array(ln.end_en_m) - np.array(ln.start_en_m)
        h = math.atan2(d[1], d[0])
        L = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
        out.append((pts[0], pts[-1], h, L))
        out.append((pts[-1], pts[0], h + math.pi, L))
    return out


def order_length_m(states, ends, R: float, entry=None, exit_point=None) -> float:
    """Total length (m) of flying the lane states in order: lanes, Dubins turns between them,
    from ``entry`` ((point, math heading or None)) and to ``exit_point`` (a point)."""
    total = 0.0
    prev = None
    for s in states:
        p0, p1, h, L = ends[s]
        if prev is not None:
            q0, q1, hq, _ = ends[prev]
            total += dubins_length_m(q1, hq, p0, h, R)
        elif entry is not None:
            total += _entry_cost(entry, p0, h, R)
        total += L
        prev = s
    if exit_point is not None and prev is not None:
        _, q1, hq, _ = ends[prev]
        total += _exit_cost(q1, hq, exit_point, R)
    return total


def _entry_cost(entry, p0, h, R) -> float:
    pt, hin = entry
    if hin is None:
        d = np.asarray(p0) - np.asarray(pt)
        if math.hypot(*d) < 1e-9:
            return 0.0
        hin = math.atan2(d[1], d[0])
    return dubins_length_m(pt, hin, p0, h, R)


def _exit_cost(q1, hq, pt, R) -> float:
    d = np.asarray(pt) - np.asarray(q1)
    if math.hypot(*d) < 1e-9:
        return 0.0
    return dubins_length_m(q1, hq, pt, math.atan2(d[1], d[0]), R)


class _Costs:
    """Turn lengths between lane states (Dubins, each computed once, on demand), and from the
    entry and to the exit."""

    def __init__(self, ends, R, entry, exit_point):
        self.ends, self.R = ends, R
        m = len(ends)
        self._turn: dict = {}
        self.e = np.array([_entry_cost(entry, ends[b][0], ends[b][2], R) if entry is not None else 0.0
                           for b in range(m)])
        self.x = np.array([_exit_cost(ends[a][1], ends[a][2], exit_point, R) if exit_point is not None else 0.0
                           for a in range(m)])
        self.lanes_m = float(sum(ends[2 * i][3] for i in range(m // 2)))

    def turn(self, a: int, b: int) -> float:
        v = self._turn.get((a, b))
        if v is None:
            ea, eb = self.ends[a], self.ends[b]
            v = self._turn[a, b] = dubins_length_m(ea[1], ea[2], eb[0], eb[2], self.R)
        return v

    def matrix(self) -> np.ndarray:
        m = len(self.ends)
        C = np.full((m, m), np.inf)
        for a in range(m):
            for b in range(m):
                if a // 2 != b // 2:
                    C[a, b] = self.turn(a, b)
        return C

    def length(self, states) -> float:
        """Total length of flying the states in order (:func:`order_length_m`'s sum)."""
        return float(self.e[states[0]] + self.lanes_m + sum(map(self.turn, states[:-1], states[1:]))
                     + self.x[states[-1]])


def _held_karp(C, e, x, n):
    """Least-cost sequence of states visiting every lane once (one direction each)."""
    m = 2 * n
    full = (1 << n) - 1
    dp = np.full((1 << n, m), np.inf)
    parent = np.full((1 << n, m), -1, dtype=np.int64)
    lane_bit = np.array([1 << (s // 2) for s in range(m)])
    for s in range(m):
        dp[lane_bit[s], s] = e[s]
    for mask in range(1, full + 1):
        row = dp[mask]
        if not np.isfinite(row).any():
            continue
        cand = row[:, None] + C  # (from state, to state)
        best_from = np.argmin(cand, axis=0)
        best = cand[best_from, np.arange(m)]
        for s in range(m):
            if mask & lane_bit[s] or not math.isfinite(best[s]):
                continue
            nm = mask | lane_bit[s]
            if best[s] < dp[nm, s]:
                dp[nm, s] = best[s]
                parent[nm, s] = best_from[s]
    last = int(np.argmin(dp[full] + x))
    seq = [last]
    mask = full
    while parent[mask, seq[-1]] >= 0:
        p = int(parent[mask, seq[-1]])
        mask &= ~lane_bit[seq[-1]]
        seq.append(p)
    return seq[::-1]


def _greedy_orders(costs: _Costs, lane_set: LaneSet, n: int, R: float) -> list:
    """Greedy orders: the next lane the cheapest among the nearest unflown ones across the axis
    (:data:`GREEDY_NEIGHBOURS`, or twice the lanes within two turn radii and 4 more) (either direction), O(n) turns per order, not O(n^2); started
    from every lane either way up to :data:`GREEDY_ALL_STARTS_MAX` lanes, else from either
    outermost lane and the lane drawn first."""
    # the turn of least length may skip the lanes within two turn radii: look past them
    k_near = int(max(GREEDY_NEIGHBOURS, 2 * math.ceil(2.0 * R / max(lane_set.spacing_m, 1e-9)) + 4))
    rank_of = np.empty(n, dtype=int)
    by_offset = np.argsort(np.asarray(lane_set.offsets_m), kind="stable")
    rank_of[by_offset] = np.arange(n)
    out = []
    starts = range(2 * n) if n <= GREEDY_ALL_STARTS_MAX else \
        sorted({2 * int(i) + d for i in (by_offset[0], by_offset[-1], 0) for d in (0, 1)})
    for s0 in starts:
        seq = [s0]
        free = np.ones(n, dtype=bool)
        free[s0 // 2] = False
        for _ in range(n - 1):
            r = rank_of[seq[-1] // 2]
            lo, hi = r - 1, r + 1
            near = []
            # the nearest free ranks on both sides, k_near in all
            while len(near) < k_near and (lo >= 0 or hi < n):
                for q in (lo, hi):
                    if 0 <= q < n and free[by_offset[q]]:
                        near.append(int(by_offset[q]))
                lo, hi = lo - 1, hi + 1
            best = min(((costs.turn(seq[-1], 2 * i + d), 2 * i + d) for i in near for d in (0, 1)))
            seq.append(best[1])
            free[best[1] // 2] = False
        out.append(seq)
    return out


def _alternate_orders(lane_set: LaneSet, R: float) -> list:
    """(stride, states) of the interleaved orders over the lanes sorted across the axis, directions alternating along
    it: with stride 2, QGC's "fly alternate transects" (ranks 0, 2, 4, ..., then the odd ranks
    back); with stride k, k passes, each flying every k-th lane, sweeping back and forth.
    Strides from 2 to the least k with k spacings >= 2 turn radii (at most 10); from either side
    and with either first direction."""
    n = len(lane_set.lanes)
    by_offset = list(np.argsort(np.asarray(lane_set.offsets_m), kind="stable"))
    spacing = max(lane_set.spacing_m, 1e-9)
    k_max = int(min(max(2, math.ceil(2.0 * R / spacing)), 10, max(2, n - 1)))
    # each lane's drawn direction along the axis (+1 / -1): the flown directions alternate
    # along the axis, whichever way each lane was drawn
    a = lane_set.axis_rad
    along = [1 if math.cos(ln.heading_rad - a) > 0 else -1 for ln in lane_set.lanes]
    out = []
    for k in range(2, k_max + 1):
        ranks = []
        for p in range(k):
            passed = list(range(p, n, k))
            ranks += passed if p % 2 == 0 else passed[::-1]
        for side, flip in product((0, 1), (0, 1)):
            lanes = [int(by_offset[r] if side == 0 else by_offset[n - 1 - r]) for r in ranks]
            want = [1 if (j + flip) % 2 == 0 else -1 for j in range(n)]
            out.append((k, [2 * i + int(along[i] != w) for i, w in zip(lanes, want)]))
    return out


def _plan_set(mission, lane_set, frame, R, requested):
    """(states flown, order name, lengths by order, exact, note, alternate stride) for one set."""
    n = len(lane_set.lanes)
    if n > MAX_ORDERED_LANES and requested != "as-drawn":
        lengths = {"as-drawn": None, "alternate": None, "shortest": None}
        return ([2 * i for i in range(n)], "as-drawn", lengths, False,
                f"{n} lanes, more than the {MAX_ORDERED_LANES} ordered: flown as drawn", 2)
    lat, lon = item_column(mission.items, "lat_deg"), item_column(mission.items, "lon_deg")
    P_nodes = []
    for ln in lane_set.lanes:
        idx = np.asarray(ln.nodes)
        e, nn, _ = frame.geodetic_to_enu(lat[idx], lon[idx], np.zeros(len(idx)))
        P_nodes.append(np.column_stack([e, nn]))
    ends = _ends(lane_set, P_nodes)
    entry, exit_point = _entry_exit(mission, lane_set, frame)
    n = len(lane_set.lanes)
    drawn = [2 * i for i in range(n)]
    costs = _Costs(ends, R, entry, exit_point)
    L = costs.length
    lengths = {"as-drawn": L(drawn), "alternate": None, "shortest": None}
    alts = _alternate_orders(lane_set, R)
    stride, alt = min(alts, key=lambda t: L(t[1]))
    alts = [a for _, a in alts]
    lengths["alternate"] = L(alt)
    exact = n <= EXACT_MAX_LANES
    if exact:
        short = _held_karp(costs.matrix(), costs.e, costs.x, n)
    else:
        short = min(_greedy_orders(costs, lane_set, n, R) + alts + [drawn], key=L)
    if L(short) > lengths["as-drawn"]:
        short = drawn
    lengths["shortest"] = L(short)
    note = ""
    if requested == "as-drawn":
        return drawn, "as-drawn", lengths, exact, note, stride
    if requested == "alternate":
        if lane_set.spacing_m >= 2.0 * R:
            return drawn, "as-drawn", lengths, exact, (f"spacing {lane_set.spacing_m:.0f} m is not under two turn "
                                                       f"radii ({2 * R:.0f} m): the lanes are flown as drawn"), stride
        return alt, "alternate", lengths, exact, note, stride
    if lengths["as-drawn"] - lengths["shortest"] < MIN_SAVING_M:
        return drawn, "as-drawn", lengths, exact, "the drawn order is already the shortest", stride
    return short, "shortest", lengths, exact, note, stride


def _entry_exit(mission, lane_set, frame):
    """The pose the set is entered from and the point it leaves to (None where none)."""
    items = mission.items
    start, stop = lane_set.region
    pos = []
    for j in range(start - 1, -1, -1):
        it = items[j]
        if it.is_nav:
            p = _position_of(mission, j)
            if p is None:
                break
            pos.append(p)
            if len(pos) == 2:
                break
    entry = None
    if pos:
        pts = [np.array(frame.geodetic_to_enu([a], [b], [0.0])[:2]).ravel() for a, b in pos]
        h = None
        if len(pts) == 2 and math.hypot(*(pts[0] - pts[1])) > 1e-6:
            d = pts[0] - pts[1]
            h = math.atan2(d[1], d[0])
        entry = (pts[0], h)
    exit_point = None
    for j in range(stop, len(items)):
        it = items[j]
        if it.is_nav:
            p = _position_of(mission, j)
            if p is not None:
                exit_point = np.array(frame.geodetic_to_enu([p[0]], [p[1]], [0.0])[:2]).ravel()
            break
    return entry, exit_point


def _position_of(mission, j):
    """(lat, lon) the aircraft flies to for nav item ``j``: its own, home for an RTL or a takeoff."""
    it = mission.items[j]
    home = mission.home
    if it.command in (NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF) and home is not None and it is not home:
        if not (home.lat_deg == 0.0 and home.lon_deg == 0.0):
            return home.lat_deg, home.lon_deg
        return None
    if it.has_position and math.isfinite(it.lat_deg) and math.isfinite(it.lon_deg):
        return it.lat_deg, it.lon_deg
    return None


def order_lanes(mission: Mission, turn_radius_m: float, order: str = "as-drawn", frame=None) -> LaneOrderResult:
    """The mission with its survey lanes flown in ``order`` (see the module doc).

    Parameters
    ----------
    mission : Mission
    turn_radius_m : float
        Planning turn radius (m): what a long leg is, what "under two turn radii" means and
        the radius of the turns the orders are compared at.
    order : {"as-drawn", "alternate", "shortest"}
    frame : LocalFrame, optional

    Returns
    -------
    LaneOrderResult
        ``.mission is mission`` when no set is reordered.

    Raises
    ------
    InputError
        Unknown order, or a radius that is not a positive number.
    """
    if order not in LANE_ORDERS:
        raise InputError(f"lane order must be one of {', '.join(LANE_ORDERS)}, got {order!r}")
    R = float(turn_radius_m)
    if frame is None and len(mission.items):
        from uavspline.mission.geo import frame_for_mission
        try:
            frame = frame_for_mission(mission)
        except InputError:
            frame = None
    sets = recognise_lanes(mission, R, frame) if frame is not None else ()
    flown, orders, lengths, exacts, notes, strides = [], [], [], [], [], []
    for s in sets:
        st, name, lens, exact, note, stride = _plan_set(mission, s, frame, R, order)
        strides.append(stride)
        if name != "as-drawn":
            note = _blocked(mission, s) or note
            if note:
                st, name = [2 * i for i in range(len(s.lanes))], "as-drawn"
        flown.append(tuple((x // 2, bool(x % 2)) for x in st))
        orders.append(name)
        lengths.append(lens)
        exacts.append(exact)
        notes.append(note)
    n_items = len(mission.items)
    if all(o == "as-drawn" for o in orders):
        return LaneOrderResult(mission, tuple(sets), tuple(flown), tuple(orders), tuple(lengths), tuple(exacts),
                               tuple(notes), np.arange(n_items), order, R, tuple(strides))
    new, origin = _reassemble(mission, sets, flown, orders)
    return LaneOrderResult(new, tuple(sets), tuple(flown), tuple(orders), tuple(lengths), tuple(exacts),
                           tuple(notes), origin, order, R, tuple(strides))


def _blocked(mission: Mission, s: LaneSet) -> str:
    """Why set ``s`` cannot be reordered ("" when it can)."""
    from uavspline.mission.runs import jump_targets

    start, stop = s.region
    dropped = {j for b in s.between for j in b if mission.items[j].is_nav}
    for t in sorted(jump_targets(mission)):
        if t in dropped:
            return f"a DO_JUMP targets connector item {mission.items[t].seq}: the lanes are flown as drawn"
    return ""


def _block_parts(mission: Mission, ln: Lane, skip=frozenset()):
    """A lane's block as drawn: (lead-in, lane, lead-out), each a list of (node, DO group) with
    the group the item indices after the node up to the next one (commands in ``skip`` left out)."""
    items = mission.items
    nodes = list(ln.nodes)
    stops = nodes[1:] + [ln.block[1]]
    pairs = [(a, [j for j in range(a + 1, b) if items[j].command not in skip]) for a, b in zip(nodes, stops)]
    i0, i1 = nodes.index(ln.first), nodes.index(ln.last)
    return pairs[:i0], pairs[i0:i1 + 1], pairs[i1 + 1:]


def _flown_block(mission: Mission, ln: Lane, reverse: bool, skip=frozenset()) -> list:
    """The item indices of a lane's block in flight order.

    Reversed, the waypoints are flown the other way and every DO group keeps its role: the
    lane's groups their rank along the lane (what ran at the lane's first waypoint runs at its
    new first waypoint: the camera still starts where the lane starts), the lead-in's groups
    (counted from the lane) go with the new lead-in's waypoints, the lead-out's with the new
    lead-out's; groups without a waypoint of their own there run from the one before the lane
    (lead-in) or after the last waypoint (lead-out), as they did.
    """
    pre, core, post = _block_parts(mission, ln, skip)
    if not reverse:
        return [j for node, g in pre + core + post for j in [node] + g]
    out = []
    lead_nodes = [node for node, _ in post][::-1]     # flown before the lane
    lead_groups = [g for _, g in pre]                  # drawn lead-in groups, in flight order
    k = len(lead_groups) - len(lead_nodes)
    for g in lead_groups[:max(k, 0)]:                  # no waypoint of their own: before the lane
        out.extend(g)
    for i, node in enumerate(lead_nodes):
        out.append(node)
        gi = i + k
        if gi >= 0:
            out.extend(lead_groups[gi])
    for (node, _), (_, g) in zip(core[::-1], core):
        out.append(node)
        out.extend(g)
    tail_nodes = [node for node, _ in pre][::-1]       # flown after the lane
    tail_groups = [g for _, g in post]
    for i, node in enumerate(tail_nodes):
        out.append(node)
        if i < len(tail_groups):
            out.extend(tail_groups[i])
    for g in tail_groups[len(tail_nodes):]:
        out.extend(g)
    return out


def _camera_by_role(mission: Mission, ln: Lane) -> tuple:
    """The camera items of a drawn block: (at the lane's start, along it by rank, at its end)."""
    cams = lambda g: [j for j in g if mission.items[j].command in CAMERA_COMMANDS]
    pre, core, post = _block_parts(mission, ln)
    start = [j for _, g in pre for j in cams(g)] + cams(core[0][1])
    end = cams(core[-1][1]) + [j for _, g in post for j in cams(g)]
    return start, [cams(g) for _, g in core[1:-1]], end


def _with_slot_camera(mission: Mission, ln: Lane, reverse: bool, slot) -> list:
    """A lane's block in flight order without its own camera items, with the camera items of the
    drawn block at its place in the order (``slot``: :func:`_camera_by_role`) after its flown
    first waypoint, its interior waypoints by rank, and its flown last waypoint."""
    seq = _flown_block(mission, ln, reverse, skip=CAMERA_COMMANDS)
    start, middle, end = slot
    core = list(ln.nodes[ln.nodes.index(ln.first):ln.nodes.index(ln.last) + 1])
    flown_core = core[::-1] if reverse else core
    extra = {flown_core[0]: list(start)}
    for r, g in enumerate(middle):
        extra.setdefault(flown_core[min(r + 1, len(flown_core) - 1)], []).extend(g)
    extra.setdefault(flown_core[-1], []).extend(end)
    out = []
    for j in seq:
        out.append(j)
        if j in extra and mission.items[j].is_nav:
            out.extend(extra.pop(j))
    return out


def _reassemble(mission: Mission, sets, flown, orders):
    items = mission.items
    origin = []
    replace_at = {s.region[0]: (s, f) for s, f, o in zip(sets, flown, orders) if o != "as-drawn"}
    region_first = {}  # old region start -> new index of the set's first item
    i = 0
    while i < len(items):
        if i not in replace_at:
            origin.append(i)
            i += 1
            continue
        s, f = replace_at[i]
        region_first[i] = len(origin)
        n = len(s.lanes)
        # camera items that start and stop the camera for the whole set stay in their place in
        # the order: those of the k-th drawn lane go with the k-th lane flown
        slots = None if s.per_lane_camera else [_camera_by_role(mission, ln) for ln in s.lanes]
        for pos, (lane_i, rev) in enumerate(f):
            ln = s.lanes[lane_i]
            origin.extend(_flown_block(mission, ln, rev) if slots is None
                          else _with_slot_camera(mission, ln, rev, slots[pos]))
            if pos + 1 < n:
                origin.extend(j for j in s.between[pos] if not items[j].is_nav)
        i = s.region[1]
    origin_arr = np.asarray(origin, dtype=int)
    new_index = np.full(len(items), -1, dtype=int)
    new_index[origin_arr] = np.arange(len(origin_arr))
    for old, new in region_first.items():
        new_index[old] = new  # a jump to the set's start flies the set from its new first lane
    from dataclasses import replace
    out = []
    for k, j in enumerate(origin):
        it = items[j]
        if it.command == DO_JUMP and math.isfinite(it.param1):
            t = int(round(it.param1))
            if 0 <= t < len(items) and new_index[t] >= 0:
                it = replace(it, param1=float(new_index[t]))
        out.append(it.with_seq(k))
    return Mission(items=tuple(out), has_home=mission.has_home, meta=dict(mission.meta)), origin_arr
