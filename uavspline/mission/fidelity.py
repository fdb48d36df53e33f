"""Fidelity: how well a planned path, or a flown track, serves the mission that was drawn.

The definitions are those of the team's ``fidelity.md`` (see ``docs/fidelity.md`` in this
repository for how they are implemented and today's numbers):

- the **drawn route** (:func:`drawn_route`): home when the mission starts with a NAV_TAKEOFF
  (ArduPlane climbs out from where it stands; the takeoff item's own position is not flown),
  then every positioned nav item except a takeoff, in item order; DO_JUMP is not unrolled;
- **excursion**: the largest distance from the path (sampled every few metres) to the drawn
  route's polyline;
- **length ratio**: the planned route's length (the same construction on the planned mission)
  over the drawn route's;
- **closest approach** of the path to every drawn waypoint and loiter (not home, takeoff, land
  or DO_LAND_START);
- **leg followed along its line**: for every drawn leg at least ``min_leg_m`` long, the share of
  its ~5 m bins into which the midpoint of a path segment projects, within 10 m of the leg's
  line, with the segment within 20° of the line either way round.

Everything is horizontal, in a local east/north frame, vectorised with numpy; large inputs use
a k-d tree (scipy) so a 10,000-waypoint mission takes well under a second. Pure: no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from itertools import chain
import numpy as np

from uavspline.errors import InputError
from uavspline.geometry.ppoly import unique_sorted

#: MAV_CMD numbers whose item is a position on the map (when lat/lon are not both 0).
POSITIONED_NAV = frozenset({16, 17, 18, 19, 21, 22, 31, 189})
#: Drawn items whose closest approach is scored: waypoints and loiters.
SCORED_WAYPOINTS = frozenset({16, 17, 18, 19, 31})
NAV_TAKEOFF = 22

#: Defaults of ``fidelity.md``.
MIN_LEG_M = 200.0
BIN_M = 5.0
WITHIN_M = 10.0
ANGLE_DEG = 20.0
#: A planned path is sampled (and a track's segments split) at most this far apart: every 5 m
#: bin then holds at least one segment midpoint wherever the path runs along the leg, so a
#: straight path on the leg scores 100 % whatever the spacing of its waypoints or GPS fixes.
STEP_M = 2.5

#: Point x segment pairs below which distances are found by brute force.
_BRUTE_PAIRS = 2_000_000
#: Piece pairs up to which :func:`_segment_pairs` compares every pair (a few ms at the limit;
#: a 10-waypoint mission has ~50,000, the real missions of ../shared up to ~300,000) instead of
#: building k-d trees, whose import (scipy.spatial, ~0.3 s) a small mission's fidelity need not pay.
_BRUTE_PIECE_PAIRS = 400_000


# --------------------------------------------------------------------------- routes


@dataclass(frozen=True)
class DrawnRoute:
    """The route of a mission as a polyline in a local east/north frame.

    Attributes
    ----------
    points_en : ndarray (n, 2)
        East, north (m) of every point, in route order.
    item_index : ndarray (n,) of int
        Index into ``mission.items`` of the item each point is (0 for home).
    seq : ndarray (n,) of int
        That item's seq.
    command : ndarray (n,) of int
        That item's MAV_CMD.
    from_home : bool
        True when the route starts at home (the mission starts with a NAV_TAKEOFF).
    """

    points_en: np.ndarray
    item_index: np.ndarray
    seq: np.ndarray
    command: np.ndarray
    from_home: bool

    def __len__(self) -> int:
        return int(self.points_en.shape[0])

    @property
    def length_m(self) -> float:
        """Length of the polyline (m)."""
        return float(np.sum(np.hypot(*np.diff(self.points_en, axis=0).T))) if len(self) > 1 else 0.0

    @property
    def scored(self) -> np.ndarray:
        """Mask of the points whose closest approach is scored: waypoints and loiters, not home."""
        mask = np.isin(self.command, list(SCORED_WAYPOINTS))
        if self.from_home and len(self):
            mask[0] = False
        return mask


def fidelity_frame(mission):
    """The frame of ``fidelity.md``: centred on the first positioned nav item after home.

    ArduPilot rewrites item 0 with its own home, which is 0/0 until the GPS has a fix, so the
    frame does not depend on it.

    Raises
    ------
    InputError
        The mission has no positioned nav item.
    """
    from uavspline.mission.geo import LocalFrame

    start = 1 if mission.has_home else 0
    for it in mission.items[start:]:
        if _positioned(it):
            return LocalFrame(it.lat_deg, it.lon_deg)
    raise InputError("mission has no positioned nav item to centre the fidelity frame on")


def _positioned(it) -> bool:
    return (it.command in POSITIONED_NAV and not (it.lat_deg == 0.0 and it.lon_deg == 0.0)
            and math.isfinite(it.lat_deg) and math.isfinite(it.lon_deg))


def drawn_route(mission, frame=None) -> DrawnRoute:
    """The drawn route of ``mission`` in ``frame``.

    Home, when the first nav item after it is a NAV_TAKEOFF and home has a position, then every
    positioned nav item (MAV_CMD 16, 17, 18, 19, 21, 31, 189 with lat/lon not both 0) in item
    order; takeoffs are left out wherever they are (ArduPlane does not fly to a takeoff's
    position). DO_JUMP repeats are not unrolled.

    Parameters
    ----------
    mission : Mission
    frame : LocalFrame, optional
        Default: :func:`fidelity_frame`.

    Returns
    -------
    DrawnRoute

    Examples
    --------
    >>> from uavspline import LocalFrame, Mission, MissionItem
    >>> f = LocalFrame(-35.0, 149.0)
    >>> lat, lon, _ = f.enu_to_geodetic([0.0, 0.0, 300.0], [100.0, 400.0, 400.0])
    >>> m = Mission.from_items([MissionItem(0, 16, 0, lat_deg=-35.0, lon_deg=149.0)]
    ...     + [MissionItem(0, c, lat_deg=float(a), lon_deg=float(b)) for c, a, b in zip((22, 16, 16), lat, lon)])
    >>> r = drawn_route(m, f)
    >>> r.seq.tolist(), round(r.length_m, 6)
    ([0, 2, 3], 700.0)
    """
    from uavspline.mission.model import NAV_LAST, item_column

    items = mission.items
    if frame is None:
        frame = fidelity_frame(mission)
    # whole columns, not item by item: a smoothed mission has tens of thousands of items
    cmd = item_column(items, "command").astype(int)
    lat, lon = item_column(items, "lat_deg"), item_column(items, "lon_deg")
    keep = np.isin(cmd, list(POSITIONED_NAV)) & (cmd != NAV_TAKEOFF) & ~((lat == 0.0) & (lon == 0.0)) \
        & np.isfinite(lat) & np.isfinite(lon)
    from_home = False
    if mission.has_home and len(items):
        nav = np.flatnonzero(cmd[1:] < NAV_LAST)
        from_home = bool(nav.size and cmd[1 + nav[0]] == NAV_TAKEOFF and _positioned_home(items[0]))
        keep[0] = from_home
    idx = np.flatnonzero(keep)
    if idx.size:
        e, n, _ = frame.geodetic_to_enu(lat[idx], lon[idx], 0.0)
        pts = np.column_stack([e, n])
    else:
        pts = np.empty((0, 2))
    return DrawnRoute(points_en=pts, item_index=idx, seq=item_column(items, "seq").astype(int)[idx],
                      command=cmd[idx], from_home=from_home)


def _positioned_home(it) -> bool:
    return not (it.lat_deg == 0.0 and it.lon_deg == 0.0) and math.isfinite(it.lat_deg) and math.isfinite(it.lon_deg)


# --------------------------------------------------------------------------- geometry


def _as_points(name: str, a) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"{name} must be an (n, 2) array of east/north metres, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
        raise InputError(f"{name}[{bad}] is not finite")
    return p


def resample_polyline(points_en, max_step_m: float = STEP_M) -> np.ndarray:
    """The polyline with every segment split into equal pieces of at most ``max_step_m``.

    Every original vertex is kept; repeated vertices are dropped (a zero-length segment has no
    direction). The shape is unchanged.

    Examples
    --------
    >>> resample_polyline([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0]], 4.0)[:, 0].round(3).tolist()
    [0.0, 3.333, 6.667, 10.0]
    """
    p = _as_points("points_en", points_en)
    if not max_step_m > 0:
        raise InputError(f"max_step_m must be positive, got {max_step_m}")
    if len(p) < 2:
        return p.copy()
    d = np.diff(p, axis=0)
    L = np.hypot(d[:, 0], d[:, 1])
    keep = L > 0
    if not keep.all():
        p = np.vstack([p[:1], p[1:][keep]])
        d, L = d[keep], L[keep]
        if len(p) < 2:
            return p
    k = np.maximum(1, np.ceil(L / max_step_m - 1e-9)).astype(int)
    seg = np.repeat(np.arange(len(L)), k)
    start = np.cumsum(k) - k
    frac = (np.arange(seg.size) - start[seg]) / k[seg]
    out = p[:-1][seg] + frac[:, None] * d[seg]
    return np.vstack([out, p[-1:]])


def _seg_distance(P, A, B):
    """Distance from points P to segments AB (broadcast) and the parameter of the nearest point."""
    AB = B - A
    L2 = AB[..., 0] ** 2 + AB[..., 1] ** 2
    AP = P - A
    t = (AP[..., 0] * AB[..., 0] + AP[..., 1] * AB[..., 1]) / np.where(L2 > 0, L2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    dx = AP[..., 0] - t * AB[..., 0]
    dy = AP[..., 1] - t * AB[..., 1]
    return np.hypot(dx, dy), t


def distance_to_polyline(points_en, polyline_en, return_nearest: bool = False):
    """Exact horizontal distance from every point to a polyline.

    Parameters
    ----------
    points_en : array (m, 2)
    polyline_en : array (n, 2)
        n >= 1 vertices (one vertex: the distance to that point).
    return_nearest : bool
        Also return the nearest point of the polyline to each point.

    Returns
    -------
    dist : ndarray (m,)
    nearest : ndarray (m, 2), only with ``return_nearest``

    Notes
    -----
    Small inputs are brute force. Large ones split the polyline into pieces of half length at
    most ``H``, put the pieces' midpoints in a k-d tree and test the k nearest pieces exactly;
    a point is settled when its k-th nearest midpoint lies further than its best distance + H
    (no other piece can be closer), else k grows, and the few points left are brute force. The
    result is exact either way.

    Examples
    --------
    >>> distance_to_polyline([[5.0, 3.0], [-4.0, 0.0]], [[0.0, 0.0], [10.0, 0.0]]).tolist()
    [3.0, 4.0]
    """
    P = _as_points("points_en", points_en)
    V = _as_points("polyline_en", polyline_en)
    if len(V) == 0:
        raise InputError("polyline_en has no vertex")
    if len(V) == 1:
        V = np.vstack([V, V])
    A, B = V[:-1], V[1:]
    if len(P) == 0:
        return (np.empty(0), np.empty((0, 2))) if return_nearest else np.empty(0)
    seg, t, dist = _nearest(P, A, B)
    if not return_nearest:
        return dist
    return dist, A[seg] + t[:, None] * (B[seg] - A[seg])


def _nearest(P, A, B):
    """(segment index, parameter, distance) of the nearest segment AB to every point P."""
    if len(P) * len(A) <= _BRUTE_PAIRS:
        return _brute(P, A, B)
    return _tree_nearest(P, A, B)


def _brute(P, A, B):
    """(segment index, parameter, distance) of the nearest segment to every point, in chunks."""
    m = len(P)
    seg = np.empty(m, dtype=int)
    tt = np.empty(m)
    dist = np.empty(m)
    chunk = max(1, _BRUTE_PAIRS // max(len(A), 1))
    for s in range(0, m, chunk):
        Pc = P[s:s + chunk, None, :]
        d, t = _seg_distance(Pc, A[None], B[None])
        j = np.argmin(d, axis=1)
        r = np.arange(len(j))
        seg[s:s + chunk], tt[s:s + chunk], dist[s:s + chunk] = j, t[r, j], d[r, j]
    return seg, tt, dist


def _tree_nearest(P, A, B):
    from scipy.spatial import cKDTree

    L = np.hypot(*(B - A).T)
    total = float(L.sum())
    piece_m = max(10.0, total / 200_000.0)  # at most ~200k pieces in the tree
    k = np.maximum(1, np.ceil(L / piece_m)).astype(int)
    seg_of = np.repeat(np.arange(len(L)), k)
    start = np.cumsum(k) - k
    f0 = (np.arange(seg_of.size) - start[seg_of]) / k[seg_of]
    f1 = f0 + 1.0 / k[seg_of]
    D = B - A
    PA = A[seg_of] + f0[:, None] * D[seg_of]
    PB = A[seg_of] + f1[:, None] * D[seg_of]
    H = 0.5 * float(np.max(L / k)) * (1 + 1e-9) + 1e-9
    tree = cKDTree(0.5 * (PA + PB))
    n_pieces = len(PA)
    m = len(P)
    best = np.full(m, np.inf)
    best_piece = np.zeros(m, dtype=int)
    best_t = np.zeros(m)
    todo = np.arange(m)
    for kk in (8, 64, 512):
        if todo.size == 0:
            break
        kk = min(kk, n_pieces)
        dk, ik = tree.query(P[todo], k=kk)
        dk, ik = dk.reshape(len(todo), kk), ik.reshape(len(todo), kk)
        d, t = _seg_distance(P[todo][:, None, :], PA[ik], PB[ik])
        j = np.argmin(d, axis=1)
        r = np.arange(len(todo))
        better = d[r, j] < best[todo]
        upd = todo[better]
        best[upd] = d[r, j][better]
        best_piece[upd] = ik[r, j][better]
        best_t[upd] = t[r, j][better]
        settled = (kk == n_pieces) | (dk[:, -1] - H >= best[todo])
        todo = todo[~settled]
    if todo.size:
        pj, tj, dj = _brute(P[todo], PA, PB)
        best[todo], best_piece[todo], best_t[todo] = dj, pj, tj
    # back from the piece to its segment: the parameter along the whole segment
    seg = seg_of[best_piece]
    t_seg = f0[best_piece] + best_t * (f1[best_piece] - f0[best_piece])
    return seg, t_seg, best


def leg_shares(path_en, route_en, min_leg_m: float = MIN_LEG_M, *, bin_m: float = BIN_M,
               within_m: float = WITHIN_M, angle_deg: float = ANGLE_DEG, step_m: float = STEP_M):
    """Share of every long leg of a route that a path follows along its line.

    Each leg of ``route_en`` at least ``min_leg_m`` long is split into ``ceil(length / bin_m)``
    equal bins; a bin counts when the midpoint of a segment of the path (its segments split
    into equal pieces of at most ``step_m``, as :func:`resample_polyline`) projects into it,
    lies within ``within_m`` of the leg's line, and the segment's direction is within
    ``angle_deg`` of the line, either way round.

    Returns
    -------
    legs : ndarray (k,) of int
        Index of the first route point of every long leg.
    bins : ndarray (k,) of int
        Bins per leg.
    followed : ndarray (k,) of int
        Bins counted per leg.

    Notes
    -----
    The pieces of one path segment have their midpoints evenly spaced along it, so the ones
    that count for a leg form one run of consecutive pieces (two linear conditions, along and
    across); their midpoints step at most ``step_m`` along the leg, less than a bin, so they
    count every bin from the first one's to the last one's. Each (path segment, leg) pair near
    each other (found with a k-d tree) thus counts one interval of bins, and the intervals of
    a leg are merged with a difference array: the cost grows with the path's segments, not
    with its length over ``step_m``.

    Examples
    --------
    >>> legs, bins, got = leg_shares([[0.0, 2.0], [300.0, 2.0]], [[0.0, 0.0], [300.0, 0.0]])
    >>> legs.tolist(), bins.tolist(), got.tolist()
    ([0], [60], [60])
    """
    R = _as_points("route_en", route_en)
    if not (math.isfinite(min_leg_m) and min_leg_m >= 2 * bin_m):
        raise InputError(f"min_leg_m must be at least two bins ({2 * bin_m:g} m), got {min_leg_m}")
    if not 0 < step_m <= 0.5 * bin_m:
        raise InputError(f"step_m must be in (0, {0.5 * bin_m:g}] m (half a bin), got {step_m}")
    z = np.zeros(0, dtype=int)
    if len(R) < 2:
        return z, z.copy(), z.copy()
    d = np.diff(R, axis=0)
    L = np.hypot(d[:, 0], d[:, 1])
    legs = np.flatnonzero(L >= min_leg_m)
    nbins = np.ceil(L[legs] / bin_m - 1e-9).astype(int)
    followed = np.zeros(len(legs), dtype=int)
    T = np.asarray(path_en, dtype=float).reshape(-1, 2)
    T = _as_points("path_en", T)
    if len(T) >= 2:
        keep = np.r_[True, np.any(np.diff(T, axis=0) != 0, axis=1)]
        T = T[keep]
    if len(legs) == 0 or len(T) < 2:
        return legs, nbins, followed
    P0, P1 = T[:-1], T[1:]
    D = P1 - P0
    seg_len = np.hypot(D[:, 0], D[:, 1])
    k = np.maximum(1, np.ceil(seg_len / step_m - 1e-9)).astype(int)  # pieces per segment
    A, U, Lg = R[legs], d[legs] / L[legs, None], L[legs]
    si, li = _segment_pairs(P0, P1, A, R[legs + 1], within_m)
    if si.size == 0:
        return legs, nbins, followed
    u = D[si] / seg_len[si, None]
    cosang = np.abs(u[:, 0] * U[li, 0] + u[:, 1] * U[li, 1])
    ok = cosang >= math.cos(math.radians(angle_deg)) - 1e-12
    si, li = si[ok], li[ok]
    # piece i of segment s has its midpoint at P0 + (i + 0.5) / k * D: along and across the leg
    # that is a0 + i * da and c0 + i * dc
    rel = P0[si] - A[li]
    Ux, Uy = U[li, 0], U[li, 1]
    step = D[si] / k[si, None]
    a0 = (rel[:, 0] + 0.5 * step[:, 0]) * Ux + (rel[:, 1] + 0.5 * step[:, 1]) * Uy
    c0 = (rel[:, 0] + 0.5 * step[:, 0]) * Uy - (rel[:, 1] + 0.5 * step[:, 1]) * Ux
    da = step[:, 0] * Ux + step[:, 1] * Uy
    dc = step[:, 0] * Uy - step[:, 1] * Ux
    lo = np.zeros(len(si))
    hi = (k[si] - 1).astype(float)
    for v0, dv, vmin, vmax in ((a0, da, 0.0, Lg[li]), (c0, dc, -within_m, within_m)):
        lo, hi = _clip_range(lo, hi, v0, dv, vmin, vmax)
    # empty ranges stay empty, but finite (no inf x 0 below)
    lo, hi = np.clip(lo, -1.0, k[si]), np.clip(hi, -1.0, k[si])
    i_lo, i_hi = np.ceil(lo - 1e-9), np.floor(hi + 1e-9)
    # the end pieces checked exactly (the bounds above are found by division)
    for _ in range(2):
        for which in (0, 1):
            i = i_lo if which == 0 else i_hi
            a, c = a0 + i * da, c0 + i * dc
            good = (a >= 0) & (a <= Lg[li]) & (np.abs(c) <= within_m)
            if which == 0:
                i_lo = np.where(good | (i_lo > i_hi), i_lo, i_lo + 1)
            else:
                i_hi = np.where(good | (i_lo > i_hi), i_hi, i_hi - 1)
    live = i_lo <= i_hi
    si, li, i_lo, i_hi = si[live], li[live], i_lo[live], i_hi[live]
    a0, da = a0[live], da[live]
    width = Lg[li] / nbins[li]
    b1 = np.minimum((np.maximum(a0 + i_lo * da, 0.0) / width).astype(int), nbins[li] - 1)
    b2 = np.minimum((np.maximum(a0 + i_hi * da, 0.0) / width).astype(int), nbins[li] - 1)
    first, last = np.minimum(b1, b2), np.maximum(b1, b2)
    offset = np.concatenate([[0], np.cumsum(nbins)])
    cover = np.zeros(offset[-1] + 1, dtype=np.int64)
    np.add.at(cover, offset[li] + first, 1)
    np.add.at(cover, offset[li] + last + 1, -1)
    hit = np.cumsum(cover[:-1]) > 0
    followed = np.add.reduceat(hit.astype(int), offset[:-1]) if len(legs) else followed
    return legs, nbins, followed


def _clip_range(lo, hi, v0, dv, vmin, vmax):
    """Narrow [lo, hi] to the real i with vmin <= v0 + i * dv <= vmax (empty: lo > hi)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r1 = (vmin - v0) / dv
        r2 = (vmax - v0) / dv
    flat = dv == 0
    inside = (v0 >= vmin) & (v0 <= vmax)
    new_lo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(r1, r2))
    new_hi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(r1, r2))
    return np.maximum(lo, new_lo), np.minimum(hi, new_hi)


