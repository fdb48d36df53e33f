"""Outside turns: U-turns too tight for the segment method, flown as bulbs beyond the lanes.

The segment method keeps the curve inside the convex hull of its control polygon. Two sharp
corners joined by a leg much shorter than the turn diameter (a survey U-turn between lanes
50-100 m apart) cannot be eased there: the bounding loop cuts across the turn, deletes
vertices, and the path loses the lanes. A fixed-wing aircraft flies such a turn *outside*:
along the lane through its end waypoint, a bulb (teardrop) turn beyond it, and into the next
lane at its first waypoint, along that lane.

This module rewrites the run's polygon before smoothing: every original vertex stays, and
between the vertices of a tight group it inserts the tangent polygon of a Dubins path (the
shortest of LSL, RSR, LSR, RSL, RLR, LRL) between the group's poses. The segment method then
rounds that polygon into a curve within about 1 % of the planned radius of the planned turn.

Why the planning radius is about twice the turn radius
------------------------------------------------------
The curve has zero curvature at every leg midpoint (the segment method's construction), so
along a polygon that turns by ``delta`` per vertex its curvature oscillates between 0 and a
peak of ``2 / (rho cos(delta / 2))`` for the tangent polygon of a circle of radius ``rho``
(``corner_room``'s formula with ``alpha = pi - delta``). For that peak to stay at ``k_max``
the planned circle must have ``rho = 2 / (k_max cos(delta / 2))``: the aircraft banks up to its
limit and back to level once per vertex, and on average turns on about twice its radius.
After a first guess the radius is raised until the exact peak of every corner of the new
polygon (:func:`uavspline.geometry.corner.peak_curvature_exact`) is below ``k_max``, so the bounding
loop has nothing to delete.

Straight-to-arc transitions: a tangent point sits in the middle of a polygon leg. So that
every pose's waypoint is a vertex *and* its legs are equal, each pose is extended by
``e = rho tan(delta / 2)`` straight on both sides (the Dubins path runs between the extended
poses): the curve is then straight through the waypoint, along the pose's heading.

Where outside turns are used (the rule)
---------------------------------------
A *tight group* is a maximal chain of at least two consecutive interior corners (turn above
:data:`MIN_CORNER_TURN_DEG`), all turning the same way, joined by legs shorter than the
planned turn diameter ``2 rho``, whose turns add up to at least :data:`MIN_GROUP_TURN_DEG`.
It is turned outside when the segment method, run on the group and its two neighbours,
leaves one of the group's waypoints more than :data:`CUT_TURN_RADII` turn radii away (it cuts
across the turn). Each group becomes the poses: first vertex along its incoming leg, last
vertex along its outgoing leg, vertices between along the bisector of their legs; consecutive
poses are joined by Dubins paths. Gentle groups keep the inside solution.

Single sharp corners and zigzags: an interior corner in no group that turns at least
:data:`MIN_SINGLE_TURN_DEG` (a cheap vectorised pre-filter: below it an isolated corner's inside
solution stays within a turn radius of its waypoint) gets the same check, in the same bounding
call, with its two neighbours. When it is cut by more than :data:`CUT_TURN_RADII` turn radii,
the curve passes its waypoint straight along the *incoming* leg and then flies the shortest
Dubins path onto the outgoing leg that joins it earliest (searched along the leg, leaving the
next corner its room, or running up to the next vertex when that one is passed along this leg
too), then follows the leg (:func:`_plan_single`). Why the incoming heading and not the
bisector: the leg is flown up to the waypoint as drawn (what an autopilot does flying over a
waypoint), and the turn needs no S-bend before it; a bisector pose at a near-180 degree hairpin is
perpendicular to both legs and needs a reversal of curvature on each side. Consecutive cut
corners turning the same way on a leg too short for both form one group (planned as above).

Pure numpy: arrays in, arrays out, no I/O.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from uavspline.errors import InputError
from uavspline.geometry import TURN_MODES  # defined with the package (a light import), named here too

__all__ = ["OutsideTurn", "TurnsResult", "plan_outside_turns", "turns_by_node", "dubins_shortest",
           "dubins_points", "planned_dubins", "with_reversal_straights", "hull_excursion_m",
           "ConvexHullDistance", "TURN_MODES"]

#: Largest turn between two vertices of a planned arc's polygon (degrees).
STEP_DEG = 22.5
#: Interior vertices turning less than this are not corners (degrees).
MIN_CORNER_TURN_DEG = 5.0
#: A group must turn at least this much in total to be a U-turn (degrees).
MIN_GROUP_TURN_DEG = 120.0
#: Groups are not merged beyond this total turn (degrees): a lane between two U-turns
#: separates them.
MAX_GROUP_TURN_DEG = 200.0
#: A group is turned outside when the inside solution misses one of its waypoints by more
#: than this many turn radii.
CUT_TURN_RADII = 1.0
#: Single corners (and corners of zigzags) turning at least this much are candidates for an
#: outside turn of their own (degrees): an isolated corner turning less is rounded inside
#: within one turn radius of its waypoint even with all the room it wants (0.99 R at 100
#: degrees, 2.1 R at 120, 9.4 R at 150), so the exact check is only run on these.
MIN_SINGLE_TURN_DEG = 100.0
#: Join distances tried along the leg after a single corner's turn, per planning radius.
_JOIN_STEPS_PER_RADIUS = 8
#: ... after a first pass at this many per planning radius.
_JOIN_COARSE_PER_RADIUS = 2
#: The join after a single corner is searched this many planning radii along the leg at most.
_JOIN_MAX_RADII = 8.0
#: Vertices of a single corner's turn that turn less than this are dropped (radians).
_SLIVER_RAD = math.radians(1.0)
#: Straight lead-in flown along each lane before its first waypoint, after an outside turn
#: (turn radii): guidance coming off the turn's arc settles on the lane line over about
#: this distance (survey planners call it the turnaround distance).
LEAD_IN_TURN_RADII = 1.0
#: Straight flown between the opposite arcs of a bulb (turn radii; see
#: :func:`with_reversal_straights`): the guidance settles from one bank to the other there.
#: Measured with the flight model (22 m/s, 30 deg, ArduPlane defaults, R = 85.5 m), p95 of
#: CMAC-grid / survey-short-lanes for 0, 1, 2, 3 radii: 4.8 / 4.9, 4.1 / 4.0, 3.5 / 3.4,
#: 3.3 / 3.2 m; 2 radii add 4 % to their length.
REVERSAL_STRAIGHT_TURN_RADII = 2.0
#: Margin on the planning radius over the exact-peak requirement.
RADIUS_MARGIN = 1.02
_RADIUS_ITERATIONS = 8
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class OutsideTurn:
    """One group of corners turned outside.

    Attributes
    ----------
    first_index, last_index : int
        Original vertices of the run where the turn starts (along the incoming leg) and ends
        (along the outgoing leg).
    words : tuple of str
        Dubins word of each piece between consecutive poses (e.g. ``("RLR",)``).
    radius_m : float
        Planning radius of the arcs (m).
    length_m : float
        Length of the planned path from the first to the last vertex (m).
    inside_miss_m : float
        How far the inside solution would have missed the group's waypoints (m), at most the
        distance to the farthest waypoint of the group and its neighbours (a collapsed turn).
    excursion_m : float
        Largest distance from the planned path to the convex hull of the run's waypoints (m).
    planned_en : ndarray (k, 2)
        The planned path from the first to the last vertex, sampled every tenth of a radius
        or closer (m).
    join_index : int or None
        For a single corner's turn (``first_index == last_index``): position in the polygon
        it was planned on (:attr:`TurnsResult.points`) of the vertex where the curve is back
        on the outgoing leg, so the turn can be told from the next corner; None for a group
        (its last vertex is passed along the outgoing leg).
    """

    first_index: int
    last_index: int
    words: tuple
    radius_m: float
    length_m: float
    inside_miss_m: float
    excursion_m: float
    planned_en: np.ndarray = dataclasses.field(repr=False, compare=False, default=None)
    join_index: int | None = None


@dataclass(frozen=True)
class TurnsResult:
    """Result of :func:`plan_outside_turns`.

    Attributes
    ----------
    points : ndarray (m, 2)
        The polygon with the turns' vertices inserted (m).
    index : ndarray (n,)
        Position of each original vertex in ``points``.
    turns : tuple of OutsideTurn
    """

    points: np.ndarray
    index: np.ndarray
    turns: tuple


# --------------------------------------------------------------------------- Dubins paths

def _mod2pi(a):
    return a - _TWO_PI * math.floor(a / _TWO_PI)


def _advance(x, y, th, kind, length, rho):
    """Pose after flying ``length`` metres of segment ``kind`` ('L', 'R', 'S')."""
    if kind == "S":
        return x + length * math.cos(th), y + length * math.sin(th), th
    phi = length / rho
    if kind == "L":
        return (x + rho * (math.sin(th + phi) - math.sin(th)),
                y - rho * (math.cos(th + phi) - math.cos(th)), th + phi)
    return (x - rho * (math.sin(th - phi) - math.sin(th)),
            y + rho * (math.cos(th - phi) - math.cos(th)), th - phi)


def _words(d, a, b):
    """Normalised (radius 1) Dubins candidates: word -> (t, p, q), LaValle's notation."""
    sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
    cab = math.cos(a - b)
    out = {}
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
    if p2 >= 0:
        t1 = math.atan2(cb - ca, d + sa - sb)
        out["LSL"] = (_mod2pi(t1 - a), math.sqrt(p2), _mod2pi(b - t1))
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
    if p2 >= 0:
        t1 = math.atan2(ca - cb, d - sa + sb)
        out["RSR"] = (_mod2pi(a - t1), math.sqrt(p2), _mod2pi(t1 - b))
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out["LSR"] = (_mod2pi(t2 - a), p, _mod2pi(t2 - b))
    p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out["RSL"] = (_mod2pi(a - t2), p, _mod2pi(b - t2))
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
    if abs(c) <= 1.0:
        phi = math.atan2(ca - cb, d - sa + sb)
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(a - phi + p / 2.0)
        out["RLR"] = (t, p, _mod2pi(a - b - t + p))
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) <= 1.0:
        phi = math.atan2(ca - cb, d + sa - sb)
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(-a - phi + p / 2.0)
        out["LRL"] = (t, p, _mod2pi(b - a - t + p))
    return out


