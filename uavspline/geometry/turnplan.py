"""Turns chosen for fidelity: a run's drawn legs planned as straights and arcs of one radius.

Each corner of a run gets the turn that keeps closest to what was drawn, then the whole run is
one G1 path of straights along the drawn legs and arcs of the planning radius ``R``
(:class:`uavspline.geometry.arcs.PlannedPath`), on which :func:`uavspline.geometry.arcs.spline_on_plan` lays the
C2 B-spline. The kinds of turn:

inside (fillet)
    The arc of radius R tangent to both legs, where it passes the waypoint within the pass
    distance (15 m, or the waypoint's acceptance radius param2 when smaller):
    ``R (1 / cos(tau / 2) - 1) <= pass``, tau the turn. It takes ``R tan(tau / 2)`` of each leg.
tight
    A sharper corner is passed within the pass distance less :data:`PASS_FLIGHT_MARGIN_M`:
    the turn starts ``x = sqrt(d^2 + 2 R d)`` before the waypoint (``d`` that distance), an
    arc of ``tau + beta`` towards the turn and one of ``beta`` back onto the outgoing leg,
    ``cos beta = (x sin tau / R + 1 + cos tau) / 2``, rejoining it
    ``R (2 sin beta + sin tau) - x cos tau`` after the waypoint. Between the fillet (beta 0,
    ``x = R tan(tau / 2)``) and the beyond turn (``x = 0``), so the family is continuous:
    the sharper the corner, the further the loop, never through the waypoint when passing
    it close enough will do.
beyond
    A sharper corner is flown through its waypoint along the incoming leg, then turned
    towards the next leg at once and rejoined as early as the radius allows: an arc of
    ``tau + beta`` and an arc of ``beta`` back the other way, tangent to each other
    (``cos beta = cos^2(tau / 2)``); it rejoins the outgoing leg ``R (2 sin beta + sin tau)``
    after the waypoint, having left the drawn legs by at most R. (A hairpin: beta = 90 deg,
    a loop of one turn rejoining 2 R after the waypoint, at most 2 R out.)
bulb
    A tight corner whose loop would leave its legs by more than
    :data:`BULB_EXCURSION_TURN_RADII` (from about 140-145 degrees at the 15 m pass distance)
    is turned about its waypoint instead, as a procedure turn is, where its legs have room: the
    incoming leg left up to 3 R before the waypoint, a swing away from the turn, the turn flown
    through the waypoint, the outgoing leg rejoined up to 3 R after it (:func:`_bulb`). It stays
    within 1.5 R of the legs (the loop beyond a hairpin: 2 R) for 0.3-2 R more of them. Where
    the legs have no room (short legs, a neighbouring group), the loop stays.
grouped (racetracks, U-turns, lane ends)
    Corners whose turns do not fit on the leg between them (a circuit or lane spacing narrower
    than the turn) are one turn: flown through the first waypoint along its incoming leg, then
    the shortest Dubins path onto the line of the last corner's outgoing leg, joined a lead-in
    (:data:`LEAD_IN_TURN_RADII`) before the last waypoint, so that leg is flown along its line
    from its first waypoint. Survey lanes (parallel long legs joined by a short connector, the
    two corners turning the same way by about 180 degrees in all) are always grouped this way,
    so every lane is flown from its first to its last waypoint and the turns lie outside the
    area; a lane reached over a longer leg (a transfer between blocks of lanes) is entered along
    its line too, the turn onto it made before its first waypoint (grouped: a whole lead-in).
    A grouped turn's waypoints not flown through are passed within the pass distance less
    :data:`PASS_FLIGHT_MARGIN_M`, like a tight corner's. A long leg inside a grouped turn may be
    joined on its line part of the way along it and flown along it to its end, where the length
    that costs buys back at least as much of the leg (:func:`_search_group`).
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

import functools
import math
from typing import NamedTuple

import numpy as np

from uavspline.geometry.arcs import STEP_DEG, PathBuilder, PlannedPath, planning_radius_m
from uavspline.errors import InputError

__all__ = ["plan_run", "corner_kinds", "PASS_M", "LEAD_IN_TURN_RADII"]

#: A drawn waypoint must be passed within this distance (m), or its param2 when smaller.
PASS_M = 15.0
#: Corners are planned to pass their waypoint this much closer (m): ArduPlane, tracking the
#: dense waypoints a lead ahead, starts a turn early and flies a few metres inside it (SITL,
#: climb-steps: a corner planned 14.7 m away was passed 18.2 m away; planned 8 m, 14.4 m) ...
PASS_FLIGHT_MARGIN_M = 7.0
#: ... or this much, where the turn planned with the full margin would take more than half of
#: a leg next to it (the tighter plan would then crowd its neighbours into a grouped turn).
PASS_FLIGHT_MARGIN_MIN_M = 3.5
#: A circuit's U-turn (a racetrack) passes its second corner, where it rolls out onto the next
#: leg, this much inside the pass distance (m): ArduPlane overshoots the roll-out. SITL,
#: survey-short-lanes (lanes 48 m apart, every lane start such a corner): planned 5-6 m with the
#: corners' margin, flown 14.0-15.0 m, 9 m further; its lane ends, where the turn starts, 3 m.
RACETRACK_EXIT_MARGIN_M = 12.0
#: ... a soft bound: a racetrack passing it further costs this per turn radius beyond (its key
#: weighs the excursion 1 and the length 0.25 per radius), so a circuit whose closer roll-out
#: would need a longer, different U-turn (flaps: x1.75 -> x1.98) keeps its own.
_RACETRACK_EXIT_COST = 10.0
#: The climb-out is an estimate (the takeoff altitude at the sustained climb angle,
#: asin(climb rate / V)); ArduPlane climbs out at full throttle, steeper: in SITL it reached the
#: takeoff altitude after 0.5-0.6 of that distance (21-23 deg, not 13.1). The first corner keeps
#: its turn inside or tight while the estimate overruns the turn's start by at most this share of
#: the climb-out (the straight is cut to end there), instead of being flown through along the
#: climb-out and turned in the first leg.
CLIMB_OUT_SLACK = 0.4
#: ArduPlane ends a takeoff fast (full throttle, then the level-off): SITL, plane model, cruise
#: 22 m/s, turns flown at 23.8 m/s: 27.2-28.2 m/s at "Takeoff complete", 27.8-29.6 m/s 1-2 s
#: later (x1.17-1.24), 26.9 m/s after 3 s, 23.7 m/s after 5 s. A sharp first corner (not a
#: fillet) whose turn starts before the aircraft has had :data:`TAKEOFF_SETTLE_TURN_RADII` to slow down after the
#: takeoff is planned at this speed over the turns' (the radius times its square). Planned at
#: the cruise radius, CMAC-mission's 88 deg corner, its turn starting 8 m after the takeoff was
#: complete, was flown at 48 deg of roll (ROLL_LIMIT_DEG 45); Circuit-ap-circuit's, 73 m after
#: it, at 38.5 deg; gentle first corners (survey60, climb-steps: 37 deg fillets) at 30 deg.
TAKEOFF_SPEED_RATIO = 1.25
#: ... the share of the climb-out estimate (CLIMB_OUT_SLACK) after which ArduPlane reports the
#: takeoff complete (SITL: 0.76 for a 100 m climb, 0.5-0.6 for 50 m) ...
TAKEOFF_DONE_FRACTION = 0.8
#: ... and the distance after it (turn radii: 2 s at 28 m/s for the 107 m radius) before which
#: a turn still starts at the takeoff's speed.
TAKEOFF_SETTLE_TURN_RADII = 0.5
#: Straight flown along a leg before its first waypoint after a grouped turn or an approach
#: (turn radii): guidance coming off an arc settles on the line over about this distance.
LEAD_IN_TURN_RADII = 1.0
#: Straight at a run's end along its end direction, in steps of the control points
#: (:data:`uavspline.geometry.arcs.STEP_DEG` of the planning radius).
END_STRAIGHT_STEPS = 2.0
#: Turns below this are straight on (rad).
_STRAIGHT_RAD = 1e-6
#: A lane: a leg at least this many turn radii long ...
LANE_MIN_TURN_RADII = 4.0
#: ... joined to the next lane by a connector at most this fraction of the shorter lane ...
LANE_CONNECTOR_FRACTION = 0.75
#: ... the two corners adding up to 180 degrees within this (degrees).
LANE_TURN_TOLERANCE_DEG = 25.0
#: Two such U-turns pointing opposite ways are a circuit's where the lane after the second lies
#: within this fraction of the shorter connector, and at most this far (m), of the line of the
#: lane before the first (it retraces that line), else lanes flown in another order than across
#: the area (``--lane-order``: 16 m lanes interleaved 14 apart have connectors of 220 m).
_LANE_RETRACE_FRACTION = 0.1
_LANE_RETRACE_MAX_M = 0.5 * PASS_M

FILLET, BEYOND, BEFORE, TIGHT, BULB = 1, 2, 3, 4, 5
#: A tight corner whose turn would leave the drawn legs by more than this many turn radii (the
#: loop beyond a sharp corner's waypoint: 1.7 R at 150 degrees, 2 R at a hairpin) is flown as a
#: bulb instead (:func:`_bulb`). Issue 12 bounds the path at two of the airframe's real turn
#: radii, 1.63 planning radii at the SITL plane's margin; ArduPlane flies a loop's far side
#: some 10 m outside the plan. None: never.
BULB_EXCURSION_TURN_RADII = 1.5
#: Where a bulb may leave the incoming leg before its waypoint and rejoin the outgoing one
#: after it (turn radii) ...
_BULB_STEPS = tuple(0.25 * i for i in range(13))
#: ... and the headings it may pass the waypoint at, besides along either leg.
_BULB_HEADINGS = 24
#: A bulb costs this per turn radius it leaves a leg with less than this share flown (with
#: what the corners at the leg's other end take): a star's bulbs otherwise all took the same
#: side of their corners, leaving one leg 27 % flown.
_BULB_SHARE = 0.5
_BULB_SHARE_COST = 2.0
#: Grouped turns by the pose search of :func:`_search_group` (False: the construction of
#: :func:`_group_turn`, through every waypoint along its outgoing leg) ...
GROUP_SEARCH = True
#: ... for groups of at most this many waypoints between their first and last (a long chain of
#: legs shorter than the turn, a whole mission sometimes, keeps the construction: the search
#: costs ~15 x 15 Dubins edges per waypoint).
GROUP_SEARCH_MAX_INNER = 6
#: Plan runs without grouped or end turns all at once (:func:`_plan_simple`; False: corner by
#: corner, the reference the tests compare it with).
_VECTORISED = True


def _unit_rows(d):
    L = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(L[:, None] > 0, d / np.where(L > 0, L, 1.0)[:, None], 0.0)
    return u, L


def corner_kinds(points, radius_m: float, pass_m, with_beta: bool = False):
    """Per interior vertex: the signed turn (rad), the kind of turn, and how much of the incoming
    and outgoing legs it takes (m), each (n,) with zeros at the ends; with ``with_beta`` also
    each tight turn's return arc ``beta`` (rad, 0 elsewhere).

    ``pass_m`` (n,): the largest distance at which each waypoint may be passed (m); corners
    are planned :data:`PASS_FLIGHT_MARGIN_M` closer.
    """
    P = np.asarray(points, dtype=float)
    n = len(P)
    tau = np.zeros(n)
    kind = np.zeros(n, dtype=np.int8)
    need_in = np.zeros(n)
    need_out = np.zeros(n)
    beta_t = np.zeros(n)
    if n < 3:
        return (tau, kind, need_in, need_out, beta_t) if with_beta else (tau, kind, need_in, need_out)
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
    # the curve runs a little inside the planned arc (uavspline.geometry.arcs): that much less
    inside = R * math.radians(STEP_DEG) ** 2 / 6.0 * 1.25
    pm_in = np.asarray(pass_m, float)[1:-1] - inside
    ell = np.hypot(*np.diff(P, axis=0).T)
    # the full flight margin where the turns it makes still fit the legs between them, else
    # the smaller one (the tighter plan would crowd its neighbours into a group)
    full = _corner_turns(a, half, miss, np.maximum(pm_in - PASS_FLIGHT_MARGIN_M, 0.0), R)
    less = _corner_turns(a, half, miss, np.maximum(pm_in - PASS_FLIGHT_MARGIN_MIN_M, 0.0), R)
    f_in = np.concatenate([[0.0], np.where(a > _STRAIGHT_RAD, full[2], 0.0), [0.0]])
    f_out = np.concatenate([[0.0], np.where(a > _STRAIGHT_RAD, full[3], 0.0), [0.0]])
    room = f_out[:-1] + f_in[1:] <= ell * (1.0 - 1e-9)  # per leg: both its turns fit
    fits = room[:-1] & room[1:]
    fil, beta, n_in, n_out = (np.where(fits, f, g) for f, g in zip(full, less))
    turned = a > _STRAIGHT_RAD
    fillet = turned & fil
    tight = turned & ~fil
    k = np.zeros(n - 2, dtype=np.int8)
    k[fillet] = FILLET
    k[tight] = TIGHT
    kind[1:-1] = k
    need_in[1:-1] = np.where(turned, n_in, 0.0)
    need_out[1:-1] = np.where(turned, n_out, 0.0)
    beta_t[1:-1] = np.where(tight, beta, 0.0)
    return (tau, kind, need_in, need_out, beta_t) if with_beta else (tau, kind, need_in, need_out)


def _corner_turns(a, half, miss, d, R):
    """Each corner's turn passing its waypoint within ``d`` (arrays): ``(fillet, beta, need_in,
    need_out)``: a fillet where it passes that close (``miss <= d``), else the tight turn whose
    first arc's centre is ``sqrt(x^2 + R^2) = R + d`` from the waypoint (module docstring)."""
    fil = miss <= d
    x = np.sqrt(d * d + 2.0 * R * d)
    beta = np.where(fil, 0.0, np.arccos(np.clip((x * np.sin(a) / R + 1.0 + np.cos(a)) / 2.0, -1.0, 1.0)))
    with np.errstate(invalid="ignore"):
        fillet_need = R * np.tan(np.where(fil, half, 0.0))
    n_in = np.where(fil, fillet_need, x)
    n_out = np.where(fil, fillet_need, R * (2.0 * np.sin(beta) + np.sin(a)) - x * np.cos(a))
    return fil, beta, n_in, n_out