def _segment_pairs(P0, P1, A, B, radius_m):
    """All (path segment, leg) index pairs whose segments come within ``radius_m`` (a superset:
    pieces of both near each other, found by comparing every pair of pieces when there are
    few, else with a k-d tree)."""
    def pieces(S0, S1, size):
        L = np.hypot(*(S1 - S0).T)
        k = np.maximum(1, np.ceil(L / size)).astype(int)
        of = np.repeat(np.arange(len(S0)), k)
        f = (np.arange(of.size) - (np.cumsum(k) - k)[of] + 0.5) / k[of]
        return S0[of] + f[:, None] * (S1 - S0)[of], of, 0.5 * float(np.max(L / k))

    total = float(np.sum(np.hypot(*(P1 - P0).T))) + float(np.sum(np.hypot(*(B - A).T)))
    size = max(20.0, total / 400_000.0)  # at most a few hundred thousand pieces
    m1, of1, h1 = pieces(P0, P1, size)
    m2, of2, h2 = pieces(A, B, size)
    r = radius_m + h1 + h2 + 1e-6
    ij = _pairs_within(m1, m2, r)
    if ij is None:
        from scipy.spatial import cKDTree

        pairs = cKDTree(m1).sparse_distance_matrix(cKDTree(m2), r, output_type="ndarray")
        ij = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
    key = unique_sorted(np.sort(of1[ij[0]].astype(np.int64) * len(A) + of2[ij[1]]))
    return key // len(A), key % len(A)