def dubins_shortest(start, end, radius_m: float, words=None):
    """The shortest Dubins path between two poses.

    Parameters
    ----------
    start, end : (x_m, y_m, heading_rad)
        Poses; heading counter-clockwise from the x (east) axis.
    radius_m : float
        Turn radius of the arcs (m), > 0.
    words : iterable of str, optional
        The words to choose from (default: all six).

    Returns
    -------
    word : str
        Three letters of L (left arc), S (straight), R (right arc).
    segments : tuple of (str, float)
        Each segment's kind and length (m).

    Every candidate is checked by flying it: the end pose must be met within 1e-6 radius
    (so a wrong closed form cannot slip through).

    Examples
    --------
    >>> w, seg = dubins_shortest((0, 0, 0), (0, 20, math.pi), 10.0)
    >>> w, [round(L, 6) for _, L in seg]
    ('LSL', [31.415927, 0.0, 0.0])
    """
    x0, y0, th0 = map(float, start)
    x1, y1, th1 = map(float, end)
    rho = float(radius_m)
    if not (math.isfinite(rho) and rho > 0):
        raise InputError(f"radius_m must be a positive number, got {radius_m}")
    dx, dy = (x1 - x0) / rho, (y1 - y0) / rho
    d = math.hypot(dx, dy)
    phi = math.atan2(dy, dx) if d > 0 else 0.0
    a, b = _mod2pi(th0 - phi), _mod2pi(th1 - phi)
    best = None
    allowed = None if words is None else frozenset(words)
    for word, (t, p, q) in _words(d, a, b).items():
        if allowed is not None and word not in allowed:
            continue
        k0, k1, k2 = word
        L0, L1, L2 = max(0.0, t * rho), max(0.0, p * rho), max(0.0, q * rho)  # no -1e-323 (denormal headings)
        x, y, th = _advance(x0, y0, th0, k0, L0, rho)
        x, y, th = _advance(x, y, th, k1, L1, rho)
        x, y, th = _advance(x, y, th, k2, L2, rho)
        err = math.hypot(x - x1, y - y1) + rho * abs(math.remainder(th - th1, _TWO_PI))
        if err > 1e-6 * rho:
            continue
        segs = ((k0, L0), (k1, L1), (k2, L2))
        total = sum((L0, L1, L2))
        if best is None or total < best[0] - 1e-9 * rho:
            best = (total, word, segs)
    if best is None and allowed is not None:
        raise InputError(f"no Dubins path of the words {sorted(allowed)} from {start} to {end} "
                         f"with radius {rho}")
    if best is None:  # cannot happen for a valid pair of poses; the checks above are the arbiter
        raise InputError(f"no Dubins path found from {start} to {end} with radius {rho}")
    return best[1], best[2]


def dubins_points(start, segments, radius_m: float, step_m: float) -> np.ndarray:
    """Points (k, 2) along a Dubins path every ``step_m`` metres or less, ends included.

    Each point is :func:`_advance` from the segment's start, its arithmetic written out with
    the start's sine and cosine taken once per segment (the same operations, so the same
    bits), into one flat list (an array of pairs is twice as slow to convert).
    """
    x, y, th = (float(v) for v in start)
    rho = radius_m
    sin, cos = math.sin, math.cos
    flat = [x, y]
    add = flat.extend
    for kind, L in segments:
        n = max(1, int(math.ceil(L / step_m)))
        st, ct = sin(th), cos(th)
        if kind == "S":
            for i in range(1, n + 1):
                length = L * i / n
                add((x + length * ct, y + length * st))
        elif kind == "L":
            for i in range(1, n + 1):
                phi = L * i / n / rho
                add((x + rho * (sin(th + phi) - st), y - rho * (cos(th + phi) - ct)))
        else:
            for i in range(1, n + 1):
                phi = L * i / n / rho
                add((x - rho * (sin(th - phi) - st), y + rho * (cos(th - phi) - ct)))
        x, y, th = _advance(x, y, th, kind, L, rho)
    return np.array(flat, dtype=float).reshape(-1, 2)