def _lanes(P, tau, R):
    """Vertices i where legs i-1 and i+1 are survey lanes joined by the connector leg i (i and
    i + 1 a pair): long parallel legs, turning the other way round by about 180 degrees over a
    short connector, next to another such connector pointing the same way (the lanes progress
    across the area)."""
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
    # survey lanes progress across the area: consecutive connectors point the same way; a
    # circuit's U-turns (out along one line, back along the other) point opposite ways
    conn = {i: P[i + 1] - P[i] for i in out}

    def across(i, j):
        """Connectors i and j = i +- 2 make a survey's pattern: pointing the same way, or
        opposite ways onto a third line (lanes flown interleaved, ``--lane-order``), not back
        onto the line of the lane before i (a circuit retraces its two lines)."""
        if j not in conn:
            return False
        if float(np.dot(conn[i], conn[j])) > 0:
            return True
        a, b = (i - 1, j + 1) if j > i else (i + 1, j - 1)  # the outer lanes of the two U-turns
        d = P[a + 1] - P[a]
        off = P[b] - P[a]
        lateral = abs(float(d[0] * off[1] - d[1] * off[0])) / float(np.hypot(*d))
        shorter = min(float(np.hypot(*conn[i])), float(np.hypot(*conn[j])))
        return lateral > min(_LANE_RETRACE_FRACTION * shorter, _LANE_RETRACE_MAX_M)

    return [i for i in out if across(i, i - 2) or across(i, i + 2)]


def _heading(v) -> float:
    return math.atan2(v[1], v[0])


#: Lead-ins tried for a grouped turn (fractions of :data:`LEAD_IN_TURN_RADII`), longest first.
_LEAD_FRACTIONS = (1.0, 0.5, 0.25, 0.0)
#: A grouped turn's cost: its length in turn radii, plus this per turn radius it leaves the
#: drawn legs beyond two turn radii, less this per turn radius of lead-in.
_EXCURSION_COST = 4.0
_LEAD_BONUS = 0.5
#: ... the turn radii from the legs beyond which the excursion costs (lowering it changes no
#: plan: the shortest Dubins paths offer no candidate closer; bulbs do that for single corners).
_EXCURSION_KNEE = 2.0