def _pairs_within(X, Y, r):
    """Index arrays (i, j) of the point pairs ``X[i]``, ``Y[j]`` at most ``r`` apart, in any
    order, by comparing every pair (importing scipy.spatial costs ~0.3 s of start-up, more than
    a small mission's fidelity); None when there are too many pairs or a pair lies so near
    ``r`` that rounding could put it on either side (the k-d tree then decides, as it did)."""
    if not len(X) * len(Y) <= _BRUTE_PIECE_PAIRS or not (np.isfinite(X).all() and np.isfinite(Y).all()):
        return None
    dx = X[:, None, 0] - Y[None, :, 0]
    dy = X[:, None, 1] - Y[None, :, 1]
    d2 = dx * dx + dy * dy
    r2 = r * r
    if np.any((d2 > r2 * (1.0 - 1e-9)) & (d2 <= r2 * (1.0 + 1e-9))):
        return None
    i, j = np.nonzero(d2 <= r2)
    return i.astype(np.int64), j.astype(np.int64)


def _max_sampled_distance(V, step_m, drawn_en):
    """Largest distance to the polyline ``drawn_en`` over the points of the polyline ``V`` (no
    repeated vertices) sampled as :func:`resample_polyline` does, without evaluating most of them.

    Branch and bound over runs of samples between two evaluated ones a, b (Δ apart): the
    distance along them is at most (d_a + d_b + Δ) / 2 (it is 1-Lipschitz) and at most the
    larger distance of a and b to either one's nearest drawn segment (the distance to one
    segment is convex along a line). Runs whose bound does not beat the best point found are
    dropped; the others are split at their middle sample. The result is the sampled maximum.

    Returns (distance, point, nearest point of the drawn polyline).
    """
    Dr = drawn_en if len(drawn_en) > 1 else np.vstack([drawn_en, drawn_en])
    DA, DB = Dr[:-1], Dr[1:]
    if len(V) == 1:
        seg, t, dist = _nearest(V, DA, DB)
        return float(dist[0]), V[0], DA[seg[0]] + t[0] * (DB[seg[0]] - DA[seg[0]])
    D = np.diff(V, axis=0)
    k = np.maximum(1, np.ceil(np.hypot(*D.T) / step_m - 1e-9)).astype(int)
    seg_v, t_v, d_v = _nearest(V, DA, DB)
    best_i = int(np.argmax(d_v))
    best = (float(d_v[best_i]), V[best_i], DA[seg_v[best_i]] + t_v[best_i] * (DB[seg_v[best_i]] - DA[seg_v[best_i]]))
    # live runs: path segment s, sample indices ia < ib (0..k[s]) with their distance and nearest segment
    s = np.arange(len(D))
    ia, ib = np.zeros(len(D), dtype=np.int64), k.astype(np.int64)
    da_, db_ = d_v[:-1], d_v[1:]
    na, nb = seg_v[:-1], seg_v[1:]
    while s.size:
        pa = V[s] + (ia / k[s])[:, None] * D[s]
        pb = V[s] + (ib / k[s])[:, None] * D[s]
        gap = np.hypot(*(pb - pa).T)
        bound = 0.5 * (da_ + db_ + gap)
        for S in (na, nb):
            conv = np.maximum(_seg_distance(pa, DA[S], DB[S])[0], _seg_distance(pb, DA[S], DB[S])[0])
            bound = np.minimum(bound, conv)
        live = (bound > best[0] + 1e-9) & (ib - ia > 1)
        s, ia, ib, da_, db_, na, nb = (x[live] for x in (s, ia, ib, da_, db_, na, nb))
        if not s.size:
            break
        im = (ia + ib) // 2
        pm = V[s] + (im / k[s])[:, None] * D[s]
        seg_m, t_m, d_m = _nearest(pm, DA, DB)
        j = int(np.argmax(d_m))
        if d_m[j] > best[0]:
            best = (float(d_m[j]), pm[j], DA[seg_m[j]] + t_m[j] * (DB[seg_m[j]] - DA[seg_m[j]]))
        s = np.r_[s, s]
        ia, ib = np.r_[ia, im], np.r_[im, ib]
        da_, db_ = np.r_[da_, d_m], np.r_[d_m, db_]
        na, nb = np.r_[na, seg_m], np.r_[seg_m, nb]
    return best


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class WaypointFidelity:
    """Closest approach of the path to one drawn waypoint or loiter.

    Attributes
    ----------
    seq, command : int
    east_m, north_m : float
        The waypoint in the local frame.
    distance_m : float
        Smallest horizontal distance from the path to it.
    """

    seq: int
    command: int
    east_m: float
    north_m: float
    distance_m: float