def _centre(x, y, th, kind, rho):
    """Centre of the circle of radius ``rho`` an arc of ``kind`` ('L'/'R') from a pose turns on."""
    sgn = 1.0 if kind == "L" else -1.0
    return np.array([x - sgn * rho * math.sin(th), y + sgn * rho * math.cos(th)])


def with_reversal_straights(start, end, radius_m: float, word: str, segments, straight_m: float):
    """A CCC Dubins path (RLR, LRL) with a straight of ``straight_m`` between its arcs.

    On an RLR or LRL path the curvature reverses twice with no straight between: the aircraft
    rolls from one bank to the other at once, and the guidance, which steers towards a leg
    ahead, lags there. This path keeps the two outer circles and moves the middle one out until
    the internal tangents between it and each outer circle are ``straight_m`` long (centres
    ``sqrt(4 rho^2 + straight_m^2)`` apart), on the side of the CCC path's middle circle: five
    segments, e.g. R S L S R. Where that would make an outer arc wrap around (an asymmetric
    path whose first or last arc is short), that reversal gets the longest of 3/4, 1/2, 1/4 or
    none of the straight that does not, the other one all of it. Returns
    the segments, or None when ``word`` is not CCC or no variant turns as much as the CCC path
    (one that turns more adds a loop).
    """
    if word not in ("RLR", "LRL") or straight_m <= 0:
        return None
    rho = float(radius_m)
    x0, y0, th0 = (float(v) for v in start)
    x1, y1, th1 = (float(v) for v in end)
    outer, mid_kind = word[0], word[1]
    c1 = _centre(x0, y0, th0, outer, rho)
    c2 = _centre(x1, y1, th1, outer, rho)
    xm, ym, thm = _advance(x0, y0, th0, outer, segments[0][1], rho)
    c3_ccc = _centre(xm, ym, thm, mid_kind, rho)

    def turn(ss):
        return sum((L if k == "L" else -L if k == "R" else 0.0) for k, L in ss) / rho

    want = turn(segments)
    w_vec = c2 - c1
    w = float(np.hypot(*w_vec))
    if w <= 1e-9 * rho:
        return None
    ex = w_vec / w
    ey = np.array([-ex[1], ex[0]])
    def apart(x):  # centre distance for internal tangents of length x (x = 0: (almost) touching)
        return math.sqrt(4.0 * rho * rho + x * x) if x > 0 else 2.0 * rho * (1.0 + 1e-12)

    D = apart(straight_m)
    # both straights, else the longest of a few shorter ones on the side that would wrap
    variants = [(D, D)] + [v for f in (0.75, 0.5, 0.25, 0.0)
                           for v in ((apart(f * straight_m), D), (D, apart(f * straight_m)))]
    for d1, d2 in variants:
        # c3 at distance d1 from c1 and d2 from c2, on the side of the CCC middle circle
        x = (d1 * d1 - d2 * d2 + w * w) / (2.0 * w)
        h2 = d1 * d1 - x * x
        if h2 < 0:
            continue
        h = math.sqrt(h2)
        cands = [c1 + x * ex + h * ey, c1 + x * ex - h * ey]
        c3 = min(cands, key=lambda c: float(np.hypot(*(c - c3_ccc))))
        # a pose on the middle circle between its two tangent points: the far side from the
        # outer circles
        v = _unit(c3 - 0.5 * (c1 + c2))
        if v is None:
            continue
        pm = c3 + rho * v
        thm = math.atan2(v[1], v[0]) + (0.5 * math.pi if mid_kind == "L" else -0.5 * math.pi)
        pose_m = (float(pm[0]), float(pm[1]), thm)
        try:
            _, first = dubins_shortest(start, pose_m, rho, words=(outer + "S" + mid_kind,))
            _, second = dubins_shortest(pose_m, end, rho, words=(mid_kind + "S" + outer,))
        except InputError:
            continue
        segs = (first[0], first[1], (mid_kind, first[2][1] + second[0][1]), second[1], second[2])
        if abs(turn(segs) - want) <= 1e-6:
            return segs
    return None


def planned_dubins(start, end, radius_m: float, straight_m: float = 0.0):
    """The Dubins path a bulb flies between two poses: the shortest one, with straights of
    ``straight_m`` between its opposite arcs where it is CCC (:func:`with_reversal_straights`).

    Returns ``(word, segments)`` like :func:`dubins_shortest`; the word has five letters where
    the straights were added (e.g. ``"RSLSR"``).
    """
    word, segs = dubins_shortest(start, end, radius_m)
    alt = with_reversal_straights(start, end, radius_m, word, segs, straight_m)
    if alt is not None:
        return "".join(k for k, _ in alt), alt
    return word, segs


def _tangent_polygon(start, segments, rho, step_rad):
    """Vertices of the polygon tangent to a Dubins path: one per arc step of at most
    ``step_rad``, at the intersection of the tangents at the step's ends. Straight segments
    add none (their line is the common tangent of the arcs around them)."""
    x, y, th = (float(v) for v in start)
    out = []
    for kind, L in segments:
        if kind == "S":
            x, y, th = _advance(x, y, th, kind, L, rho)
            continue
        phi = L / rho
        if phi < 1e-9:
            continue
        n = max(1, int(math.ceil(phi / step_rad - 1e-9)))
        dl = L / n
        h = rho * math.tan(0.5 * phi / n)
        for _ in range(n):
            out.append((x + h * math.cos(th), y + h * math.sin(th)))
            x, y, th = _advance(x, y, th, kind, dl, rho)
    return out


# --------------------------------------------------------------------------- geometry helpers

def _corner_peaks(poly: np.ndarray) -> np.ndarray:
    """Exact peak curvature of each interior corner of the segment method's curve of ``poly``."""
    from uavspline.geometry.corner import peak_curvature_exact
    from uavspline.geometry.corner import corner_geometry

    if len(poly) < 3:
        return np.zeros(0)
    la, lc, alpha, ok = corner_geometry(poly)
    k = np.full(len(la), np.inf)
    k[ok] = peak_curvature_exact(la[ok], lc[ok] / la[ok], alpha[ok])[0]
    return k


