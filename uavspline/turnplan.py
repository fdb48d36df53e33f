"""Turns chosen for fidelity: a run's drawn legs planned as straights and arcs of one radius.

Each corner of a run gets the turn that keeps closest to what was drawn, then the whole run is
one G1 path of straights along the drawn legs and arcs of the planning radius ``R``
(:class:`uavspline.arcs.PlannedPath`), on which :func:`uavspline.arcs.spline_on_plan` lays the
C2 B-spline. The kinds of turn:

inside (fillet)
    The arc of radius R tangent to both legs, where it passes the waypoint within the pass
    distance (15 m, or the waypoint's acceptance radius param2 when smaller):
    ``R (1 / cos(tau / 2) - 1) <= pass``, tau the turn. It takes ``R tan(tau / 2)`` of each leg.
beyond
    A sharper corner is flown through its waypoint along the incoming leg, then turned
    towards the next leg at once and rejoined as early as the radius allows: an arc of
    ``tau + beta`` and an arc of ``beta`` back the other way, tangent to each other
    (``cos beta = cos^2(tau / 2)``); it rejoins the outgoing leg ``R (2 sin beta + sin tau)``
    after the waypoint, having left the drawn legs by at most R. (A hairpin: beta = 90 deg,
    a loop of one turn rejoining 2 R after the waypoint, at most 2 R out.)
grouped (racetracks, U-turns, lane ends)
    Corners whose turns do not fit on the leg between them (a circuit or lane spacing narrower
    than the turn) are one turn: flown through the first waypoint along its incoming leg, then
    the shortest Dubins path onto the line of the last corner's outgoing leg, joined a lead-in
    (:data:`LEAD_IN_TURN_RADII`) before the last waypoint, so that leg is flown along its line
    from its first waypoint. Survey lanes (parallel long legs joined by a short connector, the
    two corners turning the same way by about 180 degrees in all) are always grouped this way,
    so every lane is flown from its first to its last waypoint and the turns lie outside the
    area.
run ends
    A run that must end along a direction other than its last leg's (the first waypoint after
    a takeoff, a DO_JUMP's target: entered along the leg that follows) makes the turn onto that
    direction before its end: the shortest Dubins path from its last leg onto the line through
    the end, joined a lead-in before it. A run that must start along another direction (the
    climb-out) starts with it: a straight, then the shortest Dubins path onto the first leg's
    line, joined a lead-in before the first interior waypoint (or the run's end).

Pure numpy: arrays in, arrays out, no I/O.
"""
from __future__ import annotations

import math

import numpy as np

from uavspline.arcs import PathBuilder, PlannedPath, planning_radius_m
from uavspline.errors import InputError

__all__ = ["plan_run", "corner_kinds", "PASS_M", "LEAD_IN_TURN_RADII"]

#: A drawn waypoint must be passed within this distance (m), or its param2 when smaller.
PASS_M = 15.0
#: Straight flown along a leg before its first waypoint after a grouped turn or an approach
#: (turn radii): guidance coming off an arc settles on the line over about this distance.
LEAD_IN_TURN_RADII = 1.0
#: Turns below this are straight on (rad).
_STRAIGHT_RAD = 1e-6
#: A lane: a leg at least this many turn radii long ...
LANE_MIN_TURN_RADII = 4.0
#: ... joined to the next lane by a connector at most this fraction of the shorter lane ...
LANE_CONNECTOR_FRACTION = 0.5
#: ... the two corners adding up to 180 degrees within this (degrees).
LANE_TURN_TOLERANCE_DEG = 25.0

FILLET, BEYOND, BEFORE = 1, 2, 3


def _unit_rows(d):
    L = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(L[:, None] > 0, d / np.where(L > 0, L, 1.0)[:, None], 0.0)
    return u, L