@dataclass(frozen=True)
class LegFidelity:
    """How much of one long drawn leg the path follows along its line.

    Attributes
    ----------
    from_seq, to_seq : int
        Seqs of the leg's ends (0 for home).
    length_m : float
    bins : int
        Bins of at most 5 m the leg is split into.
    bins_followed : int
        Bins a path segment counts in.
    """

    from_seq: int
    to_seq: int
    length_m: float
    bins: int
    bins_followed: int

    @property
    def share(self) -> float:
        """Followed share, 0..1."""
        return self.bins_followed / self.bins if self.bins else 0.0


@dataclass(frozen=True)
class FidelityReport:
    """Fidelity of a path (planned, or a flown track) to a drawn mission.

    Attributes
    ----------
    excursion_m : float
        Largest distance from the path to the drawn route's polyline.
    excursion_en, excursion_nearest_en : tuple of float or None
        Where on the path it is, and the nearest point of the drawn route.
    drawn_length_m : float
    planned_length_m : float or None
        Length of the planned route (None for a flown track).
    waypoints : tuple of WaypointFidelity
    legs : tuple of LegFidelity
        Drawn legs at least ``min_leg_m`` long.
    min_leg_m : float
    turn_radius_m : float or None
        The planning turn radius, to express the excursion in turn radii.
    """

    excursion_m: float
    excursion_en: tuple | None
    excursion_nearest_en: tuple | None
    drawn_length_m: float
    planned_length_m: float | None
    waypoints: tuple
    legs: tuple
    min_leg_m: float = MIN_LEG_M
    turn_radius_m: float | None = None

    @property
    def length_ratio(self) -> float | None:
        if self.planned_length_m is None or self.drawn_length_m <= 0:
            return None
        return self.planned_length_m / self.drawn_length_m

    @property
    def excursion_turn_radii(self) -> float | None:
        return self.excursion_m / self.turn_radius_m if self.turn_radius_m else None

    @property
    def worst_waypoint(self) -> WaypointFidelity | None:
        return max(self.waypoints, key=lambda w: w.distance_m, default=None)

    @property
    def leg_share_mean(self) -> float | None:
        return float(np.mean([g.share for g in self.legs])) if self.legs else None

    @property
    def worst_leg(self) -> LegFidelity | None:
        return min(self.legs, key=lambda g: g.share, default=None)

    def to_dict(self) -> dict:
        """JSON-ready dict (the ``fidelity`` block of the smoothing report)."""
        w, g = self.worst_waypoint, self.worst_leg
        return {
            "excursion_m": self.excursion_m, "excursion_turn_radii": self.excursion_turn_radii,
            "excursion_en": None if self.excursion_en is None else list(self.excursion_en),
            "excursion_nearest_en": None if self.excursion_nearest_en is None else list(self.excursion_nearest_en),
            "drawn_length_m": self.drawn_length_m, "planned_length_m": self.planned_length_m,
            "length_ratio": self.length_ratio, "turn_radius_m": self.turn_radius_m,
            "min_leg_m": self.min_leg_m,
            "waypoint_distance_max_m": None if w is None else w.distance_m,
            "waypoint_distance_max_seq": None if w is None else w.seq,
            "leg_share_mean": self.leg_share_mean,
            "leg_share_min": None if g is None else g.share,
            "leg_share_min_seqs": None if g is None else [g.from_seq, g.to_seq],
            "waypoints": [{"seq": x.seq, "command": x.command, "distance_m": x.distance_m} for x in self.waypoints],
            "legs": [{"from_seq": x.from_seq, "to_seq": x.to_seq, "length_m": x.length_m, "bins": x.bins,
                      "bins_followed": x.bins_followed, "share": x.share} for x in self.legs],
        }

    def lines(self) -> tuple[str, str]:
        """Two lines for people: the excursion (and in turn radii), the length ratio and the
        worst drawn waypoint; then the long legs' mean and worst followed share."""
        first = (f"excursion {self.excursion_m:.0f} m from the drawn legs"
                 + (f" ({self.excursion_turn_radii:.1f} turn radii)" if self.turn_radius_m else ""))
        if self.length_ratio is not None:
            first += f"; length x{self.length_ratio:.2f} the drawn route"
        w = self.worst_waypoint
        if w is not None:
            first += f"; worst drawn waypoint passed {w.distance_m:.1f} m away (seq {w.seq})"
        g = self.worst_leg
        if g is None:
            return first, f"no drawn leg of {self.min_leg_m:.0f} m or more"
        return first, (f"{len(self.legs)} drawn leg(s) >= {self.min_leg_m:.0f} m followed along their line "
                       f"{100 * self.leg_share_mean:.0f} % on average, worst {100 * g.share:.0f} % "
                       f"(leg {g.from_seq}->{g.to_seq}, {g.length_m:.0f} m)")

    def summary(self) -> str:
        """:meth:`lines` as one line."""
        return "; ".join(self.lines())