def _unit(v):
    L = float(np.hypot(*v))
    return v / L if L > 0 else None


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p (m, 2) to the segment a-b (2,)."""
    ab = b - a
    L2 = float(ab @ ab)
    t = np.clip(((p - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
    d = p - a - t[:, None] * ab
    return np.hypot(d[:, 0], d[:, 1])


def hull_excursion_m(hull_points, points) -> np.ndarray:
    """Distance (m) from each of ``points`` (k, 2) to the convex hull of ``hull_points`` (n, 2)
    (0 inside it)."""
    return ConvexHullDistance(hull_points)(points)


class ConvexHullDistance:
    """:func:`hull_excursion_m` with the hull built once, for many point sets (every turn of a
    run is measured against the hull of all its waypoints)."""

    def __init__(self, hull_points):
        from scipy.spatial import ConvexHull, QhullError

        H = np.asarray(hull_points, dtype=float)
        self._eq = None
        try:
            hull = ConvexHull(H)
            self.ring = H[hull.vertices]
            self._eq = hull.equations
        except (QhullError, ValueError):  # fewer than 3 points, or all on a line: a segment
            d = H - H[0]
            far = H[int(np.argmax(np.hypot(d[:, 0], d[:, 1])))]
            e = far - H[0]
            proj = d @ e
            self.ring = np.array([H[int(np.argmin(proj))], H[int(np.argmax(proj))]])

    def __call__(self, points) -> np.ndarray:
        P = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(P) == 0:
            return np.zeros(0)
        if self._eq is not None:
            inside = np.all(P @ self._eq[:, :2].T + self._eq[:, 2] <= 1e-9, axis=1)
        else:
            inside = np.zeros(len(P), bool)
        dist = np.zeros(len(P))
        out = np.nonzero(~inside)[0]
        if out.size:  # only the points outside need their distance to the boundary
            Q = P[out]
            d = np.full(len(Q), np.inf)
            ring = self.ring
            for i in range(len(ring)):
                d = np.minimum(d, _segment_distance(Q, ring[i], ring[(i + 1) % len(ring)]))
            dist[out] = d
        return dist


# --------------------------------------------------------------------------- the planner

def _turn_angles(P: np.ndarray) -> np.ndarray:
    """Signed turn (rad, left positive) at each vertex; 0 at the ends and at repeated points."""
    n = len(P)
    tau = np.zeros(n)
    if n < 3:
        return tau
    d = np.diff(P, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    ell = np.hypot(d[:, 0], d[:, 1])
    t = np.remainder(h[1:] - h[:-1] + np.pi, _TWO_PI) - np.pi
    t[(ell[1:] == 0) | (ell[:-1] == 0)] = 0.0
    tau[1:-1] = t
    return tau


def _candidate_groups(P, tau, k_max, min_corner, min_total, max_total, room=None):
    """Groups (first, last vertex) of consecutive same-way corners joined by short legs.

    A leg is short when it cannot hold the corner rooms of its two corners
    (:func:`uavspline.geometry.corner.corner_room`). Short legs are merged shortest first, as long as
    the merged group turns at most ``max_total`` in all (so a lane between two U-turns, itself
    short for a coarse radius, never joins them into one group); groups turning at least
    ``min_total`` are kept.
    """
    from uavspline.geometry.corner import corner_room

    n = len(P)
    ell = np.hypot(*np.diff(P, axis=0).T)
    room = corner_room(P, k_max) if room is None else room
    corner = np.abs(tau) >= min_corner
    corner[0] = corner[-1] = False
    # legs i (1 <= i <= n - 3) joining two same-way corners that cannot hold both rooms,
    # shortest first (ties in order)
    i = np.arange(1, max(n - 2, 1))
    short = corner[i] & corner[i + 1] & (np.sign(tau[i]) == np.sign(tau[i + 1])) & (room[i] + room[i + 1] >= ell[i])
    i = i[short]
    legs = i[np.lexsort((i, ell[i]))].tolist()
    first = list(range(n))  # group of each vertex, as [first, last] ranges (lists: the loop
    last = list(range(n))   # indexes them one at a time)
    total = {}  # |turn| of every range a merge made (each final group is one of them)
    for i in legs:
        a, b = first[i], last[i + 1]
        turn = abs(tau[a:b + 1].sum())
        if turn > max_total:
            continue
        first[a:b + 1] = [a] * (b + 1 - a)
        last[a:b + 1] = [b] * (b + 1 - a)
        total[(a, b)] = turn
    # the ranges still current are the groups (vertices alone are none), in order
    return [(a, b) for (a, b), turn in sorted(total.items())
            if first[a] == a and last[a] == b and turn >= min_total]


def _inside_misses_each(P, groups, k_max):
    """:func:`_inside_misses` one group at a time (the reference the batched one must match)."""
    from uavspline.geometry.corner import subdivide_for_corners
    from uavspline.geometry.smooth import smooth_polyline

    out = []
    for a, b in groups:
        lo, hi = max(a - 1, 0), min(b + 1, len(P) - 1)
        poly, _ = subdivide_for_corners(P[lo:hi + 1], k_max)
        q = smooth_polyline(poly, k_max).curve(np.linspace(0.0, 1.0, max(16, 40 * len(poly)) + 1))
        d = np.hypot(q[None, :, 0] - P[a:b + 1, None, 0], q[None, :, 1] - P[a:b + 1, None, 1])
        out.append(float(d.min(axis=1).max()))
    return out


def _rot(h):
    """Rotation matrix taking unit vector ``h`` to +x (row vectors: ``p @ M``)."""
    c, s_ = h
    return np.array([[c, -s_], [s_, c]])


def _inside_misses(P, groups, k_max, room=None):
    """For each group, how far the segment method's curve of the group and its two neighbours
    (the inside solution this module replaces) misses the group's waypoints (m).

    Local on purpose: on the whole run a cut turn can take its neighbours' vertices with it and
    leave a straight line that passes near a waypoint by accident. The local polygons are
    bounded in one call: each is rotated so its first leg points along +x and placed far along
    x from the others, joined by straight extensions of its end legs and connectors of legs
    ``D`` (far longer than the turn radius and the polygons) turning 90 degrees at most, so no
    connector corner needs bounding and no piece of curve comes near another group. The curve
    of each piece is then what its polygon alone gives (the bounding only looks at corners).

    Every per-group step works on all groups at once (flat arrays, one numpy call per group
    size), but the placement along x, a recurrence on a few Python floats per group; the
    values are those of a loop over the groups, bit for bit (checked in tests/test_turns.py).
    """
    from uavspline.geometry.bound import bound_polyline
    from uavspline.geometry.smooth import midpoint_curve

    if not groups:
        return []
    Q, n_q = _local_polygons(P, groups, k_max, room)
    q0 = np.concatenate([[0], np.cumsum(n_q)[:-1]])  # first row of each polygon in Q
    first_leg = Q[q0 + 1] - Q[q0]
    heading = first_leg / np.hypot(first_leg[:, 0], first_leg[:, 1])[:, None]  # _unit of each
    M = np.empty((len(groups), 2, 2))  # _rot of each heading
    M[:, 0, 0] = M[:, 1, 1] = heading[:, 0]
    M[:, 0, 1] = -heading[:, 1]
    M[:, 1, 0] = heading[:, 1]
    a = np.array([g[0] for g in groups], dtype=np.int64)
    n_w = np.array([g[1] for g in groups], dtype=np.int64) - a + 1
    w0 = np.concatenate([[0], np.cumsum(n_w)[:-1]])
    W = P[_ranges(a, n_w)]  # the groups' waypoints, one group after the other
    g_of_q = np.repeat(np.arange(len(groups)), n_q)
    g_of_w = np.repeat(np.arange(len(groups)), n_w)
    loc = _rotate_each(Q - Q[q0][g_of_q], n_q, q0, M)
    wp = _rotate_each(W - Q[q0][g_of_w], n_w, w0, M)
    # the local curve lies in the hull of its polygon: no waypoint is further from it than
    # from the polygon's farthest vertex (where a collapse in the batch ran into the
    # connectors, this caps it at what the group alone would give)
    caps = _farthest_flat(wp, n_w, loc, n_q).tolist()
    extent = float(np.abs(loc).max())
    D = max(100.0 / k_max, 3.0 * extent)
    # place the pieces one after the other (on Python floats: the same IEEE arithmetic as
    # on numpy scalars, without their overhead)
    tail = np.concatenate([loc[q0 + n_q - 2], loc[q0 + n_q - 1]], axis=1).tolist()
    offsets, connectors, n_conn = [], [[-D, 0.0]], [1]
    x0x, x0y = 0.0, 0.0
    hypot = np.hypot
    last = len(groups) - 1
    for i, (lpx, lpy, lqx, lqy) in enumerate(tail):
        offsets.append((x0x, x0y))
        # out along the last leg, then turn to +x in steps of at most 90 degrees
        px, py, qx, qy = lpx + x0x, lpy + x0y, lqx + x0x, lqy + x0y
        dx, dy = qx - px, qy - py
        ell = float(hypot(dx, dy))
        hx, hy = dx / ell, dy / ell
        pts = [(qx + D * hx, qy + D * hy)]
        ang = math.atan2(hy, hx)
        steps = int(math.ceil(abs(ang) / (0.5 * math.pi) - 1e-9))
        for j in range(1, steps + 1):
            a_j = ang * (1.0 - j / steps)
            x, y = pts[-1]
            pts.append((x + D * math.cos(a_j), y + D * math.sin(a_j)))
        lx, ly = pts[-1]
        if i < last:
            x0x, x0y = max(lx + D, x0x + 2.0 * extent + 5.0 * D), ly
        else:
            pts.append((lx + D, ly + 0.0))
        connectors += pts
        n_conn.append(len(pts))
    offsets = np.array(offsets)
    pieces = loc + offsets[g_of_q]
    wps = wp + offsets[g_of_w]
    # the batch: the start, then each piece followed by its connector
    n_conn = np.array(n_conn, dtype=np.int64)
    blocks = np.empty(2 * len(groups) + 1, dtype=np.int64)
    blocks[0::2] = n_conn
    blocks[1::2] = n_q
    is_piece = np.repeat(np.arange(blocks.size) % 2 == 1, blocks)
    batch = np.empty((int(blocks.sum()), 2))
    batch[is_piece] = pieces
    batch[~is_piece] = connectors
    piece_start = np.cumsum(blocks)[0::2][:-1]  # row of each piece's first vertex
    origin_xy = batch[0].copy()
    res = bound_polyline(batch - origin_xy, k_max)
    pts = res.points + origin_xy
    pts[0], pts[-1] = batch[0], batch[-1]
    spline = midpoint_curve(pts)
    n_span = 2 * len(pts) - 2
    orig = np.asarray(res.origin, dtype=float)
    s0 = piece_start.astype(float)
    s1 = (piece_start + n_q - 1).astype(float)
    j0 = np.searchsorted(orig, s0 - 0.5, side="left")
    j1 = np.searchsorted(orig, s1 + 0.5, side="right") - 1
    # every group's curve samples in one evaluation (de Boor point by point, as scipy: the
    # same values as one call per group), on the grids np.linspace would make
    lo = np.maximum(0.0, 2.0 * (j0 - 1) / n_span)
    hi = np.minimum(1.0, 2.0 * (j1 + 1) / n_span)
    n_u = np.maximum(16, 40 * (j1 - j0 + 3)) + 1
    curves = spline(_linspaces(lo, hi, n_u))
    worst = _farthest_flat(wps, n_w, curves, n_u, nearest=True)
    return [min(v, cap) for v, cap in zip(worst.tolist(), caps)]


def _ranges(first, count):
    """Concatenated ``arange(first[k], first[k] + count[k])`` of every k."""
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    return np.repeat(first - start, count) + np.arange(int(np.sum(count)))


def _rotate_each(X, sizes, starts, M):
    """``X[rows of k] @ M[k]`` for each block k of ``sizes`` rows of ``X`` (n, 2): one stacked
    matmul per block size (the same BLAS call per block as a matmul each, so the same bits)."""
    out = np.empty_like(X)
    for s in np.unique(sizes).tolist():
        k = np.flatnonzero(sizes == s)
        rows = starts[k][:, None] + np.arange(s)
        out[rows] = X[rows] @ M[k]
    return out


def _linspaces(lo, hi, num):
    """Concatenated ``np.linspace(lo[k], hi[k], num[k])`` of every k, the same operations
    (``arange * step + start``, the last value set to the end; num >= 2)."""
    div = (num - 1).astype(float)
    step = (hi - lo) / div
    i = (np.arange(int(num.sum())) - np.repeat(np.concatenate([[0], np.cumsum(num)[:-1]]), num)).astype(float)
    k = np.repeat(np.arange(len(num)), num)
    zero = step[k] == 0  # numpy's denormal case: y / div * delta
    y = np.where(zero, i / div[k] * (hi - lo)[k], i * step[k]) + lo[k]
    y[np.cumsum(num) - 1] = hi
    return y


def _farthest_flat(points, n_p, others, n_o, nearest=False):
    """Per group k: the largest distance from its ``n_p[k]`` rows of ``points`` to its
    ``n_o[k]`` rows of ``others`` (``nearest``: to the nearest of them, then the largest over
    its points); the blocks are consecutive, every one holds at least one row. One pass over
    all the groups' others per point rank (the groups' first points, their second, ...)."""
    n_p = np.asarray(n_p, dtype=np.int64)
    n_o = np.asarray(n_o, dtype=np.int64)
    p0 = np.concatenate([[0], np.cumsum(n_p)[:-1]])
    out = np.empty(len(n_p))
    for j in range(int(n_p.max())):
        has = n_p > j
        gs = np.flatnonzero(has)
        o = others if has.all() else others[np.repeat(has, n_o)]
        counts = n_o[gs]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        p = points[p0[gs] + j]
        dx = o[:, 0] - np.repeat(p[:, 0], counts)
        dy = o[:, 1] - np.repeat(p[:, 1], counts)
        per = _nearest_hypot(dx, dy, starts, counts) if nearest else np.maximum.reduceat(np.hypot(dx, dy), starts)
        out[gs] = per if j == 0 else np.maximum(out[gs], per)
    return out


#: Relative margin on squared distances that covers their rounding and hypot's (both a few
#: units in the last place: 1e-12 is a thousand times more).
_D2_MARGIN = 1e-12


def _nearest_hypot(dx, dy, starts, counts):
    """``np.minimum.reduceat(np.hypot(dx, dy), starts)`` (segments of ``counts`` >= 1), the
    same bits, with hypot (slow) evaluated only where it can be the minimum: where the squared
    distance is within :data:`_D2_MARGIN` of the segment's smallest one (a hypot no larger
    than the minimum's has a square no larger than the smallest square, up to rounding far
    below the margin)."""
    d2 = dx * dx + dy * dy
    if not np.all(np.isfinite(d2)):
        return np.minimum.reduceat(np.hypot(dx, dy), starts)
    m2 = np.minimum.reduceat(d2, starts)
    # the absolute term covers squares that underflow
    cand = np.flatnonzero(d2 <= np.repeat(m2 * (1.0 + _D2_MARGIN) + 1e-300, counts))
    h = np.hypot(dx[cand], dy[cand])
    seg = np.searchsorted(starts, cand, side="right") - 1  # every segment has a candidate
    first = np.flatnonzero(np.concatenate([[True], seg[1:] != seg[:-1]]))
    return np.minimum.reduceat(h, first)


def _local_polygons(P, groups, k_max, room=None):
    """``subdivide_for_corners(P[lo:hi + 1], k_max)[0]`` for every group (lo, hi: the vertices
    before its first and after its last), all at once: the interior vertices' rooms are those
    of the whole polygon (the same three points give the same bits) and each piece's two ends
    get none, as in a call per piece. Returns the pieces one after the other in one array
    (m, 2), and the number of rows of each."""
    from uavspline.geometry.corner import corner_room

    n = len(P)
    lo = np.array([max(a - 1, 0) for a, _ in groups], dtype=np.int64)
    hi = np.array([min(b + 1, n - 1) for _, b in groups], dtype=np.int64)
    room = corner_room(P, k_max) if room is None else room
    n_legs = hi - lo
    # the legs of every piece, one after the other (global leg g runs from P[g] to P[g + 1])
    g = np.repeat(lo - np.concatenate([[0], np.cumsum(n_legs)[:-1]]), n_legs) + np.arange(int(n_legs.sum()))
    d = P[g + 1] - P[g]
    ell = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(ell[:, None] > 0, d / np.where(ell > 0, ell, 1.0)[:, None], 0.0)
    da = np.where(g == np.repeat(lo, n_legs), 0.0, room[g])  # a piece's first vertex is an end
    db = np.where(g + 1 == np.repeat(hi, n_legs), 0.0, room[g + 1])  # and so is its last
    # from here as in subdivide_for_corners
    fits = np.isfinite(da) & np.isfinite(db) & (da + db < ell * (1.0 - 1e-6))
    use_a = fits & (da > 0)
    use_b = fits & (db > 0)
    A = P[g] + np.where(np.isfinite(da), da, 0.0)[:, None] * u
    B = P[g + 1] - np.where(np.isfinite(db), db, 0.0)[:, None] * u
    mask = np.stack([np.ones(g.size, bool), use_a, use_b], axis=1)
    rows = np.stack([P[g], A, B], axis=1)[mask]
    ends = np.cumsum(np.add.reduceat(mask.sum(axis=1), np.concatenate([[0], np.cumsum(n_legs)[:-1]])))
    starts = np.concatenate([[0], ends[:-1]])
    sizes = ends - starts + 1  # each piece's rows, then its last vertex
    out = np.empty((int(sizes.sum()), 2))
    last = np.zeros(len(out), dtype=bool)
    last[np.cumsum(sizes) - 1] = True
    out[last] = P[hi]
    out[~last] = rows
    return out, sizes


def _group_poses(P, a, b):
    """Poses (point, unit heading) of the group's vertices: first along its incoming leg,
    last along its outgoing leg, the others along the bisector of their legs."""
    poses = []
    for i in range(a, b + 1):
        u_in = _unit(P[i] - P[i - 1])
        u_out = _unit(P[i + 1] - P[i])
        if i == a:
            h = u_in
        elif i == b:
            h = u_out
        else:
            h = _unit(u_in + u_out) if u_in is not None and u_out is not None else None
        if h is None:
            return None
        poses.append((P[i], h))
    return poses


def _plan_group(P, a, b, k_max, step_rad, lead_in_m, straight_m=0.0):
    """Vertices to insert after each original vertex a..b-1, and the planned path."""
    return _plan_groups(P, [(a, b)], k_max, step_rad, lead_in_m, straight_m)[0]


def _plan_groups(P, groups, k_max, step_rad, lead_in_m, straight_m=0.0):
    """:func:`_plan_group` of each group (a, b), their radius iterations in lockstep: the
    exact corner peaks of every group's trial polygon in one call per round
    (:func:`_corner_peaks_many`, the same values as a call per polygon)."""
    R = 1.0 / k_max
    out = [None] * len(groups)
    rho = {g: RADIUS_MARGIN * 2.0 * R / math.cos(0.5 * step_rad) for g in range(len(groups))}
    poses = {}  # each group's poses do not depend on the radius
    for _ in range(_RADIUS_ITERATIONS):
        trials = {}
        for g, r in rho.items():
            if g not in poses:
                poses[g] = _group_poses(P, *groups[g])
            trial = _group_trial(P, *groups[g], r, step_rad, lead_in_m, straight_m, poses=poses[g])
            if trial is not None:
                trials[g] = trial
        if not trials:
            break
        rho = {}
        worst_of = _corner_peaks_many([t[-1] for t in trials.values()])
        for (g, (inserts, words, r, length, paths, _)), worst in zip(trials.items(), worst_of):
            if worst <= k_max * (1.0 - 1e-3):
                # the planned path sampled only for the radius kept
                samples = [np.vstack([p0[None], dubins_points(start, segs, r, 0.1 * r), p1[None]])
                           for p0, start, segs, p1 in paths]
                out[g] = (inserts, tuple(words), r, length, np.concatenate(samples))
            else:
                rho[g] = r * (min(2.0, worst / k_max) * 1.005)  # as rho *= ... did
        if not rho:
            break
    return out


def _group_trial(P, a, b, rho, step_rad, lead_in_m, straight_m, poses=None):
    """One radius of :func:`_plan_groups`: the inserted vertices, words, radius, planned length,
    Dubins pieces and the local polygon whose corner peaks decide; None without poses
    (``poses``: the group's :func:`_group_poses`, when known)."""
    lo, hi = max(a - 1, 0), min(b + 1, len(P) - 1)
    e = rho * math.tan(0.5 * step_rad)
    # the extensions take at most a third of the lane before and half the lane after
    # (the lead-in matters more than the run-out)
    e_in = min(e, float(np.hypot(*(P[a] - P[a - 1]))) / 3.0)
    e_out = min(e + lead_in_m, float(np.hypot(*(P[b + 1] - P[b]))) / 2.0)
    if poses is None:
        poses = _group_poses(P, a, b)
    if poses is None:
        return None
    inserts, words, length, paths = [], [], 0.0, []
    for j in range(len(poses) - 1):
        (p0, h0), (p1, h1) = poses[j], poses[j + 1]
        ea = e_in if j == 0 else e
        eb = e_out if j == len(poses) - 2 else e
        s0 = p0 + ea * h0
        s1 = p1 - eb * h1
        start = (s0[0], s0[1], math.atan2(h0[1], h0[0]))
        end = (s1[0], s1[1], math.atan2(h1[1], h1[0]))
        word, segs = planned_dubins(start, end, rho, straight_m)
        verts = _tangent_polygon(start, segs, rho, step_rad)
        inserts.append(np.asarray(verts, dtype=float).reshape(-1, 2))
        words.append(word)
        length += ea + eb + sum(L for _, L in segs)
        paths.append((p0, start, segs, p1))
    local = [P[lo:a + 1]]
    for j, ins in enumerate(inserts):
        local.append(ins)
        local.append(P[a + j + 1:a + j + 2])
    local.append(P[b + 1:hi + 1])
    return inserts, words, rho, length, paths, np.concatenate(local)


def _corner_peaks_many(polys) -> list:
    """The largest :func:`_corner_peaks` of each polygon (0 without corners), all polygons'
    corners in one call (elementwise arithmetic: the same values as one call per polygon)."""
    from uavspline.geometry.corner import peak_curvature_exact

    sizes = np.array([len(p) for p in polys], dtype=np.int64)
    Q = np.concatenate(polys)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    n_corner = np.maximum(sizes - 2, 0)
    # the interior vertices of every polygon, and their neighbours (as corner_geometry)
    v = np.repeat(starts + 1, n_corner) + (np.arange(int(n_corner.sum()))
                                          - np.repeat(np.concatenate([[0], np.cumsum(n_corner)[:-1]]), n_corner))
    a = Q[v - 1] - Q[v]
    b = Q[v + 1] - Q[v]
    la = np.hypot(a[:, 0], a[:, 1])
    lb = np.hypot(b[:, 0], b[:, 1])
    ok = (la > 0) & (lb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cosang = np.where(ok, (a * b).sum(axis=1) / np.where(ok, la * lb, 1.0), -1.0)
    alpha = np.arccos(np.clip(cosang, -1.0, 1.0))
    k = np.full(la.size, np.inf)
    k[ok] = peak_curvature_exact(la[ok], lb[ok] / la[ok], alpha[ok])[0]
    out = []
    first = 0
    for c in n_corner.tolist():
        out.append(float(np.max(k[first:first + c])) if c else 0.0)
        first += c
    return out


def _single_candidates(tau, groups, min_turn):
    """Interior vertices turning at least ``min_turn`` (rad) that belong to no group: single
    sharp corners and the corners of zigzags (vectorised; the exact check runs on these only)."""
    mask = np.abs(tau) >= min_turn
    mask[0] = mask[-1] = False
    for a, b in groups:
        mask[a:b + 1] = False
    return np.flatnonzero(mask).tolist()


def _plan_single(V, p, q, room_next, k_max, step_rad, straight_m=0.0):
    """An outside turn at the single corner ``p`` (previous vertex ``V``, next ``q``).

    The curve passes ``p`` straight along the incoming leg and turns beyond it, along the
    shortest Dubins path onto the outgoing leg that joins it earliest (the join ``J`` is
    searched along the leg), then follows the leg, leaving ``room_next`` before ``q`` (the
    room an inside corner at ``q`` needs; 0 when ``q`` is itself passed along this leg: the
    next single corner, the first vertex of a group or the run's end). The planning radius is
    raised as in :func:`_plan_group` until every corner's exact peak is below ``k_max``; a
    CCC path (RLR, LRL) is flown with ``straight_m`` between its opposite arcs
    (:func:`planned_dubins`), as a group's bulb.

    Returns (vertices to insert after ``p``, Dubins word, radius, planned length from ``p``,
    planned path samples, whether the last vertex is a join before ``q``), or None when the
    leg is too short or no radius fits.
    """
    leg = q - p
    ell = float(np.hypot(*leg))
    u_in = _unit(p - V)
    if ell <= 0 or u_in is None:
        return None
    u_out = leg / ell
    th0 = math.atan2(u_in[1], u_in[0])
    th1 = math.atan2(u_out[1], u_out[0])
    rho = RADIUS_MARGIN * 2.0 / (k_max * math.cos(0.5 * step_rad))
    for _ in range(_RADIUS_ITERATIONS):
        e = rho * math.tan(0.5 * step_rad)
        d_max = ell - e - room_next
        if d_max < 0:
            return None
        s0 = p + e * u_in
        start = (s0[0], s0[1], th0)
        reach = min(d_max, _JOIN_MAX_RADII * rho)
        best = None

        def search(ds, best):
            for d in ds:
                J = p + d * u_out
                word, segs = dubins_shortest(start, (J[0], J[1], th1), rho)
                L = sum(s for _, s in segs)
                if best is None or L < best[0] - 1e-9 * rho:
                    best = (L, float(d), word, segs)
            return best

        # coarse (half a radius), then fine around the best (the Python work is per Dubins path)
        coarse = max(2, int(math.ceil(_JOIN_COARSE_PER_RADIUS * reach / rho)) + 1)
        best = search(np.linspace(0.0, reach, coarse), best)
        h = reach / (coarse - 1)
        fine = np.linspace(max(0.0, best[1] - h), min(reach, best[1] + h),
                           2 * int(_JOIN_STEPS_PER_RADIUS / _JOIN_COARSE_PER_RADIUS) + 1)
        best = search(fine, best)
        L, d, word, segs = best
        J = p + d * u_out
        # the join is chosen on the shortest paths; the one flown has straights between its
        # opposite arcs where it is CCC (as a group's bulb)
        word, segs = planned_dubins(start, (J[0], J[1], th1), rho, straight_m)
        L = sum(s for _, s in segs)
        verts = _tangent_polygon(start, segs, rho, step_rad)
        joined = d < ell - e - 1e-6 * rho
        # a vertex of a sliver of arc (a Dubins arc of a degree or so) is dropped: its tiny
        # corner room would put a subdivision point right next to it, a corner with a leg of
        # centimetres that the bounding then has to delete
        if len(verts) > 1:
            chain = np.vstack([p[None], np.asarray(verts, dtype=float), (J + e * u_out)[None]])
            slight = np.abs(_turn_angles(chain)[1:-1]) < _SLIVER_RAD
            verts = [v for v, s in zip(verts, slight) if not s]
        if joined:  # joins before q: straight on along the leg from J
            verts.append(tuple(J + e * u_out))
        ins = np.asarray(verts, dtype=float).reshape(-1, 2)
        peaks = _corner_peaks(np.vstack([V[None], p[None], ins, q[None]]))
        worst = float(np.max(peaks)) if peaks.size else 0.0
        if worst <= k_max * (1.0 - 1e-3):
            samples = np.vstack([p[None], dubins_points(start, segs, rho, 0.1 * rho), (J + e * u_out)[None]])
            return ins, word, rho, 2.0 * e + L, samples, joined
        rho *= min(2.0, worst / k_max) * 1.005
    return None


def plan_outside_turns(points, k_max: float, *, step_deg: float = STEP_DEG,
                       min_group_turn_deg: float = MIN_GROUP_TURN_DEG,
                       cut_turn_radii: float = CUT_TURN_RADII,
                       lead_in_turn_radii: float = LEAD_IN_TURN_RADII,
                       reversal_straight_turn_radii: float = None, fixed=None) -> TurnsResult:
    """Insert outside (bulb) turns where the segment method would cut across a tight group.

    Parameters
    ----------
    points : array_like (n, 2)
        The run's waypoints, local east/north metres.
    k_max : float
        Curvature bound (1/m); the turn radius is ``1 / k_max``.
    step_deg : float
        Largest turn between two inserted vertices (degrees).
    min_group_turn_deg : float
        Smallest total turn of a group turned outside (degrees).
    cut_turn_radii : float
        A group is turned outside when the inside solution misses one of its waypoints by
        more than this many turn radii.
    lead_in_turn_radii : float
        Straight flown along the next lane before its first waypoint (turn radii; at most a
        third of that lane).
    reversal_straight_turn_radii : float, optional
        Straight between a bulb's opposite arcs (turn radii; default
        :data:`REVERSAL_STRAIGHT_TURN_RADII`; 0 keeps the shortest Dubins path).
    fixed : array_like of bool (n,), optional
        Vertices of turns planned already (an end bulb's polygon): not corners of any group.

    Returns
    -------
    TurnsResult
        The new polygon (every original vertex kept, in order), the position of each
        original vertex in it, and the turns made (see the module docstring for the rule).

    Raises
    ------
    InputError
        Bad shape, non-finite values, ``k_max`` not a positive number.

    Examples
    --------
    >>> lanes = [[0, 600], [0, 0], [40, 0], [40, 600]]     # a U-turn 40 m wide
    >>> res = plan_outside_turns(lanes, k_max=1 / 50)
    >>> len(res.turns), res.index.tolist()[:2], len(res.points) > 4
    (1, [0, 1], True)
    """
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2:
        raise InputError(f"points must have shape (n, 2), got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError("points must be finite")
    k_max = float(k_max)
    if not (math.isfinite(k_max) and k_max > 0):
        raise InputError(f"k_max must be a positive number, got {k_max}")
    n = len(P)
    index = np.arange(n)
    if n < 3:
        return TurnsResult(P.copy(), index, ())
    step_rad = math.radians(step_deg)
    R = 1.0 / k_max
    tau = _turn_angles(P)
    if fixed is not None:
        # vertices of a turn planned already (an end bulb): flyable as they are, not corners
        tau = np.where(np.asarray(fixed, dtype=bool), 0.0, tau)
    from uavspline.geometry.corner import corner_room

    room = corner_room(P, k_max)  # of every vertex, for all the steps below
    groups = _candidate_groups(P, tau, k_max, math.radians(MIN_CORNER_TURN_DEG),
                               math.radians(min_group_turn_deg), math.radians(MAX_GROUP_TURN_DEG), room) \
        if n >= 4 else []
    singles = _single_candidates(tau, groups, math.radians(MIN_SINGLE_TURN_DEG))
    if not groups and not singles:
        return TurnsResult(P.copy(), index, ())
    # one bounding call checks every candidate, groups and single corners alike
    misses = _inside_misses(P, groups + [(c, c) for c in singles], k_max, room)
    inserts_after = {}
    turns = []
    planned = []
    if reversal_straight_turn_radii is None:
        reversal_straight_turn_radii = REVERSAL_STRAIGHT_TURN_RADII
    straight_m = reversal_straight_turn_radii * R
    cut = [(a, b, miss) for (a, b), miss in zip(groups, misses[:len(groups)]) if miss > cut_turn_radii * R]
    plans = _plan_groups(P, [(a, b) for a, b, _ in cut], k_max, step_rad, lead_in_turn_radii * R, straight_m)
    for (a, b, miss), plan in zip(cut, plans):
        if plan is None:
            continue
        ins, words, rho, length, samples = plan
        for j, v in enumerate(ins):
            inserts_after[a + j] = v
        planned.append((a, b, words, rho, length, miss, samples, None))
    # single corners after the groups: a corner's turn may run up to the next vertex when that
    # one is passed along the same leg (a group's first vertex, the next single corner)
    chosen = [(c, miss) for c, miss in zip(singles, misses[len(groups):]) if miss > cut_turn_radii * R]
    if chosen:
        ell = np.hypot(*np.diff(P, axis=0).T)
        # consecutive chosen corners turning the same way on a leg too short for both (a loop
        # drawn as two sharp corners) are one turn: a group from the first along its incoming
        # leg to the last along its outgoing leg, not a loop at each
        runs, rest = [], []
        for c, miss in chosen:
            if runs and runs[-1][1] == c - 1 and tau[c] * tau[c - 1] > 0 \
                    and room[c - 1] + room[c] >= ell[c - 1]:
                runs[-1][1] = c
                runs[-1][2] = max(runs[-1][2], miss)
            else:
                runs.append([c, c, miss])
        for a, b, miss in runs:
            plan = _plan_group(P, a, b, k_max, step_rad, lead_in_turn_radii * R, straight_m) if b > a else None
            if plan is None:
                rest.extend((c, miss) for c, miss in chosen if a <= c <= b)
                continue
            ins, words, rho, length, samples = plan
            for j, v in enumerate(ins):
                inserts_after[a + j] = v
            planned.append((a, b, words, rho, length, miss, samples, None))
        chosen = rest
        passed_along = {c for c, _ in chosen} | {p[0] for p in planned} | {n - 1}
        for c, miss in chosen:
            q = P[c + 1]
            room_next = 0.0 if c + 1 in passed_along else \
                min(float(room[c + 1]), 0.5 * float(np.hypot(*(q - P[c]))))
            V = inserts_after[c - 1][-1] if len(inserts_after.get(c - 1, ())) else P[c - 1]
            plan = _plan_single(V, P[c], q, room_next, k_max, step_rad, straight_m)
            if plan is None:
                continue
            ins, word, rho, length, samples, joined = plan
            inserts_after[c] = ins
            # the join: the last vertex inserted, or the next one when the turn runs up to it
            planned.append((c, c, (word,), rho, length, miss, samples, len(ins) if joined else None))
        planned.sort(key=lambda p: p[0])
    if not planned:
        return TurnsResult(P.copy(), index, ())
    # the original vertices in runs between the insertions (one slice per turn, not a row per
    # vertex); each vertex moves on by the vertices inserted before it
    after = sorted(inserts_after)
    added = np.zeros(n, dtype=np.int64)
    added[after] = [len(inserts_after[i]) for i in after]
    index = np.arange(n) + np.concatenate([[0], np.cumsum(added)[:-1]])
    rows, prev = [], 0
    for i in after:
        rows += [P[prev:i + 1], inserts_after[i]]
        prev = i + 1
    rows.append(P[prev:])
    out = np.concatenate(rows)
    hull = ConvexHullDistance(P)
    for a, b, words, rho, length, miss, samples, join in planned:
        exc = float(hull(samples).max())
        if a == b:
            join = int(index[a] + join) if join is not None else int(index[a + 1])
        turns.append(OutsideTurn(first_index=a, last_index=b, words=words, radius_m=rho,
                                 length_m=length, inside_miss_m=miss, excursion_m=exc,
                                 planned_en=samples, join_index=join))
    return TurnsResult(out, index, tuple(turns))


def turns_by_node(turns, node_index) -> tuple:
    """The turns with their vertex indices moved from a polygon to the nodes it holds.

    ``node_index`` (n,) is the position of each node in the polygon the turns were planned on
    (e.g. after :func:`uavspline.geometry.path.with_end_tangents` added a point); a turn starting or
    ending on an added point is credited to the node before / after it.
    """
    idx = np.asarray(node_index)
    out = []
    for t in turns:
        a = int(np.searchsorted(idx, t.first_index, side="right")) - 1
        b = int(np.searchsorted(idx, t.last_index, side="left"))
        out.append(dataclasses.replace(t, first_index=max(a, 0), last_index=min(b, len(idx) - 1)))
    return tuple(out)