def _group_turn(b: PathBuilder, end, d_end, leads, R, drawn):
    """The Dubins path from the builder's pose onto the line through ``end`` along ``d_end``,
    joined a lead-in before ``end``: of every word and lead-in tried, the one of least cost
    (its length, what it leaves the ``drawn`` polyline by beyond two turn radii, its lead-in)."""
    from uavspline.geometry.turns import _words, dubins_points, dubins_shortest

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
            cost = length / R + _EXCURSION_COST * max(0.0, exc / R - _EXCURSION_KNEE) - _LEAD_BONUS * li / R
            if best is None or cost < best[0] - 1e-9:
                best = (cost, q, segs)
    b.dubins(best[2], R)
    b.p = best[1].copy()
    b.h = h


#: The grouped turns' search (:func:`_search_group`): headings tried at each waypoint inside a
#: group, besides along its legs and their bisector.
_GROUP_HEADINGS = 12
#: ... where the incoming leg may be left before the group's first waypoint (turn radii) ...
_GROUP_LEAVE_STEPS = (0.0, 0.25, 0.5)
#: ... and where the last leg may be rejoined after its first waypoint (turn radii), when that
#: waypoint is still passed within its pass distance.
_GROUP_REJOIN_STEPS = (0.25, 0.5, 1.0)
#: Cost per turn radius of a drawn leg not flown along its line (left early, rejoined late).
_LEG_LOST_COST = 1.0
#: Legs inside a grouped turn at least this long (m) are searched for a pose on their line
#: (the fidelity measure's long legs, :data:`uavspline.mission.fidelity.MIN_LEG_M`) ...
_FOLLOW_MIN_M = 200.0
#: ... at these fractions of the way along them.
_LINE_FRACTIONS = (0.1, 0.2, 0.35, 0.5, 0.65)
#: A piece of path follows a leg within this distance of its line (m) and this angle (deg).
_FOLLOW_WITHIN_M = 10.0
_FOLLOW_ANGLE_DEG = 20.0
_FOLLOW_COS = math.cos(math.radians(_FOLLOW_ANGLE_DEG))
#: Cost earned back per turn radius of a long leg flown along its line inside a grouped turn
#: (as :data:`_LEG_LOST_COST`: a radius of extra length for a radius of leg followed).
_FOLLOW_GAIN = 1.0
#: ... and a plan with poses on the legs' lines is kept only where, counted bin by bin, it
#: costs this much less (turn radii) than the search without them.
_FOLLOW_CLEAR_GAIN = 0.5


def _on_line(mid, seg, a, u, ell):
    """Which pieces (midpoints ``mid``, vectors ``seg``) follow the drawn leg from ``a`` along
    ``u`` (``ell`` long): within :data:`_FOLLOW_WITHIN_M` of its line, headed within
    :data:`_FOLLOW_ANGLE_DEG` of it either way, between its ends (the fidelity measure's
    conditions, :mod:`uavspline.mission.fidelity`, which this layer may not import); and
    each midpoint's distance along the leg."""
    rel = mid - a
    along = rel @ u
    lat = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    sl = np.hypot(seg[:, 0], seg[:, 1])
    ok = (lat <= _FOLLOW_WITHIN_M) & (np.abs(seg @ u) >= _FOLLOW_COS * sl) & (along >= 0.0) & (along <= ell)
    return ok, along


def _followed_m(pts, a, u, ell) -> float:
    """Length of the drawn leg from ``a`` along ``u`` (``ell`` long) that the sampled path
    ``pts`` flies along its line (:func:`_on_line`), counted by its pieces' length along it:
    the search's per-edge count."""
    if len(pts) < 2:
        return 0.0
    seg = np.diff(pts, axis=0)
    ok, _ = _on_line(0.5 * (pts[1:] + pts[:-1]), seg, a, u, ell)
    # at most the leg (pieces whose midpoints lie on it may reach past its ends)
    return min(float(np.sum(np.abs(seg[ok] @ u))), float(ell))