# --------------------------------------------------------------------------- entry points


def path_fidelity(drawn: DrawnRoute, path_en, *, planned_length_m: float | None = None,
                  turn_radius_m: float | None = None, min_leg_m: float = MIN_LEG_M,
                  step_m: float = STEP_M) -> FidelityReport:
    """Fidelity of a path (a planned route, or a flown track) to a drawn route.

    Parameters
    ----------
    drawn : DrawnRoute
    path_en : array (m, 2)
        The path or track in the same frame, as a polyline (sampled points of a track in time
        order; a planned route's vertices). Its segments are split to at most ``step_m``.
    planned_length_m : float, optional
        Planned route length, for the length ratio (leave None for a track).
    turn_radius_m : float, optional
    min_leg_m : float
        Shortest drawn leg scored for following (``fidelity.md``: 200 m; issue 12 also asks
        for 4 turn radii).
    step_m : float
        Largest spacing of the samples the excursion is the largest of (<= 10 m; the leg
        shares always split the path's segments to at most :data:`STEP_M`).

    Returns
    -------
    FidelityReport

    Examples
    --------
    >>> r = DrawnRoute(np.array([[0.0, 0.0], [400.0, 0.0], [400.0, 400.0]]), np.arange(3),
    ...                np.arange(1, 4), np.array([16, 16, 16]), False)
    >>> path = [[0.0, 0.0], [300.0, 0.0], [400.0, 100.0], [400.0, 400.0]]  # cuts the corner
    >>> f = path_fidelity(r, path, planned_length_m=741.42)
    >>> f.worst_waypoint.seq, round(f.worst_waypoint.distance_m, 2)
    (2, 70.71)
    >>> [g.share for g in f.legs], round(f.length_ratio, 3)
    ([0.75, 0.75], 0.927)
    """
    if not step_m > 0 or step_m > 10.0:
        raise InputError(f"step_m must be in (0, 10] m (fidelity.md samples a path every <= 10 m), got {step_m}")
    path = _as_points("path_en", path_en)
    if len(path) == 0:
        raise InputError("path_en is empty: no path to score")
    if len(drawn) == 0:
        raise InputError("the drawn mission has no positioned nav item: nothing to score against")
    # repeated points (a track standing still) have no direction and add nothing
    path = path[np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]]
    exc, exc_at, exc_near = _max_sampled_distance(path, step_m, drawn.points_en)
    mask = drawn.scored
    wp_pts = drawn.points_en[mask]
    # the distance to the path's polyline: its samples lie on it, so they change nothing
    wp_d = distance_to_polyline(wp_pts, path) if len(wp_pts) else np.empty(0)
    waypoints = tuple(WaypointFidelity(int(s), int(c), float(x), float(y), float(d)) for s, c, (x, y), d in
                      zip(drawn.seq[mask], drawn.command[mask], wp_pts, wp_d))
    legs, bins, got = leg_shares(path, drawn.points_en, min_leg_m, )
    seg_len = np.hypot(*np.diff(drawn.points_en, axis=0).T) if len(drawn) > 1 else np.empty(0)
    leg_rows = tuple(LegFidelity(int(drawn.seq[i]), int(drawn.seq[i + 1]), float(seg_len[i]), int(b), int(g))
                     for i, b, g in zip(legs, bins, got))
    return FidelityReport(excursion_m=float(exc), excursion_en=tuple(map(float, exc_at)),
                          excursion_nearest_en=tuple(map(float, exc_near)), drawn_length_m=drawn.length_m,
                          planned_length_m=None if planned_length_m is None else float(planned_length_m),
                          waypoints=waypoints, legs=leg_rows, min_leg_m=float(min_leg_m),
                          turn_radius_m=None if turn_radius_m is None else float(turn_radius_m))


