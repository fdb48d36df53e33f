"""Curvature bounding of a polyline: the single-peak and double-peak solutions, and the loop.

The state is the waypoint polyline itself; the curve is always the uniform cubic B-spline of
that polyline with midpoints inserted (see :mod:`uavspline.corner`), so the peak curvature of
the corner at vertex ``V`` depends only on ``V`` and its two neighbours. Fixing one corner
changes its neighbours' legs, so the loop re-evaluates every corner after each phase.

Solutions
---------
single
    Move ``V`` toward the point ``o`` of the chord ``AC`` where the bisector of the corner
    meets it (``o = (|VC| A + |VA| C) / (|VA| + |VC|)``) until the peak equals ``k_max``
    (the chapter's Eq. 9.15-9.16). The chapter moves along the perpendicular to the chord;
    its foot can lie outside the chord for an obtuse triangle, where the motion sharpens the
    corner instead. The bisector foot coincides with it for equal legs, always lies inside
    the chord, and still works for reversals. At ``l = 1`` the corner is straight (k = 0),
    so a feasible point always exists.
double
    Replace ``V`` by ``P2 = V + lam (A - V)`` and ``P4 = V + lam (C - V)`` (a similar, smaller
    triangle, Eq. 9.18-9.19; the chapter's beta is ``lam``) and take the ``lam`` of the shortest
    path among those that make both new corners feasible (Eq. 9.17); the path length
    ``L1 + L2 - lam (L1 + L2 - L0)`` falls with ``lam``, so that is the largest feasible one.
    ``lam`` is capped at 1/2, which keeps both new vertices on the corner's own half-legs
    (between the leg midpoints and the vertex), so the neighbours' corners change least. The
    new corners' angles are ``pi - gamma_A`` and ``pi - gamma_C``, gentler than the original.
auto
    The double-peak solution where one exists (it stays closest to the legs), the
    single-peak solution elsewhere. Vertices created by a double-peak step are only moved by
    the single-peak solution afterwards, so the polyline grows at most by the number of
    corners.

The loop
--------
Each phase picks a set of violating corners no two of which are adjacent (their fixes move
different vertices and read only fixed ones), fixes them all at once, and re-evaluates. The
choice is a maximal independent set by priority, the priority a hash of the position
mirrored about the middle of the polyline: deterministic, O(log n) rounds, and symmetric,
so a reversed polyline gives the reversed curve. After ``max_phases`` phases without
convergence (a polyline whose legs are far shorter than the turn radius), each further phase
deletes the picked violating vertices instead; that strictly shrinks the polyline, so the
loop terminates on every input, in the limit with the straight chord, which is feasible.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavspline.corner import _corner_so, _peak_so

__all__ = ["BoundResult", "bound_polyline"]

_BISECT_ITERS = 34  # 2**-34 ~ 6e-11 of the motion: far below any flight tolerance
_LAMBDA_GRID = np.array([0.5, 0.42, 0.35, 0.28, 0.22, 0.17, 0.13, 0.1, 0.07, 0.05, 0.03, 0.015])
_FLATTEN = 0.9
_MERGE_REL = 1e-9
_RELAX = 0.85
_RELAX_FLOOR = 0.3
_TARGET = 1.0 - 1e-9  # aim slightly under k_max so rounding never leaves a corner over it


@dataclass(frozen=True)
class BoundResult:
    """Result of :func:`bound_polyline`.

    Attributes
    ----------
    points : ndarray, shape (m, 2)
        The bounded polyline (the control polygon before midpoint insertion).
    origin : ndarray, shape (m,)
        For each vertex, the (fractional) index of the input vertex it stands for; strictly
        increasing. A double-peak pair stands at ``i - 1/4`` and ``i + 1/4``.
    corner_k : ndarray, shape (m-2,)
        Exact peak curvature of every corner of the result (1/m).
    phases : int
        Phases the loop ran.
    n_single, n_double, n_deleted : int
        How many corner fixes of each kind were applied.
    """

    points: np.ndarray
    origin: np.ndarray
    corner_k: np.ndarray
    phases: int
    n_single: int
    n_double: int
    n_deleted: int


def _corner_k(p):
    if len(p) < 3:
        return np.zeros(0)
    L1, r, s, omc = _corner_so(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = _peak_so(L1, r, s, omc)[0]
    # A zero-length leg (two vertices met) gives NaN: as sharp as it gets.
    return np.where(np.isnan(k), np.inf, k)


def _triple_k(a, v, c):
    """Peak curvature of the corners (a, v, c), arrays of shape (k, 2) each."""
    d1 = v - a
    d2 = c - v
    l1 = np.hypot(d1[:, 0], d1[:, 1])
    l2 = np.hypot(d2[:, 0], d2[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        ua = -d1 / l1[:, None]
        ub = d2 / l2[:, None]
        s = np.abs(ua[:, 0] * ub[:, 1] - ua[:, 1] * ub[:, 0])
        dx = ua[:, 0] - ub[:, 0]
        dy = ua[:, 1] - ub[:, 1]
        omc = 0.5 * (dx * dx + dy * dy)
        # Canonical (shorter leg first) so that both orientations compute identical bits.
        lo = np.minimum(l1, l2)
        hi = np.maximum(l1, l2)
        k = _peak_so(lo, hi / lo, s, omc)[0]
    degenerate = (l1 == 0) | (l2 == 0)
    return np.where(degenerate, np.inf, np.where(np.isnan(k), np.inf, k))


def _mirror_hash(m_corners):
    """Pseudo-random priority of each corner, equal for mirror positions (c, m-1-c)."""
    c = np.arange(m_corners, dtype=np.uint64)
    key = np.minimum(c, np.uint64(m_corners - 1) - c)
    # splitmix64 finalizer: well-mixed, deterministic.
    with np.errstate(over="ignore"):
        z = key + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return z


def _independent_set(viol, phase):
    """A maximal set of violating corners, no two adjacent (except a mirror-tied middle pair)."""
    m = viol.size
    prio = _mirror_hash(m) ^ np.uint64(phase * 0x2545F4914F6CDD1D & 0xFFFFFFFFFFFFFFFF)
    # Mirror positions must keep equal priority: re-derive from the mirrored key.
    prio = np.minimum(prio, prio[::-1])
    avail = viol.copy()
    picked = np.zeros(m, dtype=bool)
    for _ in range(64):
        if not avail.any():
            break
        p = np.where(avail, prio, np.uint64(0)).astype(np.uint64)
        left = np.concatenate(([np.uint64(0)], p[:-1]))
        right = np.concatenate((p[1:], [np.uint64(0)]))
        lav = np.concatenate(([False], avail[:-1]))
        rav = np.concatenate((avail[1:], [False]))
        win = avail & (~lav | (p >= left)) & (~rav | (p >= right))
        picked |= win
        blocked = win.copy()
        blocked[1:] |= win[:-1]
        blocked[:-1] |= win[1:]
        avail &= ~blocked
    return np.flatnonzero(picked)


def _single_moves(p, ci, k_target):
    """New positions of the vertices of corners ``ci`` by the single-peak solution."""
    a, v, c = p[ci], p[ci + 1], p[ci + 2]
    l1 = np.hypot(*(v - a).T)
    l2 = np.hypot(*(c - v).T)
    # Symmetric in (a, c) so a reversed polyline computes the same bits.
    o = (l2[:, None] * a + l1[:, None] * c) / (l1 + l2)[:, None]
    step = o - v
    lo = np.zeros(len(ci))
    hi = np.ones(len(ci))
    k0 = _triple_k(a, v, c)
    with np.errstate(divide="ignore", invalid="ignore"):
        guess = np.clip(1.0 - k_target / k0, 0.0, 1.0)  # Eq. 9.16
    kg = _triple_k(a, v + guess[:, None] * step, c)
    ok = kg <= k_target
    hi = np.where(ok, guess, hi)
    lo = np.where(ok, lo, guess)
    for _ in range(_BISECT_ITERS):
        mid = 0.5 * (lo + hi)
        km = _triple_k(a, v + mid[:, None] * step, c)
        ok = km <= k_target
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    return v + hi[:, None] * step, hi


def _pair_moves(p, ci, k_target):
    """Joint fix of adjacent corners ``ci`` and ``ci + 1`` (polygon A, V1, V2, C).

    Used only for the mirror-tied middle pair, which a symmetric choice cannot split. Both
    vertices move toward their own single-peak targets with one shared fraction, the smallest
    that makes both corners feasible. Where even the full motion is not feasible (each target
    assumed the other vertex fixed), both slide toward the chord AC instead, to the points
    dividing it as the legs divide the polygon; at the end of that motion the chain is
    straight (k = 0), so a feasible fraction always exists.
    """
    a, v1, v2, c = p[ci], p[ci + 1], p[ci + 2], p[ci + 3]
    la = np.hypot(*(v1 - a).T)
    lm = np.hypot(*(v2 - v1).T)
    lc = np.hypot(*(c - v2).T)
    o1 = (lm[:, None] * a + la[:, None] * v2) / (la + lm)[:, None]
    o2 = (lc[:, None] * v1 + lm[:, None] * c) / (lm + lc)[:, None]
    tot = la + lm + lc
    t1 = ((lm + lc) / tot)[:, None]
    t2 = ((la + lm) / tot)[:, None]
    q1 = t1 * a + (1.0 - t1) * c
    q2 = (1.0 - t2) * a + t2 * c

    def feasible(s1, s2, f):
        w1 = v1 + f[:, None] * s1
        w2 = v2 + f[:, None] * s2
        return np.maximum(_triple_k(a, w1, w2), _triple_k(w1, w2, c)) <= k_target

    n = len(ci)
    s1, s2 = o1 - v1, o2 - v2
    # The own targets can collide (a symmetric U-turn sends both to one point), so look for
    # the first feasible fraction on a grid, then refine below it.
    hi = np.full(n, np.nan)
    for g in np.linspace(0.1, 1.0, 10)[::-1]:
        good = feasible(s1, s2, np.full(n, g))
        hi = np.where(good, g, hi)
    own = ~np.isnan(hi)
    s1 = np.where(own[:, None], s1, q1 - v1)
    s2 = np.where(own[:, None], s2, q2 - v2)
    hi = np.where(own, hi, 1.0)
    lo = np.where(own, hi - 0.1, 0.0)
    for _ in range(_BISECT_ITERS):
        mid = 0.5 * (lo + hi)
        good = feasible(s1, s2, mid)
        hi = np.where(good, mid, hi)
        lo = np.where(good, lo, mid)
    f = hi
    return v1 + f[:, None] * s1, v2 + f[:, None] * s2


def _double_moves(p, ci, k_target):
    """Double-peak solution for corners ``ci``: (feasible, P2, P4)."""
    a, v, c = p[ci], p[ci + 1], p[ci + 2]
    n = len(ci)
    best = np.zeros(n)
    bad = np.zeros(n)  # a smaller-than-best infeasible lam, for refinement
    found = np.zeros(n, dtype=bool)

    def feasible(lam):
        p2 = v + lam[:, None] * (a - v)
        p4 = v + lam[:, None] * (c - v)
        k = np.maximum(_triple_k(a, p2, p4), _triple_k(p2, p4, c))
        return k <= k_target

    prev = np.full(n, _LAMBDA_GRID[0])
    for lam in _LAMBDA_GRID:
        todo = ~found
        if not todo.any():
            break
        lam_v = np.full(n, lam)
        ok = feasible(lam_v) & todo
        best = np.where(ok, lam, best)
        bad = np.where(ok, np.where(lam == _LAMBDA_GRID[0], lam, prev), bad)
        found |= ok
        prev = lam_v
    # Refine toward the larger (shorter-path) side between the feasible grid value and the
    # infeasible one above it.
    refine = found & (bad > best)
    if refine.any():
        lo = best.copy()
        hi = bad.copy()
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            ok = feasible(mid)
            lo = np.where(refine & ok, mid, lo)
            hi = np.where(refine & ~ok, mid, hi)
        best = np.where(refine, lo, best)
    p2 = v + best[:, None] * (a - v)
    p4 = v + best[:, None] * (c - v)
    return found, p2, p4


def bound_polyline(points, k_max, method="auto", max_phases=60):
    """Bound the corner curvature of a polyline's midpoint B-spline to ``k_max``.

    Internal: inputs are assumed validated (finite, (n, 2), no repeated consecutive points,
    ``k_max`` > 0) by :func:`uavspline.smooth_polyline`.

    Returns
    -------
    BoundResult
    """
    p = np.array(points, dtype=np.float64)
    origin = np.arange(len(p), dtype=np.float64)
    split = np.zeros(len(p), dtype=bool)  # vertex created by a double-peak step
    # How often each vertex was moved. A corner that its neighbours' fixes keep pushing back
    # over the bound is aimed progressively lower, which gives the next fix slack to absorb:
    # without it two sharp neighbours can trade the violation back and forth forever.
    fixes = np.zeros(len(p), dtype=np.intp)
    k_target = k_max * _TARGET
    n_single = n_double = n_deleted = 0
    phase = 0
    tiny = _MERGE_REL * float(np.max(np.abs(p - p[0]))) if len(p) else 0.0
    while True:
        # Vertices the fixes brought together (a collinear chain can keep one a hair apart
        # with k = 0) are merged: a near-zero leg leaves the curve a near-zero speed.
        step = np.hypot(*np.diff(p, axis=0).T)
        close = step <= tiny
        if close.any():
            # Merge each close pair into its midpoint (an end point stays put): symmetric under
            # reversal, unlike keeping either one.
            i = np.flatnonzero(close)
            i = i[np.concatenate(([True], np.diff(i) > 1))]  # chains: one pair per phase
            mid = 0.5 * (p[i] + p[i + 1])
            mid = np.where((i == 0)[:, None], p[i], mid)
            mid = np.where((i + 1 == len(p) - 1)[:, None], p[i + 1], mid)
            p[i] = mid
            origin[i] = 0.5 * (origin[i] + origin[i + 1])
            keep = np.ones(len(p), dtype=bool)
            keep[i + 1] = False
            last = i + 1 == len(p) - 1
            keep[i[last]] = False
            keep[i[last] + 1] = True
            p, origin, split, fixes = p[keep], origin[keep], split[keep], fixes[keep]
        k = _corner_k(p)
        viol = k > k_target
        if not viol.any():
            break
        ci = _independent_set(viol, phase)
        phase += 1
        if phase > max_phases:
            # Legs far shorter than the turn: cut the picked vertices out altogether.
            keep = np.ones(len(p), dtype=bool)
            keep[ci + 1] = False
            p, origin, split, fixes = p[keep], origin[keep], split[keep], fixes[keep]
            n_deleted += len(ci)
            continue
        # A mirror-tied middle pair (the only adjacent picks) is fixed jointly.
        adjacent = np.flatnonzero(np.diff(ci) == 1)
        if adjacent.size:
            pair = ci[adjacent]
            p[pair + 1], p[pair + 2] = _pair_moves(p, pair, k_target)
            fixes[pair + 1] += 1
            fixes[pair + 2] += 1
            n_single += 2 * len(pair)
            keep = np.ones(len(ci), dtype=bool)
            keep[adjacent] = keep[adjacent + 1] = False
            ci = ci[keep]
        use_double = np.zeros(len(ci), dtype=bool)
        if method in ("auto", "double") and len(ci):
            cand = ~split[ci + 1]
            if cand.any():
                found, p2, p4 = _double_moves(p, ci[cand], k_target)
                use_double[np.flatnonzero(cand)[found]] = True
                p2, p4 = p2[found], p4[found]
        single = ~use_double
        delete = np.zeros(len(p), dtype=bool)
        if single.any():
            cs = ci[single]
            tgt = k_target * np.maximum(_RELAX_FLOOR, _RELAX ** fixes[cs + 1])
            moved, frac = _single_moves(p, cs, tgt)
            p[cs + 1] = moved
            fixes[cs + 1] += 1
            # A corner that must be all but straightened is better removed: the chord AC as
            # one leg instead of two collinear ones keeps its neighbours' legs long.
            # An exact reversal (k = inf) cannot be eased by sliding its vertex: the motion
            # jumps from a cusp to straight. Remove it.
            flat = (frac >= _FLATTEN) | ~np.isfinite(k[cs])
            delete[cs[flat] + 1] = True
            n_single += int((~flat).sum())
            n_deleted += int(flat.sum())
        if use_double.any():
            cd = ci[use_double]
            vi = cd + 1
            n_double += len(cd)
            # Each picked vertex becomes two: build the new arrays in one pass.
            reps = np.ones(len(p), dtype=np.intp)
            reps[vi] = 2
            first = (np.cumsum(reps) - reps)[vi]  # index of each doubled vertex's first copy
            p, origin, split, fixes, delete = (np.repeat(x, reps, axis=0)
                                               for x in (p, origin, split, fixes, delete))
            p[first] = p2
            p[first + 1] = p4
            origin[first] = origin[first] - 0.25
            origin[first + 1] = origin[first + 1] + 0.25
            split[first] = split[first + 1] = True
        if delete.any():
            keep = ~delete
            p, origin, split, fixes = p[keep], origin[keep], split[keep], fixes[keep]
    return BoundResult(points=p, origin=origin, corner_k=_corner_k(p), phases=phase,
                       n_single=n_single, n_double=n_double, n_deleted=n_deleted)