def corner_kinds(points, radius_m: float, pass_m):
    """Per interior vertex: the signed turn (rad), the kind of turn, and how much of the incoming
    and outgoing legs it takes (m), each (n,) with zeros at the ends.

    ``pass_m`` (n,): the largest distance at which each waypoint may be passed (m).
    """
    P = np.asarray(points, dtype=float)
    n = len(P)
    tau = np.zeros(n)
    kind = np.zeros(n, dtype=np.int8)
    need_in = np.zeros(n)
    need_out = np.zeros(n)
    if n < 3:
        return tau, kind, need_in, need_out
    u, _ = _unit_rows(np.diff(P, axis=0))
    cross = u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0]
    dot = np.sum(u[:-1] * u[1:], axis=1)
    t = np.arctan2(cross, dot)
    tau[1:-1] = t
    a = np.abs(t)
    R = float(radius_m)
    half = 0.5 * a
    with np.errstate(divide="ignore", invalid="ignore"):
        miss = R * (1.0 / np.cos(half) - 1.0)
    fillet = (a > _STRAIGHT_RAD) & (miss <= np.asarray(pass_m, float)[1:-1])
    beyond = (a > _STRAIGHT_RAD) & ~fillet
    k = np.zeros(n - 2, dtype=np.int8)
    k[fillet] = FILLET
    k[beyond] = BEYOND
    kind[1:-1] = k
    tan_half = np.tan(np.where(fillet, half, 0.0))
    need_in[1:-1] = np.where(fillet, R * tan_half, 0.0)
    beta = np.arccos(np.clip(np.cos(half) ** 2, -1.0, 1.0))
    need_out[1:-1] = np.where(fillet, R * tan_half, np.where(beyond, R * (2.0 * np.sin(beta) + np.sin(a)), 0.0))
    return tau, kind, need_in, need_out


def _lanes(P, tau, R):
    """Vertices i where legs i-1 and i+1 are lanes joined by the connector leg i (i, i+1 a pair)."""
    n = len(P)
    out = []
    if n < 4:
        return out
    ell = np.hypot(*np.diff(P, axis=0).T)
    tol = math.radians(LANE_TURN_TOLERANCE_DEG)
    for i in range(1, n - 2):
        a, c = ell[i - 1], ell[i + 1]
        if min(a, c) < LANE_MIN_TURN_RADII * R or ell[i] > LANE_CONNECTOR_FRACTION * min(a, c):
            continue
        if tau[i] * tau[i + 1] <= 0 or abs(abs(tau[i] + tau[i + 1]) - math.pi) > tol:
            continue
        out.append(i)
    return out


def _heading(v) -> float:
    return math.atan2(v[1], v[0])


#: Lead-ins tried for a grouped turn (fractions of :data:`LEAD_IN_TURN_RADII`), longest first.
_LEAD_FRACTIONS = (1.0, 0.5, 0.25, 0.0)
#: A grouped turn's cost: its length in turn radii, plus this per turn radius it leaves the
#: drawn legs beyond two turn radii, less this per turn radius of lead-in.
_EXCURSION_COST = 4.0
_LEAD_BONUS = 0.5


def _group_turn(b: PathBuilder, end, d_end, leads, R, drawn):
    """The Dubins path from the builder's pose onto the line through ``end`` along ``d_end``,
    joined a lead-in before ``end``: of every word and lead-in tried, the one of least cost
    (its length, what it leaves the ``drawn`` polyline by beyond two turn radii, its lead-in)."""
    from uavspline.turns import _words, dubins_points, dubins_shortest

    h = _heading(d_end)
    best = None
    for li in leads:
        q = np.asarray(end, float) - li * np.asarray(d_end, float)
        for word in ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL"):
            try:
                _, segs = dubins_shortest((b.p[0], b.p[1], b.h), (q[0], q[1], h), R, words=(word,))
            except InputError:
                continue
            length = sum(s for _, s in segs)
            if best is not None and length / R - _LEAD_BONUS * li / R > best[0]:
                continue  # cannot beat the best even without excursion
            pts = dubins_points((b.p[0], b.p[1], b.h), segs, R, 0.1 * R)
            exc = float(_polyline_distance(pts, drawn).max())
            cost = length / R + _EXCURSION_COST * max(0.0, exc / R - 2.0) - _LEAD_BONUS * li / R
            if best is None or cost < best[0] - 1e-9:
                best = (cost, q, segs)
    b.dubins(best[2], R)
    b.p = best[1].copy()
    b.h = h