def mission_fidelity(original, planned, frame=None, *, turn_radius_m: float | None = None,
                     min_leg_m: float = MIN_LEG_M, step_m: float = STEP_M) -> FidelityReport:
    """Fidelity of a planned mission (e.g. the smoothed one) to the mission that was drawn.

    The path is the planned mission's route (:func:`drawn_route` of ``planned``: home after a
    takeoff, then its positioned nav items), sampled every ``step_m``; the length ratio is its
    length over the drawn route's.

    Parameters
    ----------
    original, planned : Mission
    frame : LocalFrame, optional
        Default: :func:`fidelity_frame` of ``original``.
    turn_radius_m, min_leg_m, step_m
        As in :func:`path_fidelity`.

    Examples
    --------
    >>> from uavspline import LocalFrame, Mission, MissionItem
    >>> f = LocalFrame(-35.0, 149.0)
    >>> def mission(east, north):  # home, then waypoints at these east/north metres
    ...     lat, lon, _ = f.enu_to_geodetic(east, north)
    ...     return Mission.from_items([MissionItem(0, 16, 0, lat_deg=-35.0, lon_deg=149.0)]
    ...                               + [MissionItem(0, 16, lat_deg=a, lon_deg=b) for a, b in zip(lat, lon)])
    >>> drawn = mission([0.0, 400.0, 400.0], [0.0, 0.0, 400.0])
    >>> planned = mission([0.0, 300.0, 400.0, 400.0], [0.0, 0.0, 100.0, 400.0])  # cuts the corner
    >>> r = mission_fidelity(drawn, planned, f)
    >>> round(r.length_ratio, 3), r.worst_waypoint.seq, round(r.worst_waypoint.distance_m, 1)
    (0.927, 2, 70.7)
    """
    if frame is None:
        frame = fidelity_frame(original)
    drawn = drawn_route(original, frame)
    route = drawn_route(planned, frame)
    if len(route) == 0:
        raise InputError("the planned mission has no positioned nav item: no path to score")
    connectors = jump_connector_items(original, planned)
    if not connectors:
        return path_fidelity(drawn, route.points_en, planned_length_m=route.length_m, turn_radius_m=turn_radius_m,
                             min_leg_m=min_leg_m, step_m=step_m)
    # A forever DO_JUMP's connector stands for its jump leg, which the drawn route leaves out
    # (repeats are not unrolled). The length: the planned route without it, so both routes run
    # alike (from the source to the item after the jump). The waypoints and legs: on the path
    # as flown, the connector ending at its target (not at the item after the jump, which the
    # route would join it to). The excursion: the route without it from the drawn legs, and the
    # connector from the drawn legs and its jump leg, the line the user drew for it.
    conn = sorted(chain.from_iterable(c for c, _, _ in connectors))
    keep = ~np.isin(route.item_index, conn)
    bare = route.points_en[keep]
    rep = path_fidelity(drawn, bare, planned_length_m=float(np.hypot(*np.diff(bare, axis=0).T).sum()),
                        turn_radius_m=turn_radius_m, min_leg_m=min_leg_m, step_m=step_m)
    flown = path_fidelity(drawn, _with_targets(route, planned, frame, connectors), turn_radius_m=turn_radius_m,
                          min_leg_m=min_leg_m, step_m=step_m)
    rep = replace(rep, waypoints=flown.waypoints, legs=flown.legs)
    for items, s_i, t_i in connectors:
        rep = _with_connector_excursion(rep, drawn, planned, frame, items, s_i, t_i, step_m)
    return rep