def _union_followed_m(pts, a, u, ell, bin_m: float = 5.0, step_m: float = 2.5) -> float:
    """The same counted as the fidelity measure counts it: the path split into pieces of at
    most ``step_m``, the leg into ``bin_m`` bins, each bin counted once however many pieces lie
    in it (:func:`_followed_m` sums each edge's own pieces, which may lie over another part of
    the path)."""
    if len(pts) < 2:
        return 0.0
    seg = np.diff(pts, axis=0)
    sl = np.hypot(seg[:, 0], seg[:, 1])
    k = np.maximum(1, np.ceil(sl / step_m)).astype(int)
    idx = np.repeat(np.arange(len(seg)), k)
    frac = (np.arange(idx.size) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
    ok, along = _on_line(pts[idx] + frac[:, None] * seg[idx], seg[idx], a, u, ell)
    n_bins = int(math.ceil(ell / bin_m - 1e-9))
    got = np.unique(np.minimum((along[ok] / bin_m).astype(int), n_bins - 1)).size
    return min(got * bin_m, float(ell))


def _keep_line_poses(found, plain, pose, P, i, u, ell, legs, R, after_m, d_j):
    """``found`` (the search with the legs' poses) or ``plain`` (without them): each edge earns
    its own pieces along a leg, while the measure counts each 5 m of a leg once whatever else of
    the path runs there (the straights either side included); so the two are counted bin by bin
    on ``legs`` (the long legs of the group and either side of it, where the turn leaves the leg
    before it and rejoins the one after it), and ``found`` is kept only where it costs
    :data:`_FOLLOW_CLEAR_GAIN` less (the curve laid on a plan follows a leg a few bins more or
    less than the plan)."""
    def counted(cand):
        pts = _group_points(pose[0], pose[1], P, i, u, cand, R, after_m, d_j)
        return cand[5] - _FOLLOW_GAIN * sum(_union_followed_m(pts, P[m], u[m], ell[m]) for m in legs) / R

    return found if counted(found) <= counted(plain) - _FOLLOW_CLEAR_GAIN else plain


def _group_points(p0, h0, P, i, u, found, R, after_m, d_j):
    """Samples of a grouped turn found by :func:`_search_group` and the straights on either
    side: the incoming leg from the builder's pose ``(p0, h0)`` to where the turn leaves it,
    every edge, and on along the line it joins (to ``P[j]`` and ``after_m`` beyond along
    ``d_j``)."""
    from uavspline.geometry.turns import dubins_points

    x_s, edges, q, h_q, x_e, _ = found
    p, h = np.asarray(p0, float), float(h0)
    parts = [p[None, :]]
    if i > 0:
        p = P[i] - x_s * u[i - 1]
        h = _heading(u[i - 1])
        parts.append(p[None, :])
    for segs, pt, h_pt, _node in edges:
        parts.append(dubins_points((p[0], p[1], h), segs, R, 0.05 * R))
        p, h = np.asarray(pt, float), float(h_pt)
    d = np.asarray(d_j, float)
    end = np.asarray(q, float) + max(-x_e, 0.0) * d + max(after_m - max(x_e, 0.0), 0.0) * d
    parts.append(end[None, :])
    return np.vstack(parts)


def _search_group(pose, P, ell, i, j, u, d_j, leads, rejoins, room_in, R, pm, lane, follow=True):
    """The grouped turn from ``pose`` (on the incoming leg before ``P[i]``, or the run start
    when ``i == 0``) through the waypoints ``P[i+1:j]`` onto the line through ``P[j]`` along
    ``d_j``, as a shortest-path search over poses: the incoming leg left up to
    :data:`_GROUP_LEAVE_STEPS` before ``P[i]``, each waypoint inside the group passed at any of
    :data:`_GROUP_HEADINGS` headings (and along its legs and their bisector), on each long leg
    (:data:`_FOLLOW_MIN_M`) optionally a pose on its line along it (:data:`_LINE_FRACTIONS` of
    the way), the last leg joined a lead-in before ``P[j]`` (``leads``) or rejoined after it
    (``rejoins``), every two consecutive poses joined by their shortest Dubins path. Cost: the
    length in turn radii, plus :data:`_EXCURSION_COST` per turn radius an edge leaves the drawn
    legs next to its two waypoints beyond two, plus :data:`_LEG_LOST_COST` per turn radius of
    drawn leg not flown along its line (the incoming leg left early, the last rejoined late, and
    each long leg inside the group), less :data:`_LEAD_BONUS` per turn radius of lead-in. A first
    or last waypoint not flown through must still be passed within its pass distance ``pm``.

    The old construction (through ``P[i]``, each inner waypoint along its outgoing leg, the
    lead-ins) is among the candidates, so the search never does worse by its own cost.

    ``follow=False``: no poses on the legs' lines and nothing earned back (the search before
    them, which :func:`plan_run` compares the result with).

    Returns ``(x_s, edges, end_point, end_heading, x_e, base_cost)``: the distance before
    ``P[i]`` the turn starts, each edge as ``(segments, end point, end heading, node)`` (``node``
    the waypoint it ends at, None for a pose on a leg's line), the end pose, where it joins the
    line (negative: a lead-in before ``P[j]``; positive: rejoined after it), and the cost without
    what the edges earned back for the legs they follow.
    """
    from uavspline.geometry.turns import dubins_points, dubins_shortest

    n = len(P)
    h_end = _heading(d_j)
    starts = []  # (x_s, point, heading)
    if i == 0:
        starts.append((0.0, np.asarray(pose[0], float), float(pose[1])))
    else:
        h_in = _heading(u[i - 1])
        for f in ((0.0,) if lane else _GROUP_LEAVE_STEPS):
            x = f * R
            if x <= room_in + 1e-9:
                starts.append((x, P[i] - x * u[i - 1], h_in))
    # long legs inside the group (not a survey lane end's connector), and the most an edge on
    # one can earn back (the whole leg followed): the slack of the length bound below
    earn = {leg: _FOLLOW_GAIN * ell[leg] / R for leg in range(i, j)
            if follow and _FOLLOW_GAIN > 0 and ell[leg] >= _FOLLOW_MIN_M and not lane}
    # stations between the start and the end: (leg, node, poses); a pose on a long leg's line
    # may be skipped (node None), a waypoint may not
    stations = []
    for m in range(i + 1, j + 1):
        leg = m - 1
        if leg in earn:
            h = round(_heading(u[leg]), 12)
            stations.append((leg, None, [(P[leg] + f * ell[leg] * u[leg], h) for f in _LINE_FRACTIONS]))
        if m == j:
            break
        hs = {round(_heading(u[m]), 12), round(_heading(u[m - 1]), 12)}
        bis = u[m] + u[m - 1]
        if float(np.hypot(*bis)) > 1e-6:
            hs.add(round(_heading(bis), 12))
        hs.update(round(-math.pi + 2.0 * math.pi * k / _GROUP_HEADINGS, 12) for k in range(_GROUP_HEADINGS))
        stations.append((leg, m, [(P[m], h) for h in sorted(hs)]))
    ends = [(-li, np.asarray(P[j], float) - li * np.asarray(d_j, float)) for li in leads]
    ends += [(x, np.asarray(P[j], float) + x * np.asarray(d_j, float)) for x in rejoins]
    step = 0.1 * R
    pass_i = pm[i] if i > 0 else np.inf
    pass_j = pm[j]

    def misses(pts, m, limit) -> bool:
        """The edge's points pass waypoint ``m`` further than ``limit``."""
        return float(np.min(np.hypot(*(pts - P[m]).T))) > limit

    def edge(a_pt, a_h, b_pt, b_h, leg, bound=np.inf):
        """The Dubins edge between two poses on or about drawn leg ``leg``; its excursion
        measured from the drawn legs next to it (a whole long group's polyline would make the
        search quadratic in its size), less what it flies of that leg along its line. None when
        there is none, or when its length alone costs ``bound`` or more (it cannot beat the
        best found)."""
        try:
            _, segs = dubins_shortest((a_pt[0], a_pt[1], a_h), (b_pt[0], b_pt[1], b_h), R)
        except InputError:
            return None
        length = sum(L for _, L in segs)
        if length / R >= bound + earn.get(leg, 0.0):
            return None
        pts = dubins_points((a_pt[0], a_pt[1], a_h), segs, R, step)
        exc = float(_polyline_distance(pts, P[max(leg - 1, 0):min(leg + 3, n)]).max())
        cost = length / R + _EXCURSION_COST * max(0.0, exc / R - _EXCURSION_KNEE)
        earned = _FOLLOW_GAIN * _followed_m(pts, P[leg], u[leg], ell[leg]) / R if leg in earn else 0.0
        return cost - earned, segs, pts, earned

    # station by station: best cost to each pose, with the edges taken
    layer = []  # (cost, pose point, pose heading, x_s, edges, earned)
    for x_s, pt, h in starts:
        layer.append((_LEG_LOST_COST * x_s / R - x_s / R, pt, h, x_s, [], 0.0))
    for leg, node, poses in stations:
        nxt = []
        layer.sort(key=lambda state: state[0])  # cheapest first: the bound prunes the rest
        for pt, h in poses:
            best = None
            for cost, a_pt, a_h, x_s, edges, earned in layer:
                e = edge(a_pt, a_h, pt, h, leg, np.inf if best is None else best[0] - cost)
                if e is None:
                    continue
                if not edges and x_s > 0 and misses(e[2], i, pass_i):
                    continue
                c = cost + e[0]
                if best is None or c < best[0]:
                    best = (c, pt, h, x_s, edges + [(e[1], pt, h, node)], earned + e[3])
            if best is not None:
                nxt.append(best)
        layer = nxt + layer if node is None else nxt  # a line pose may be skipped
    best = None
    layer.sort(key=lambda state: state[0])
    for x_e, q in ends:
        extra = -x_e / R + _LEG_LOST_COST * max(x_e, 0.0) / R - _LEAD_BONUS * max(-x_e, 0.0) / R
        for cost, a_pt, a_h, x_s, edges, earned in layer:
            e = edge(a_pt, a_h, q, h_end, j - 1, np.inf if best is None else best[0] - cost - extra + 1e-9)
            if e is None:
                continue
            pts = e[2]
            if not edges and x_s > 0 and misses(pts, i, pass_i):
                continue
            if x_e > 0 and misses(pts, j, pass_j):
                continue
            c = cost + e[0] + extra
            if best is None or c < best[0] - 1e-9:
                best = (c, x_s, edges + [(e[1], q, h_end, None)], q, h_end, x_e, c + earned + e[3])
    if best is None:
        return None
    return best[1:]


#: Distances before / after a circuit's U-turn corners where its racetrack may leave and
#: rejoin the legs (turn radii).
_RACETRACK_STEPS = tuple(0.125 * i for i in range(0, 17))
#: ... the outgoing leg rejoined no later than the incoming one is left (x_e <= x_s): the exit
#: corner may be passed closer (ArduPlane overshoots a U-turn's roll-out, RACETRACK_EXIT_MARGIN_M).
_RACETRACK_PAIRS = tuple((x, y) for k, x in enumerate(_RACETRACK_STEPS) for y in _RACETRACK_STEPS[:k + 1])


def _racetrack(pose_p, A, B, u_in, u_out, R, pass_m, room_in, room_out, drawn, pass_b_m=None):
    """A circuit's U-turn around its corners A, B: leave the incoming leg ``x_s`` before A,
    the shortest Dubins path to the outgoing leg ``x_e`` after B (at most as far as ``x_s``, or
    as close as the legs allow), passing A and B within ``pass_m``. Of the candidates, the one
    that leaves the ``drawn`` legs least, then the shortest, then the one passing B within
    ``pass_b_m`` (:data:`_RACETRACK_EXIT_COST`); returns ``(x_s, segments, x_e)``, or None when no
    candidate passes both corners close enough."""
    from uavspline.geometry.turns import dubins_points, dubins_shortest

    pass_b = pass_m if pass_b_m is None else min(pass_b_m, pass_m)
    best = None
    h_in, h_out = _heading(u_in), _heading(u_out)
    for x, y in _RACETRACK_PAIRS:
        x_s = min(x * R, room_in)
        x_e = min(y * R, room_out)
        if x_e < 0:
            continue
        p = A - x_s * u_in
        q = B + x_e * u_out
        _, segs = dubins_shortest((p[0], p[1], h_in), (q[0], q[1], h_out), R)
        pts = dubins_points((p[0], p[1], h_in), segs, R, 0.05 * R)
        miss_b = float(np.min(np.hypot(*(pts - B).T)))
        if float(np.min(np.hypot(*(pts - A).T))) > pass_m or miss_b > pass_m:
            continue
        exc = float(_polyline_distance(pts, drawn).max())
        length = sum(s for _, s in segs) - x_s - x_e
        key = max(exc, 0.0) / R + 0.25 * length / R + _RACETRACK_EXIT_COST * max(0.0, miss_b - pass_b) / R
        if best is None or key < best[0]:
            best = (key, (x_s, segs, x_e))
    return None if best is None else best[1]


def _polyline_distance(Q, P):
    """Distance from each point of Q (k, 2) to the polyline P (m, 2)."""
    Q = np.asarray(Q, dtype=float)
    P = np.asarray(P, dtype=float)
    a, ab = P[:-1], np.diff(P, axis=0)  # (s, 2)
    L2 = np.einsum("ij,ij->i", ab, ab)
    w = Q[:, None, :] - a[None, :, :]  # (k, s, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L2 > 0, np.einsum("ksj,sj->ks", w, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = w - t[..., None] * ab[None, :, :]
    return np.sqrt(np.min(np.einsum("ksj,ksj->ks", d, d), axis=1))


def _dubins_onto(b: PathBuilder, target, heading, R):
    """The shortest Dubins path from the builder's pose to ``target`` along ``heading``."""
    from uavspline.geometry.turns import dubins_shortest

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


def _tight_points(at, d_in, d_out, tau, beta, x, R):
    """Samples of a tight turn at ``at``: from ``x`` before it along ``d_in``, an arc of
    ``tau + beta`` towards the turn and one of ``beta`` back, onto the line along ``d_out``."""
    from uavspline.geometry.turns import dubins_points

    toward, back = ("L", "R") if tau > 0 else ("R", "L")
    p = np.asarray(at, float) - x * np.asarray(d_in, float)
    return dubins_points((p[0], p[1], _heading(d_in)), ((toward, (abs(tau) + beta) * R), (back, beta * R)),
                         R, 0.1 * R)


@functools.lru_cache(maxsize=8)
def _bulb_min_turn_rad(cap_turn_radii: float) -> float:
    """The smallest turn whose tight turn may leave its legs by more than ``cap_turn_radii``
    (rad, 1 degree to spare): below it no corner is checked for a bulb (the check samples each
    tight turn: a third of the 10,000-waypoint benchmark's time, for none of its corners). A
    tight turn leaves its legs furthest when it passes through its waypoint (d = 0, a beyond
    turn), and further the sharper the corner."""
    R = 1.0
    d_in = np.array([1.0, 0.0])
    for deg in np.arange(0.5, 180.0, 0.5):
        a = math.radians(deg)
        d_out = np.array([math.cos(a), math.sin(a)])
        beta = math.acos(min(1.0, math.cos(0.5 * a) ** 2))
        loop = _tight_points(np.zeros(2), d_in, d_out, a, beta, 0.0, R)
        legs = np.array([-20.0 * d_in, [0.0, 0.0], 20.0 * d_out])
        if float(_polyline_distance(loop, legs).max()) > cap_turn_radii * R:
            return math.radians(deg - 1.0)
    return math.pi


class _Bulb(NamedTuple):
    """A bulb found by :func:`_bulb`."""

    x_in_m: float  #: where it leaves the incoming leg, before the waypoint
    segments_in: tuple  #: Dubins segments from there to the waypoint
    heading_rad: float  #: its heading through the waypoint
    segments_out: tuple  #: Dubins segments from the waypoint onto the outgoing leg
    x_out_m: float  #: where it rejoins the outgoing leg, after the waypoint
    lost_out_m: float  #: how much of the outgoing leg it does not fly along its line


def _bulb(drawn, R, room_in_m, room_out_m, cap_m, taken_in_m=0.0, taken_out_m=0.0):
    """A sharp corner's turn about its waypoint (a procedure turn's bulb) instead of a loop
    beyond it.

    Parameters
    ----------
    drawn : ndarray (3, 2)
        The corner's legs: the point before, the waypoint, the point after (m).
    R : float
        Turn radius (m).
    room_in_m, room_out_m : float
        The most of the incoming / outgoing leg it may take (m).
    cap_m : float
        The farthest it may leave the two legs (m).
    taken_in_m, taken_out_m : float
        What the corners at the legs' other ends take of them (m).

    Returns
    -------
    _Bulb or None
        None where no candidate keeps within ``cap_m`` in the room.

    Notes
    -----
    Candidates: the incoming leg left ``x_in`` before the waypoint, the waypoint flown through
    at one of :data:`_BULB_HEADINGS` headings symmetric about the corner's bisector (and along
    either leg), the outgoing leg rejoined ``x_out`` after it (:data:`_BULB_STEPS` turn radii),
    each part the shortest Dubins path. Through the waypoint: planned 6 m inside it (a tight
    turn's pass), SITL passed the stand-in star's bulbs at 10 m; through it, at 7 m. Of the
    candidates within ``cap_m`` of the legs, the one of least cost: its length less what it
    flies of the legs along their lines (a turn radius of leg lost costs a turn radius, as in
    :func:`_search_group`), plus :data:`_BULB_SHARE_COST` per turn radius it leaves either leg
    with less than :data:`_BULB_SHARE` of its length flown, with what the neighbouring corners
    take; of two as cheap (a bulb and its mirror image), the one that flies more of the
    outgoing leg. The two parts are independent given the heading, so each is the cheapest of
    its own; a part whose length less the most it could fly along its leg cannot beat the best
    found is not sampled. The result depends on the corner only through its turn, the legs'
    lengths, the rooms and what the neighbours take, so it is cached on those (a zig-zag's
    corners are searched once).
    """
    ell_in = float(np.hypot(*(drawn[1] - drawn[0])))
    ell_out = float(np.hypot(*(drawn[2] - drawn[1])))
    d_in = (drawn[1] - drawn[0]) / ell_in
    tau = _turn(d_in, (drawn[2] - drawn[1]) / ell_out)
    # the corner's own frame: the waypoint at the origin, the incoming leg along +x; beyond
    # what a bulb can reach (3 R of room, 1.5 R out), longer legs and rooms search alike
    far = 8.0 * R
    key = (round(tau, 9), round(R, 6), round(min(room_in_m, far), 3), round(min(room_out_m, far), 3),
           round(min(ell_in, far), 3), round(min(ell_out, far), 3), round(cap_m, 6),
           round(min(taken_in_m, ell_in), 3), round(min(taken_out_m, ell_out), 3))
    # (the search's constants in the key too: a test that sets one must not get a stale bulb)
    local = _bulb_local(*key, _BULB_SHARE, _BULB_SHARE_COST, _BULB_HEADINGS, _BULB_STEPS)
    if local is None:
        return None
    # back from the corner's frame: headings turn with the incoming leg
    rot = _heading(d_in)
    return local._replace(heading_rad=math.remainder(local.heading_rad + rot, 2.0 * math.pi))


@functools.lru_cache(maxsize=256)
def _bulb_local(tau, R, room_in_m, room_out_m, ell_in, ell_out, cap_m, taken_in_m, taken_out_m,
                share, share_cost, n_headings, steps):
    """:func:`_bulb` in the corner's frame (the waypoint at the origin, the incoming leg along
    +x), on its cache key."""
    from uavspline.geometry.turns import dubins_points, dubins_shortest

    W = np.zeros(2)
    d_in = np.array([1.0, 0.0])
    d_out = np.array([math.cos(tau), math.sin(tau)])
    drawn = np.array([-ell_in * d_in, W, ell_out * d_out])
    h_in, h_out = 0.0, tau
    h_mid = 0.5 * tau
    # one copy of each heading (pi and -pi alike): rounded after wrapping into [-pi, pi)
    heads = {round((h + math.pi) % (2.0 * math.pi) - math.pi, 12)
             for h in [h_mid + 2.0 * math.pi * k / n_headings for k in range(n_headings)] + [h_in, h_out]}
    legs = ((drawn[0], d_in, ell_in, taken_in_m), (W, d_out, ell_out, taken_out_m))
    step = 0.1 * R

    def part(a, b, leg, x, bound):
        """(cost in turn radii, segments, lost m) of the shortest Dubins path between poses a
        and b within the cap, leaving or rejoining ``leg`` ``x`` from the waypoint; None where
        there is none, or where it cannot cost less than ``bound``."""
        origin, u, ell, taken = legs[leg]
        if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-9 and abs(math.remainder(b[2] - a[2], 2.0 * math.pi)) < 1e-9:
            segs, length, followed = (), 0.0, 0.0
        else:
            try:
                _, segs = dubins_shortest(a, b, R)
            except InputError:
                return None
            length = sum(L for _, L in segs)
            if (length - x) / R >= bound:  # it flies at most x of the leg
                return None
            pts = dubins_points(a, segs, R, step)
            if float(_polyline_distance(pts, drawn).max()) > cap_m:
                return None
            followed = _followed_m(pts, origin, u, ell)
        lost = max(x - followed, 0.0)
        short = max(0.0, share * ell - (ell - taken - lost))
        return (length - followed + share_cost * short) / R, segs, lost

    def cheapest(leg, h, room_m):
        """The cheapest part of ``leg`` (0: in, 1: out) through the waypoint at heading h:
        (cost, x, segments, lost) or None."""
        best = None
        for f in steps:
            x = f * R
            if x > room_m + 1e-9:
                break
            if leg == 0:
                got = part((-x, 0.0, h_in), (0.0, 0.0, h), 0, x, np.inf if best is None else best[0])
            else:
                q = x * d_out
                got = part((0.0, 0.0, h), (q[0], q[1], h_out), 1, x, np.inf if best is None else best[0])
            if got is not None and (best is None or (got[0], got[2]) < (best[0], best[3])):
                best = (got[0], x, got[1], got[2])
        return best

    best = None
    for h in sorted(heads):
        first = cheapest(0, h, room_in_m)
        if first is None:
            continue
        last = cheapest(1, h, room_out_m)
        if last is None:
            continue
        key = (round(first[0] + last[0], 3), last[3])
        if best is None or key < best[0]:
            best = (key, _Bulb(first[1], first[2], h, last[2], last[1], last[3]))
    return None if best is None else best[1]


def _plan_bulbs(P, u, ell, tau, kind, need_in, need_out, beta_t, radius, join, R, room_first_m, room_last_m):
    """Which tight corners of a run become bulbs (:func:`_bulb`): those whose loop would leave
    their legs by more than :data:`BULB_EXCURSION_TURN_RADII` cruise radii and whose legs have
    room for a bulb that keeps within that, not in a group. Greedy from the first corner: each
    knows what its predecessor's bulb takes of the leg between them, and what the next corner's
    plan so far takes. Updates ``kind``, ``need_in``, ``need_out``; returns vertex ->
    (segments in, heading at the waypoint, segments out).

    ``room_first_m``, ``room_last_m``: the room of the run's first leg before the first corner
    (after a climb-out or start turn) and of its last leg after the last corner.
    """
    n = len(P)
    bulbs = {}
    lost_out = {}  # vertex -> how much of its outgoing leg its bulb does not fly along its line
    if BULB_EXCURSION_TURN_RADII is None:
        return bulbs
    # the bound in cruise radii: a first turn widened for the takeoff's speed keeps it too
    cap_m = BULB_EXCURSION_TURN_RADII * R
    sharp = np.abs(tau) >= _bulb_min_turn_rad(BULB_EXCURSION_TURN_RADII)
    for k in np.flatnonzero((kind == TIGHT) & sharp):
        if join[k - 1] or join[k]:
            continue
        r_k = radius[k]
        drawn = P[k - 1:k + 2]
        loop = _tight_points(P[k], u[k - 1], u[k], tau[k], beta_t[k], need_in[k], r_k)
        if float(_polyline_distance(loop, drawn).max()) <= cap_m:
            continue
        first, last = k == 1, k == n - 2
        room_in = room_first_m if first else ell[k - 1] - need_out[k - 1]
        room_out = room_last_m if last else ell[k] - need_in[k + 1]
        # (of the run's first leg, not what its climb-out or start turn takes: counted, the
        # stand-in star's first bulb turned 1 R later, at the end of its climb, and ArduPlane
        # rolled to 41.6 deg, 38.5 deg without)
        taken_in = lost_out.get(k - 1, 0.0 if first else need_out[k - 1])
        taken_out = ell[-1] - room_last_m if last else need_in[k + 1]
        found = _bulb(drawn, r_k, room_in, room_out, cap_m, taken_in, taken_out)
        if found is None:
            continue
        kind[k] = BULB
        need_in[k], need_out[k] = found.x_in_m, found.x_out_m
        lost_out[k] = found.lost_out_m
        bulbs[k] = (found.segments_in, found.heading_rad, found.segments_out)
    return bulbs


def _plan_simple(P, u, tau, kind, need_in, need_out, R, beta_t=None) -> PlannedPath:
    """:func:`plan_run` of a run without grouped turns or end turns, all at once: straights
    between the corners' turns, each corner's arcs in closed form (the same pieces the builder
    makes one corner at a time)."""
    n = len(P)
    k = np.arange(1, n - 1)
    kk = kind[k]
    on = kk > 0
    k, kk = k[on], kk[on]
    t = tau[k]
    a = np.abs(t)
    sgn = np.where(t > 0, 1.0, -1.0)
    beta = np.arccos(np.clip(np.cos(0.5 * a) ** 2, -1.0, 1.0))
    if beta_t is not None:
        beta = np.where(kk == TIGHT, beta_t[k], beta)
    u_in, u_out = u[k - 1], u[k]
    entry = P[k] - need_in[k][:, None] * u_in
    exit_ = P[k] + need_out[k][:, None] * u_out
    # the arcs of each corner: fillet tau; beyond tau + beta then -beta; before -beta then tau + beta
    two = (kk == BEYOND) | (kk == TIGHT)
    sw1 = np.where(kk == FILLET, t, np.where(two, sgn * (a + beta), -sgn * beta))
    sw2 = np.where(kk == FILLET, 0.0, np.where(two, -sgn * beta, sgn * (a + beta)))
    h_in = np.arctan2(u_in[:, 1], u_in[:, 0])

    def arc_rows(start, h, sw):
        s = np.where(sw > 0, 1.0, -1.0)
        c = start + (s * R)[:, None] * np.column_stack([-np.sin(h), np.cos(h)])
        a0 = np.arctan2(start[:, 1] - c[:, 1], start[:, 0] - c[:, 0])
        end = c + R * np.column_stack([np.cos(a0 + sw), np.sin(a0 + sw)])
        rows = np.column_stack([np.ones(len(sw)), np.abs(sw) * R, start, c, np.full(len(sw), R), sw])
        return rows, end, h + sw

    arc1, end1, h1 = arc_rows(entry, h_in, sw1)
    arc2, _, _ = arc_rows(end1, h1, sw2)
    # straights: from the run start or the last corner's exit to each corner's entry, then on
    # from the last exit to the run's end
    s_from = np.vstack([P[:1], exit_])
    s_to = np.vstack([entry, P[-1:]])
    d = s_to - s_from
    L = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        dirs = np.where(L[:, None] > 0, d / np.where(L > 0, L, 1.0)[:, None], 0.0)
    straights = np.column_stack([np.zeros(len(L)), L, s_from, dirs, np.zeros((len(L), 2))])
    m = len(k)
    rows = np.empty((3 * m + 1, 8))
    rows[0:3 * m + 1:3] = straights
    rows[1:3 * m:3] = arc1
    rows[2:3 * m:3] = arc2
    keep = rows[:, 1] > 1e-9
    rows_kept = rows[keep]
    # each node's place: the corner's arc middle (fillet), its waypoint (beyond), the end of
    # its arcs (before); a node with no turn lies on its straight
    cum = np.concatenate([[0.0], np.cumsum(np.where(keep, rows[:, 1], 0.0))])
    node_s = np.zeros(n)
    corner_start = cum[1:3 * m:3]  # s where each corner's first arc starts
    node_s[k] = np.where(kk == FILLET, corner_start + 0.5 * arc1[:, 1],
                         np.where(kk == BEYOND, corner_start,
                                  np.where(kk == TIGHT, corner_start + R * np.arctan2(need_in[k], R),
                                           corner_start + arc1[:, 1] + arc2[:, 1])))
    # straight-on nodes: along their straight from its start
    flat = np.flatnonzero(kind[1:-1] == 0) + 1
    if flat.size:
        # the straight holding node f starts at the exit of the last corner before it
        before = np.searchsorted(k, flat) - 1
        s0 = np.where(before >= 0, cum[np.maximum(3 * before + 3, 0)], 0.0)
        starts = np.vstack([P[:1], exit_])  # the straights' starts: the run start, each exit
        p0 = starts[before + 1]
        node_s[flat] = s0 + np.hypot(*(P[flat] - p0).T)
    node_s[-1] = cum[-1]
    return PlannedPath(P[0].copy(), rows_kept, np.maximum.accumulate(node_s), True)


def plan_run(points, k_max_1_m: float, *, start_tangent=None, end_tangent=None, pass_m=None,
             start_straight_m: float = 0.0, radius_m: float | None = None,
             _takeoff_radius: bool = True) -> PlannedPath:
    """The fidelity plan of one run (module docstring).

    Parameters
    ----------
    points : array_like (n, 2)
        The run's nodes, local east/north metres (consecutive nodes distinct).
    k_max_1_m : float
        Curvature bound (1/m); the plan's radius is :func:`uavspline.geometry.arcs.planning_radius_m`.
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
    again = dict(start_tangent=start_tangent, end_tangent=end_tangent, pass_m=pass_m,
                 start_straight_m=start_straight_m, radius_m=radius_m, _takeoff_radius=False)
    n = len(P)
    R = float(radius_m) if radius_m is not None else planning_radius_m(k_max_1_m)
    lead = LEAD_IN_TURN_RADII * R
    pm = np.full(n, PASS_M) if pass_m is None else np.minimum(np.asarray(pass_m, float), PASS_M)
    d = np.diff(P, axis=0)
    u, ell = _unit_rows(d)
    if not np.all(ell > 0):
        raise InputError("plan_run: consecutive nodes must be distinct")
    tau, kind, need_in, need_out, beta_t = corner_kinds(P, R, pm, with_beta=True)
    radius = np.full(n, R)  # each corner's turn radius
    if _takeoff_radius and start_straight_m > 0 and n >= 3 and kind[1] == TIGHT:
        # the first corner after a takeoff, reached while the aircraft is still fast
        R_to = R * TAKEOFF_SPEED_RATIO ** 2
        _, k1, n_in1, n_out1, b1 = corner_kinds(P[:3], R_to, pm[:3], with_beta=True)
        # (where its turn at the cruise radius would start: the wider one starts sooner still)
        if ell[0] - need_in[1] < TAKEOFF_DONE_FRACTION * start_straight_m + TAKEOFF_SETTLE_TURN_RADII * R:
            kind[1], need_in[1], need_out[1], beta_t[1] = k1[1], n_in1[1], n_out1[1], b1[1]
            radius[1] = R_to
    if start_straight_m > 0 and n >= 3 and kind[1] in (FILLET, TIGHT) \
            and start_straight_m * (1.0 - CLIMB_OUT_SLACK) > ell[0] - need_in[1]:
        # the climb-out runs past where the first corner's fillet would start: that corner is
        # passed and turned beyond instead, the climb-out ending at its waypoint at the latest
        kind[1] = BEYOND
        need_in[1] = 0.0
        _, beta1, need_out[1] = _beyond_geometry(u[0], u[1], radius[1])
    if start_straight_m > 0 and n >= 3:
        start_straight_m = min(start_straight_m, ell[0] - need_in[1])
    h0 = u[0] if start_tangent is None else np.asarray(start_tangent, float) / float(np.hypot(*start_tangent))
    h1 = u[-1] if end_tangent is None else np.asarray(end_tangent, float) / float(np.hypot(*end_tangent))
    start_turn = float(np.dot(h0, u[0])) < math.cos(math.radians(1.0))
    end_turn = float(np.dot(h1, u[-1])) < math.cos(math.radians(1.0))

    # groups: corners whose turns do not fit the leg between them, and survey lane ends
    join = np.zeros(max(n - 1, 0), dtype=bool)  # leg i joins vertex i and i+1 into one group
    lane_joins = []
    inside_m = R * math.radians(STEP_DEG) ** 2 / 6.0 * 1.25
    # grouped turns pass their waypoints with the corners' flight margin too: ArduPlane flies
    # a turn that leaves a leg early, or rejoins one late, further from the waypoint than planned
    pm_flown = np.maximum(pm - inside_m - PASS_FLIGHT_MARGIN_M, 0.0)
    lane_set = set()
    lane_starts = set()  # lanes' first waypoints not reached over a lane connector
    if n >= 4:
        lanes = _lanes(P, tau, R)
        lane_set = set(lanes)
        for i in lanes:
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
        # a lane reached otherwise than over a lane connector (a transfer from the last lane
        # of another block, the leg from the run start): entered along its line from its first
        # waypoint all the same, the turn onto it made before it (a beyond turn flown
        # backwards, or a grouped turn where the leg before cannot hold it). SITL, CMAC-grid:
        # its lane 10-11, after a 400 m transfer, planned as a tight corner, was flown 45 %.
        lane_legs = {m for i in lanes for m in (i - 1, i + 1)}
        for k in sorted(lane_legs):
            if (k - 1) in lane_set or (k - 1) in lane_legs or not (1 <= k <= n - 2) or kind[k] == 0 \
                    or (k == 1 and (start_straight_m > 0 or start_turn)):
                continue
            kind[k] = BEFORE
            need_in[k] = _beyond_geometry(u[k - 1], u[k], R)[2]
            need_out[k] = 0.0
            lane_starts.add(k)
        inner = np.arange(1, n - 2)
        join[inner] = need_out[inner] + need_in[inner + 1] > ell[inner] * (1.0 - 1e-9)
        join[lane_joins] = True
    # a turn that does not fit its leg next to a run end is grouped with the end
    # a run's curve starts and ends on a straight of two steps of its control points along its
    # end directions (the B-spline's end tangent is its first / last chord)
    end_straight = END_STRAIGHT_STEPS * R * math.radians(STEP_DEG)
    start_need = _beyond_geometry(h0, u[0], R)[2] + 2.0 * end_straight if start_turn and start_straight_m <= 0 else 0.0
    end_need = _beyond_geometry(u[-1], h1, R)[2] + 2.0 * end_straight if end_turn else 0.0
    if n >= 3:
        if need_in[1] + start_need > ell[0] * (1.0 - 1e-9) or (start_turn and start_straight_m > 0):
            join[0] = True
        if need_out[n - 2] + end_need > ell[-1] * (1.0 - 1e-9):
            join[n - 2] = True
    if n == 2 and (start_need + end_need + start_straight_m > ell[0] * (1.0 - 1e-9)
                   or (start_turn and start_straight_m > 0)):
        join[0] = True

    if radius[1] != R and (join[0] or join[1]):
        # the wider first turn no longer fits its legs: a grouped turn takes the corner (at the
        # cruise radius), so the plan is the one the cruise radius gives (its needs decide the
        # groups, not the wider turn's)
        return plan_run(P, k_max_1_m, **again)
    # a sharp corner whose loop would leave its legs too far: a bulb where its legs have room
    # (a run's first leg keeps its climb-out or start turn, its last leg its end straight)
    bulbs = _plan_bulbs(P, u, ell, tau, kind, need_in, need_out, beta_t, radius, join, R,
                        ell[0] - max(start_straight_m, start_need, end_straight),
                        ell[-1] - max(end_need, end_straight))
    if _VECTORISED and not start_turn and not end_turn and start_straight_m <= 0 and not join.any() \
            and not bulbs:
        return _plan_simple(P, u, tau, kind, need_in, need_out, R, beta_t)
    b = PathBuilder(P[0], _heading(h0))
    node_s = np.zeros(n)
    ranges = {}  # node -> (s from, s to) to look for its closest point in
    if start_straight_m > 0 or start_turn:
        b.straight(max(start_straight_m, end_straight if start_turn else 0.0))
    if start_turn and not join[0]:
        # from the start direction onto the first leg, rejoined where a beyond turn would
        # (two steps later: the curve starts on a straight along the start direction)
        _dubins_onto(b, P[0] + start_need * u[0], _heading(u[0]), R)
    def group(i):
        """The grouped turn from vertex i (passed along its incoming leg, or the run start)
        to the vertex j where the joined legs end; returns j."""
        j = i
        while j < n - 1 and join[j]:
            j += 1
        s0 = b.s
        if (j == i + 1 and 0 < i and j < n - 1 and i not in lane_set and j not in lane_starts
                and abs(abs(tau[i] + tau[j]) - math.pi) <= math.radians(LANE_TURN_TOLERANCE_DEG)
                and tau[i] * tau[j] > 0):
            # a U-turn of a circuit (not a survey lane): a racetrack around the two corners,
            # passing each within its pass distance, where that is shorter or stays closer
            here = float(np.dot(b.p - P[i - 1], u[i - 1]))
            rt = _racetrack(b.p, P[i], P[j], u[i - 1], u[j], R, min(pm_flown[i], pm_flown[j]),
                            max(0.0, ell[i - 1] - here), ell[j] - (need_in[j + 1] if j + 1 < n - 1 else end_straight),
                            P[i - 1:j + 2], pass_b_m=max(pm[j] - inside_m - RACETRACK_EXIT_MARGIN_M, 0.0))
            if rt is not None:
                x_s, segs, x_e = rt
                b.straight_to(P[i] - x_s * u[i - 1])
                b.dubins(segs, R)
                b.p = P[j] + x_e * u[j]
                b.h = _heading(u[j])
                ranges[i] = ranges[j] = (s0, b.s)
                return j
        # onto the line of leg j a lead-in before P[j] (or rejoined after it), or onto the end
        # direction; the waypoints between passed at the headings that make it shortest
        d_j = u[j] if j < n - 1 else h1
        room = 0.5 * (ell[j] if j < n - 1 else ell[j - 1])
        leads = [f * lead for f in _LEAD_FRACTIONS if f * lead <= room] or [0.0]
        if j in lane_starts:
            # a lane start: the whole lead-in where the lane has room (ArduPlane overshoots the
            # roll-out; SITL, CMAC-grid's lane 10-11 with the search's choice: 86 %)
            leads = leads[:1]
        rejoins = []
        # the straight along leg j after the group, up to the next turn
        after = ell[j] - (need_in[j + 1] if j + 1 < n - 1 else end_straight) if j < n - 1 else 0.0
        if j == n - 1:  # the run's end: a straight along the end direction
            leads = [max(v, min(end_straight, room)) for v in leads]
        elif GROUP_SEARCH and (j - 1) not in lane_set and j not in lane_starts:
            rejoins = [f * R for f in _GROUP_REJOIN_STEPS if f * R <= after - 1e-6]
        if GROUP_SEARCH and j - i - 1 <= GROUP_SEARCH_MAX_INNER:
            room_in = float(np.dot(P[i] - b.p, u[i - 1])) if i > 0 else 0.0
            args = ((b.p.copy(), b.h), P, ell, i, j, u, d_j, leads, rejoins, max(room_in, 0.0), R, pm_flown)
            lane_group = i in lane_set or (i - 1) in lane_set or j in lane_starts
            found = _search_group(*args, lane=lane_group)
            if found is not None and not lane_group and _FOLLOW_GAIN > 0 \
                    and any(ell[m] >= _FOLLOW_MIN_M for m in range(i, j)):
                plain = _search_group(*args, lane=lane_group, follow=False)
                if plain is not None:
                    legs = [m for m in range(max(i - 1, 0), min(j + 1, n - 1)) if ell[m] >= _FOLLOW_MIN_M]
                    found = _keep_line_poses(found, plain, (b.p, b.h), P, i, u, ell, legs, R, after, d_j)
            if found is not None:
                x_s, edges, q, h_q, x_e, _ = found
                if i > 0:
                    b.straight_to(P[i] - x_s * u[i - 1])
                    if x_s > 0:
                        ranges[i] = (s0, None)
                    else:
                        node_s[i] = b.s
                s_first = None  # where the first edge ends
                for segs, pt, h_pt, node in edges[:-1]:
                    b.dubins(segs, R)
                    # exactly at the pose (the arcs' rounding): an inner waypoint, or a leg's line
                    b.p = np.asarray(pt, float).copy()
                    b.h = h_pt
                    if s_first is None:
                        s_first = b.s
                    if node is not None:
                        node_s[node] = b.s
                s_last = b.s  # where the last edge starts
                b.dubins(edges[-1][0], R)
                if s_first is None:
                    s_first = b.s
                b.p = np.asarray(q, float).copy()
                b.h = h_q
                # a first or last waypoint not flown through is passed by the first or last
                # edge (the search checks it): its closest point is looked for there only, not
                # on a later leg flown along its line that happens to pass it closer
                if x_e > 0:
                    ranges[j] = (s_last, b.s)
                else:
                    b.straight_to(P[j])
                    node_s[j] = b.s
                if i in ranges and ranges[i][1] is None:
                    ranges[i] = (s0, s_first)
                return j
        if i > 0:
            b.straight_to(P[i])
            node_s[i] = b.s
        # a group of more than two corners (a cluster of short legs): through every waypoint,
        # each entered along the leg that follows it
        for m in range(i + 1, j):
            _group_turn(b, P[m], u[m], [0.0], R, P[max(m - 1, 0):m + 2])
            node_s[m] = b.s
        if j > i + 1:
            i = j - 1
        drawn = P[max(i - 1, 0):min(j + 2, n)]
        _group_turn(b, P[j], d_j, leads, R, drawn)
        b.straight_to(P[j])
        node_s[j] = b.s
        return j

    i = group(0) if join[0] else 0
    while i < n - 1:
        # on leg i, after vertex i, to vertex k
        k = i + 1
        if k == n - 1:
            if end_turn:
                # the turn onto the end direction made before the end: a beyond turn flown
                # backwards, leaving the last leg as late as the radius allows
                here = float(np.dot(b.p - P[i], u[i]))  # past a climb-out already
                x = max(need_out[i] if i > 0 else 0.0, ell[i] - end_need, here)
                b.straight_to(P[i] + x * u[i])
                _dubins_onto(b, P[k] - end_straight * h1, _heading(h1), R)
            b.straight_to(P[k])
            node_s[k] = b.s
            break
        if join[k]:
            i = group(k)
            continue
        if kind[k] == FILLET:
            b.straight_to(P[k] - need_in[k] * u[i])
            s_a = b.s
            b.arc(tau[k], radius[k])
            node_s[k] = 0.5 * (s_a + b.s)
            # exact: the tangent point on the outgoing leg
            b.p = P[k] + need_in[k] * u[k]
            b.h = _heading(u[k])
        elif kind[k] == TIGHT:
            b.straight_to(P[k] - need_in[k] * u[i])
            r_k = radius[k]
            node_s[k] = b.s + r_k * math.atan2(need_in[k], r_k)
            sgn = 1.0 if tau[k] > 0 else -1.0
            b.arc(sgn * (abs(tau[k]) + beta_t[k]), r_k)
            b.arc(-sgn * beta_t[k], r_k)
            # exactly on the outgoing leg (the arcs' rounding)
            b.p = P[k] + need_out[k] * u[k]
            b.h = _heading(u[k])
        elif kind[k] == BULB:
            seg_in, h_w, seg_out = bulbs[k]
            b.straight_to(P[k] - need_in[k] * u[i])
            b.dubins(seg_in, radius[k])
            # exactly at the waypoint, then on the outgoing leg (the arcs' rounding)
            b.p = P[k].copy()
            b.h = h_w
            node_s[k] = b.s
            b.dubins(seg_out, radius[k])
            b.p = P[k] + need_out[k] * u[k]
            b.h = _heading(u[k])
        elif kind[k] == BEFORE:
            _before(b, P[k], u[i], u[k], radius[k])
            node_s[k] = b.s
        elif kind[k] == BEYOND:
            b.straight_to(P[k])
            node_s[k] = b.s
            _beyond(b, P[k], u[i], u[k], radius[k], P[k])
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
        plan = PlannedPath(plan.start, plan.pieces, np.maximum.accumulate(node_s), plan.g1)
    return plan