def _polyline_distance(Q, P):
    """Distance from each point of Q (k, 2) to the polyline P (m, 2)."""
    best = np.full(len(Q), np.inf)
    for a, c in zip(P[:-1], P[1:]):
        ab = c - a
        L2 = float(ab @ ab)
        t = np.clip(((Q - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(Q))
        d = Q - a - t[:, None] * ab
        best = np.minimum(best, np.hypot(d[:, 0], d[:, 1]))
    return best


def _dubins_onto(b: PathBuilder, target, heading, R):
    """The shortest Dubins path from the builder's pose to ``target`` along ``heading``."""
    from uavspline.turns import dubins_shortest

    _, segs = dubins_shortest((b.p[0], b.p[1], b.h), (target[0], target[1], heading), R)
    b.dubins(segs, R)
    # the end pose exactly (rounding of the arcs)
    b.p = np.asarray(target, dtype=float).copy()
    b.h = heading


_SEARCH_POINTS = 13


def _turn(d_in, d_out) -> float:
    """Signed turn (rad, left positive) from direction ``d_in`` to ``d_out``."""
    return math.atan2(d_in[0] * d_out[1] - d_in[1] * d_out[0], d_in[0] * d_out[0] + d_in[1] * d_out[1])


def _beyond_geometry(d_in, d_out, R):
    """(turn, beta, rejoin distance) of a beyond turn from ``d_in`` onto ``d_out``."""
    tau = _turn(d_in, d_out)
    a = abs(tau)
    beta = math.acos(min(1.0, math.cos(0.5 * a) ** 2))
    return tau, beta, R * (2.0 * math.sin(beta) + math.sin(a))


def _beyond(b: PathBuilder, at, d_in, d_out, R, line_point):
    """Through ``at`` along ``d_in``, an arc of ``tau + beta`` towards the turn and one of
    ``beta`` back, onto the line through ``line_point`` along ``d_out`` (module docstring)."""
    b.straight_to(at)
    tau, beta, rejoin = _beyond_geometry(d_in, d_out, R)
    sgn = 1.0 if tau > 0 else -1.0
    b.arc(sgn * (abs(tau) + beta), R)
    b.arc(-sgn * beta, R)
    # exactly on the line (the arcs' rounding); the rejoin is measured from ``at``
    off = np.asarray(at, float) - np.asarray(line_point, float)
    along = float(np.dot(off, d_out))
    b.p = np.asarray(line_point, float) + (along + rejoin) * np.asarray(d_out, float)
    b.h = _heading(d_out)


def _before(b: PathBuilder, end, d_in, d_out, R):
    """A beyond turn flown backwards: along ``d_in`` up to the rejoin distance before ``end``,
    then arcs of ``beta`` away from the turn and ``tau + beta`` towards it, arriving at ``end``
    along ``d_out``."""
    tau, beta, rejoin = _beyond_geometry(d_in, d_out, R)
    sgn = 1.0 if tau > 0 else -1.0
    b.straight_to(np.asarray(end, float) - rejoin * np.asarray(d_in, float))
    b.arc(-sgn * beta, R)
    b.arc(sgn * (abs(tau) + beta), R)
    b.p = np.asarray(end, float).copy()
    b.h = _heading(d_out)


def plan_run(points, k_max_1_m: float, *, start_tangent=None, end_tangent=None, pass_m=None,
             start_straight_m: float = 0.0, radius_m: float | None = None) -> PlannedPath:
    """The fidelity plan of one run (module docstring).

    Parameters
    ----------
    points : array_like (n, 2)
        The run's nodes, local east/north metres (consecutive nodes distinct).
    k_max_1_m : float
        Curvature bound (1/m); the plan's radius is :func:`uavspline.arcs.planning_radius_m`.
    start_tangent, end_tangent : array_like (2,), optional
        Directions the path must have at its first / last node (default: along the first /
        last leg).
    pass_m : array_like (n,), optional
        Largest distance at which each node may be passed (default :data:`PASS_M`).
    start_straight_m : float
        Straight flown along ``start_tangent`` first (a takeoff's climb-out).
    radius_m : float, optional
        Planning radius (default from ``k_max_1_m``).

    Returns
    -------
    PlannedPath
        With ``node_s_m``: the distance along the path of each node's closest point.
    """
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 2:
        raise InputError(f"points must have shape (n >= 2, 2), got {P.shape}")
    n = len(P)
    R = float(radius_m) if radius_m is not None else planning_radius_m(k_max_1_m)
    lead = LEAD_IN_TURN_RADII * R
    pm = np.full(n, PASS_M) if pass_m is None else np.minimum(np.asarray(pass_m, float), PASS_M)
    d = np.diff(P, axis=0)
    u, ell = _unit_rows(d)
    if not np.all(ell > 0):
        raise InputError("plan_run: consecutive nodes must be distinct")
    tau, kind, need_in, need_out = corner_kinds(P, R, pm)
    h0 = u[0] if start_tangent is None else np.asarray(start_tangent, float) / float(np.hypot(*start_tangent))
    h1 = u[-1] if end_tangent is None else np.asarray(end_tangent, float) / float(np.hypot(*end_tangent))
    start_turn = float(np.dot(h0, u[0])) < math.cos(math.radians(1.0))
    end_turn = float(np.dot(h1, u[-1])) < math.cos(math.radians(1.0))

    # groups: corners whose turns do not fit the leg between them, and survey lane ends
    join = np.zeros(max(n - 1, 0), dtype=bool)  # leg i joins vertex i and i+1 into one group
    lane_joins = []
    if n >= 4:
        for i in _lanes(P, tau, R):
            # a lane end: the next lane is entered along its line from its first waypoint,
            # the turn onto it made before that waypoint (a beyond turn flown backwards) where
            # the connector holds both turns, else one grouped turn
            _, _, before = _beyond_geometry(u[i], u[i + 1], R)
            if need_out[i] + before <= ell[i]:
                kind[i + 1] = BEFORE
                need_in[i + 1] = before
                need_out[i + 1] = 0.0
            else:
                lane_joins.append(i)
        inner = np.arange(1, n - 2)
        join[inner] = need_out[inner] + need_in[inner + 1] > ell[inner] * (1.0 - 1e-9)
        join[lane_joins] = True
    # a turn that does not fit its leg next to a run end is grouped with the end
    start_need = _beyond_geometry(h0, u[0], R)[2] if start_turn and start_straight_m <= 0 else 0.0
    end_need = _beyond_geometry(u[-1], h1, R)[2] if end_turn else 0.0
    if n >= 3:
        if need_in[1] + start_need > ell[0] * (1.0 - 1e-9) or (start_turn and start_straight_m > 0):
            join[0] = True
        if need_out[n - 2] + end_need > ell[-1] * (1.0 - 1e-9):
            join[n - 2] = True
    if n == 2 and (start_need + end_need + (start_straight_m if start_turn else 0.0) > ell[0] * (1.0 - 1e-9)
                   or (start_turn and start_straight_m > 0)):
        join[0] = True

    b = PathBuilder(P[0], _heading(h0))
    node_s = np.zeros(n)
    ranges = {}  # node -> (s from, s to) to look for its closest point in
    if start_straight_m > 0:
        b.straight(start_straight_m)
    if start_turn and not join[0]:
        # a beyond turn at the start: from the start direction onto the first leg, rejoined
        # as early as the radius allows
        _beyond(b, P[0], h0, u[0], R, P[0])
    def group(i):
        """The grouped turn from vertex i (passed along its incoming leg, or the run start)
        to the vertex j where the joined legs end; returns j."""
        j = i
        while j < n - 1 and join[j]:
            j += 1
        s0 = b.s
        if i > 0:
            b.straight_to(P[i])
            node_s[i] = b.s
        # onto the line of leg j a lead-in before P[j], or onto the end direction
        d_j = u[j] if j < n - 1 else h1
        room = 0.5 * (ell[j] if j < n - 1 else ell[j - 1])
        drawn = P[max(i - 1, 0):min(j + 2, n)]
        _group_turn(b, P[j], d_j, [f * lead for f in _LEAD_FRACTIONS if f * lead <= room] or [0.0], R, drawn)
        b.straight_to(P[j])
        node_s[j] = b.s
        for m in range(i + 1, j):
            ranges[m] = (s0, b.s)
        return j

    i = group(0) if join[0] else 0
    while i < n - 1:
        # on leg i, after vertex i, to vertex k
        k = i + 1
        if k == n - 1:
            if end_turn:
                # the turn onto the end direction made before the end: a beyond turn flown
                # backwards, leaving the last leg as late as the radius allows
                _before(b, P[k], u[i], h1, R)
            b.straight_to(P[k])
            node_s[k] = b.s
            break
        if join[k]:
            i = group(k)
            continue
        if kind[k] == FILLET:
            b.straight_to(P[k] - need_in[k] * u[i])
            s_a = b.s
            b.arc(tau[k], R)
            node_s[k] = 0.5 * (s_a + b.s)
            # exact: the tangent point on the outgoing leg
            b.p = P[k] + need_in[k] * u[k]
            b.h = _heading(u[k])
        elif kind[k] == BEFORE:
            _before(b, P[k], u[i], u[k], R)
            node_s[k] = b.s
        elif kind[k] == BEYOND:
            b.straight_to(P[k])
            node_s[k] = b.s
            _beyond(b, P[k], u[i], u[k], R, P[k])
        else:
            b.straight_to(P[k])
            node_s[k] = b.s
        i = k
    node_s[0] = 0.0
    node_s[-1] = b.s
    plan = b.build(node_s)
    if ranges:
        # nodes inside a grouped turn: their closest point on the planned path
        pts = plan.sample(0.05 * R)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        for m, (lo, hi) in ranges.items():
            w = (s >= lo) & (s <= hi)
            if w.any():
                dd = np.hypot(*(pts[w] - P[m]).T)
                node_s[m] = s[w][int(np.argmin(dd))]
        plan = PlannedPath(plan.start, plan.pieces, np.maximum.accumulate(node_s))
    return plan