def _with_targets(route, planned, frame, connectors) -> np.ndarray:
    """The planned route's points with each connector's target right after its last point."""
    b = planned.items
    pts = list(route.points_en)
    at = {int(k): i for i, k in enumerate(route.item_index)}
    for items, _, t_i in sorted(connectors, key=lambda c: -c[0][-1]):
        e, n, _ = frame.geodetic_to_enu([b[t_i].lat_deg], [b[t_i].lon_deg], 0.0)
        pts.insert(at[items[-1]] + 1, np.array([float(e[0]), float(n[0])]))
    return np.asarray(pts, dtype=float)


def jump_connector_items(original, planned) -> list:
    """The dense waypoints of ``planned`` that close a forever DO_JUMP's loop (the pipeline's
    connectors, ``uavspline.mission.runs.jump_connectors``), found on the items alone: the
    plain waypoints right before a DO_JUMP that repeats forever, back to the DO items after
    the jump's drawn source (the nav item before the same DO_JUMP in ``original``). Returns
    ``[(planned item indices, source index, target index), ...]`` (indices into
    ``planned.items``); none for a mission whose jumps directly follow their sources.
    """
    from uavspline.mission.model import DO_JUMP, NAV_WAYPOINT
    from uavspline.mission.runs import jump_ends_at

    def forever_jumps(items):
        return [j for j, it in enumerate(items) if it.command == DO_JUMP and math.isfinite(it.param2)
                and math.trunc(it.param2) == -1 and math.isfinite(it.param1)]

    a, b = original.items, planned.items
    ja, jb = forever_jumps(a), forever_jumps(b)
    if not ja or len(ja) != len(jb):
        return []
    where = lambda it: (it.lat_deg, it.lon_deg, it.alt_m, it.command)  # noqa: E731
    out = []
    for j_in, j_out in zip(ja, jb):
        k = jump_ends_at(a, j_in)[0]
        if k < 0:
            continue
        m = j_out - 1
        dense = []
        while m >= 0 and b[m].command == NAV_WAYPOINT and where(b[m]) != where(a[k]):
            dense.append(m)
            m -= 1
        while m >= 0 and not b[m].is_nav:
            m -= 1
        t = jump_ends_at(b, j_out)[1]  # the first nav item at or after param1
        if dense and m >= 0 and where(b[m]) == where(a[k]) and 0 <= t < len(b):
            out.append((tuple(reversed(dense)), m, t))
    return out


def _with_connector_excursion(rep, drawn, planned, frame, items, s_i, t_i, step_m):
    """``rep`` with its excursion the connector's where that leaves the drawn legs and its
    jump leg (source to target) further."""
    b = planned.items
    seq = [s_i, *items, t_i]
    e, n, _ = frame.geodetic_to_enu([b[k].lat_deg for k in seq], [b[k].lon_deg for k in seq], 0.0)
    conn = resample_polyline(np.column_stack([e, n]), step_m)
    d_route, near_route = distance_to_polyline(conn, drawn.points_en, return_nearest=True) \
        if len(drawn) else (np.full(len(conn), np.inf), np.zeros((len(conn), 2)))
    d_jump, near_jump = distance_to_polyline(conn, conn[[0, -1]], return_nearest=True)
    d = np.minimum(d_route, d_jump)
    i = int(np.argmax(d))
    if d[i] <= rep.excursion_m:
        return rep
    nearest = near_route[i] if d_route[i] <= d_jump[i] else near_jump[i]
    return replace(rep, excursion_m=float(d[i]), excursion_en=tuple(map(float, conn[i])),
                   excursion_nearest_en=tuple(map(float, nearest)))


def track_fidelity(original, track_en, frame, *, turn_radius_m: float | None = None,
                   min_leg_m: float = MIN_LEG_M, step_m: float = STEP_M) -> FidelityReport:
    """Fidelity of a flown track (east/north in ``frame``, time order, GPS fix only) to the drawn
    mission: :func:`path_fidelity` without a length ratio."""
    return path_fidelity(drawn_route(original, frame), track_en, turn_radius_m=turn_radius_m,
                         min_leg_m=min_leg_m, step_m=step_m)


__all__ = ["DrawnRoute", "FidelityReport", "LegFidelity", "WaypointFidelity", "distance_to_polyline",
           "drawn_route", "fidelity_frame", "jump_connector_items", "leg_shares", "mission_fidelity", "path_fidelity",
           "resample_polyline", "track_fidelity", "POSITIONED_NAV", "SCORED_WAYPOINTS"]
