"""Curvature bounding of a polyline: the single-peak and double-peak solutions, and the loop.

The state is the waypoint polyline itself; the curve is always the uniform cubic B-spline of
that polyline with midpoints inserted (see :mod:`uavspline.geometry.corner`), so the peak curvature of
the corner at vertex ``V`` depends only on ``V`` and its two neighbours. Fixing one corner
changes its neighbours' legs, so the loop re-evaluates them after each phase.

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
    The double-peak solution where one exists (it keeps the vertex's neighbours' angles and
    shortens the path, Eq. 9.17), the single-peak solution elsewhere. Double-peak vertices
    may be split again up to 4 generations, so the polyline grows by a bounded factor.
    ``method="double"`` is the same rule; ``"single"`` never splits.

The loop
--------
Each phase picks a set of violating corners no two of which are adjacent (their fixes move
different vertices and read only fixed ones), fixes them all at once, and re-evaluates only
the corners whose vertices moved. The set is a maximal independent set by priority (Luby
rounds), the priority a hash of each vertex's coordinates normalized by a reference that is
symmetric in the two ends: a reversed polyline ranks the same vertices the same way (so the
curve is the reversed curve), and a power-of-two scaling changes no bit.

Three rules make it terminate, on every input, with every corner at or below ``k_max``:

- a corner that must be all but straightened (single-peak fraction >= 0.9), or an exact
  reversal (k = inf, where sliding the vertex jumps from a cusp to straight), has its vertex
  removed: the chord as one leg keeps the neighbours' legs long;
- a vertex fixed again after its neighbours pushed it back over the bound is aimed lower
  (``0.85**fixes``, floor 0.3), so two sharp neighbours cannot trade a violation forever;
- after ``max_phases`` phases each further phase removes the picked violating vertices
  instead. That strictly shrinks the polyline; the limit is the straight chord (k = 0).

Known limit: two sharp corners joined by a leg shorter than about 4 turn radii (a survey
U-turn between close lanes) cannot both be eased by sliding their vertices, since each slide
shortens the shared leg; the loop then cuts across the turn. The result is feasible and its
deviation is reported; a flyable U-turn there needs a path outside the convex hull.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavspline.geometry.corner import _corner_so, _peak_so

__all__ = ["BoundResult", "bound_polyline"]


_SOLVE_ITERS = 12   # regula falsi converges superlinearly; the last few halve the bracket
_BISECT_TAIL = 3
_LAMBDA_GRID = np.array([0.5, 0.38, 0.28, 0.2, 0.13, 0.08, 0.045, 0.02])
_FLATTEN = 0.9
_MAX_GENERATION = 4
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


#: Up to this many corners :func:`_triple_k` runs on Python floats: a numpy call costs about a
#: microsecond whatever its size, and the loop's later phases fix a handful of corners each
#: (measured: the floats win up to about 30 corners).
_SCALAR_MAX = 24
#: Up to this many corners :func:`_single_moves` runs its regula falsi on Python floats (its
#: 12 iterations on arrays cost about 1.3 ms whatever the count, the floats 25 us a corner).
_SINGLE_SCALAR_MAX = 48


def _triple_k(a, v, c):
    """Peak curvature of the corners (a, v, c), arrays of shape (k, 2) each.

    The hot path of the loop: component-wise, no temporaries of shape (k, 2), run under the
    caller's ``np.errstate``. Zero-length legs and NaNs come out as inf. A few corners are
    computed on Python floats (the same IEEE operations in the same order, so the same bits;
    anything unusual falls back to the arrays).
    """
    if len(a) <= _SCALAR_MAX:
        k = _triple_k_floats(a, v, c)
        if k is not None:
            return k
    ax = v[:, 0] - a[:, 0]
    ay = v[:, 1] - a[:, 1]
    bx = c[:, 0] - v[:, 0]
    by = c[:, 1] - v[:, 1]
    l1 = np.sqrt(ax * ax + ay * ay)
    l2 = np.sqrt(bx * bx + by * by)
    s = np.abs(ax * by - ay * bx) / (l1 * l2)
    # 1 - cos(alpha) = |a_hat - b_hat|**2 / 2 with a_hat = -d1/l1, b_hat = d2/l2
    dx = ax / l1 + bx / l2
    dy = ay / l1 + by / l2
    omc = 0.5 * (dx * dx + dy * dy)
    # Canonical (shorter leg first) so that both orientations compute identical bits.
    lo = np.minimum(l1, l2)
    r = np.maximum(l1, l2) / lo
    one_r = 1.0 + r
    rw = r * omc
    b_ = 4.0 * (one_r - rw)
    w = np.minimum(1.0, 4.0 / (np.sqrt(b_ * b_ + 20.0 * (one_r * one_r - 2.0 * rw)) - b_))
    e = 2.0 - one_r * w
    d = e * e + 2.0 * rw * w * (2.0 - w)
    k = 16.0 * r * np.sqrt(w) * s / (lo * d * np.sqrt(d))
    # sin = 0 with 1 - cos < 1 is an exact reversal (a cusp); D = 0 likewise.
    bad = ~(d > 0) | np.isnan(k) | ((s == 0) & (omc < 1.0)) | (lo == 0)
    k[bad] = np.inf
    return k


def _triple_k_floats(a, v, c):
    """:func:`_triple_k` on Python floats, operation for operation; None when a value needs
    numpy's handling of special cases (a division by zero, a square root of a negative
    number, a NaN), which then computes the whole batch."""
    out = []
    for (a0, a1), (v0, v1), (c0, c1) in zip(a.tolist(), v.tolist(), c.tolist()):
        k = _corner_k_float(a0, a1, v0, v1, c0, c1)
        if k is None:
            return None
        out.append(k)
    return np.array(out, dtype=np.float64)


def _corner_k_float(a0, a1, v0, v1, c0, c1):
    """One corner of :func:`_triple_k_floats` (None: leave it to the arrays)."""
    sqrt = math.sqrt
    try:
        ax = v0 - a0
        ay = v1 - a1
        bx = c0 - v0
        by = c1 - v1
        l1 = sqrt(ax * ax + ay * ay)
        l2 = sqrt(bx * bx + by * by)
        lo = l1 if l1 <= l2 else l2
        if lo == 0:
            return math.inf
        s = abs(ax * by - ay * bx) / (l1 * l2)
        dx = ax / l1 + bx / l2
        dy = ay / l1 + by / l2
        omc = 0.5 * (dx * dx + dy * dy)
        r = (l1 if l1 >= l2 else l2) / lo
        one_r = 1.0 + r
        rw = r * omc
        b_ = 4.0 * (one_r - rw)
        x = 4.0 / (sqrt(b_ * b_ + 20.0 * (one_r * one_r - 2.0 * rw)) - b_)
        if x != x:
            return None
        w = x if x < 1.0 else 1.0
        e = 2.0 - one_r * w
        d = e * e + 2.0 * rw * w * (2.0 - w)
        if not d > 0 or (s == 0 and omc < 1.0):
            return math.inf
        k = 16.0 * r * sqrt(w) * s / (lo * d * sqrt(d))
    except (ZeroDivisionError, ValueError, OverflowError):
        return None
    return None if k != k else k


def _single_fracs_floats(a, v, c, step, f_lo0, k_target):
    """The regula falsi of :func:`_single_moves` on Python floats, corner by corner (the same
    operations, so the same bits); a corner whose curvature needs the arrays gets it there."""
    out = []
    for (a0, a1), (v0, v1), (c0, c1), (s0, s1), f_lo, kt in zip(
            a.tolist(), v.tolist(), c.tolist(), step.tolist(), f_lo0.tolist(), k_target):
        lo, hi = 0.0, 1.0
        f_hi = -kt
        side = 0
        for it in range(_SOLVE_ITERS):
            x = math.nan
            if it < _SOLVE_ITERS - _BISECT_TAIL:
                try:
                    x = hi - f_hi * (hi - lo) / (f_hi - f_lo)
                except ZeroDivisionError:  # numpy: inf or nan, so bisection
                    pass
                if not (math.isfinite(x) and x > lo and x < hi):
                    x = 0.5 * (lo + hi)
            else:
                x = 0.5 * (lo + hi)
            vx = v0 + x * s0
            vy = v1 + x * s1
            k = _corner_k_float(a0, a1, vx, vy, c0, c1)
            if k is None:
                with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                    k = float(_triple_k(np.array([[a0, a1]]), np.array([[vx, vy]]),
                                        np.array([[c0, c1]]))[0])
            fx = k - kt
            ok = fx <= 0
            if ok and side == 1:
                f_lo = 0.5 * f_lo
            if not ok and side == -1:
                f_hi = 0.5 * f_hi
            side = 1 if ok else -1
            if ok:
                hi, f_hi = x, fx
            else:
                lo, f_lo = x, fx
        out.append(hi)
    return np.array(out, dtype=np.float64)


def _mix(z):
    """splitmix64 finalizer on uint64 arrays."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _priority(q, phase):
    """Pseudo-random priority of vertices from their (normalized) coordinates.

    A property of the vertex itself, not of its index, so a reversed polyline ranks the same
    vertices the same way; normalized by a reference point and extent that are symmetric in
    the two ends, so scaling by a power of two changes nothing. Only coincident vertices tie,
    and those are merged.
    """
    with np.errstate(over="ignore"):
        bits = np.ascontiguousarray(q).view(np.uint64)
        z = _mix(bits[:, 0] + np.uint64((0x9E3779B97F4A7C15 * (phase + 1)) & 0xFFFFFFFFFFFFFFFF))
        return _mix(z ^ bits[:, 1])


def _independent_set(vv, q, phase):
    """A maximal subset of the violating vertices ``vv`` (sorted), no two adjacent.

    Luby-style rounds by a coordinate-hash priority (``q``: the normalized coordinates of
    the vertices ``vv``), on the compressed list, so a phase costs O(len(vv)).
    """
    prio = _priority(q, phase)
    adj = np.diff(vv) == 1  # adj[i]: vv[i] and vv[i+1] are neighbours
    avail = np.ones(len(vv), dtype=bool)
    picked = np.zeros(len(vv), dtype=bool)
    zero = np.uint64(0)
    while avail.any():
        p = np.where(avail, prio, zero)
        lav = np.concatenate(([False], adj & avail[:-1]))
        rav = np.concatenate((adj & avail[1:], [False]))
        left = np.concatenate(([zero], p[:-1]))
        right = np.concatenate((p[1:], [zero]))
        win = avail & (~lav | (p > left)) & (~rav | (p > right))
        if not win.any():
            break  # only equal-priority (coincident) neighbours are left: merged next phase
        picked |= win
        blocked = win.copy()
        blocked[1:] |= win[:-1] & adj
        blocked[:-1] |= win[1:] & adj
        avail &= ~blocked
    return vv[picked]


def _single_moves(p, ci, k_target):
    """Single-peak solution for corners ``ci``: new vertex positions and the fraction moved.

    The fraction is found by the Illinois variant of regula falsi on k(l) - k_target, started
    from the chapter's estimate (Eq. 9.16), keeping a bracket whose upper end is always
    feasible, so the answer is feasible however the iteration ends.
    """
    a, v, c = p[ci], p[ci + 1], p[ci + 2]
    l1 = np.hypot(*(v - a).T)
    l2 = np.hypot(*(c - v).T)
    # Symmetric in (a, c) so a reversed polyline computes the same bits.
    o = (l2[:, None] * a + l1[:, None] * c) / (l1 + l2)[:, None]
    step = o - v
    n = len(ci)
    lo = np.zeros(n)
    hi = np.ones(n)
    f_lo = _triple_k(a, v, c) - k_target
    f_hi = np.full(n, -k_target)  # at l = 1 the corner is straight: k = 0
    if n <= _SINGLE_SCALAR_MAX:  # a few corners: on Python floats (same bits)
        hi = _single_fracs_floats(a, v, c, step, f_lo, np.broadcast_to(k_target, (n,)).tolist())
        return v + hi[:, None] * step, hi
    side = np.zeros(n, dtype=np.int8)
    for it in range(_SOLVE_ITERS):
        if it < _SOLVE_ITERS - _BISECT_TAIL:
            x = hi - f_hi * (hi - lo) / (f_hi - f_lo)
            x = np.where(np.isfinite(x) & (x > lo) & (x < hi), x, 0.5 * (lo + hi))
        else:
            x = 0.5 * (lo + hi)
        fx = _triple_k(a, v + x[:, None] * step, c) - k_target
        ok = fx <= 0
        # Illinois: halve the stale end's value when the same end is kept twice in a row.
        f_lo = np.where(ok & (side == 1), 0.5 * f_lo, f_lo)
        f_hi = np.where(~ok & (side == -1), 0.5 * f_hi, f_hi)
        side = np.where(ok, 1, -1).astype(np.int8)
        hi = np.where(ok, x, hi)
        f_hi = np.where(ok, fx, f_hi)
        lo = np.where(ok, lo, x)
        f_lo = np.where(ok, f_lo, fx)
    return v + hi[:, None] * step, hi


def _double_moves(p, ci, k_target):
    """Double-peak solution for corners ``ci``: (feasible, P2, P4)."""
    a, v, c = p[ci], p[ci + 1], p[ci + 2]
    n = len(ci)
    # best: the feasible lam; bad: the infeasible grid value above it, for refinement

    def feasible_at(i, lam):
        ai, vi, ci_ = a[i], v[i], c[i]
        p2 = vi + lam[:, None] * (ai - vi)
        p4 = vi + lam[:, None] * (ci_ - vi)
        k = np.maximum(_triple_k(ai, p2, p4), _triple_k(p2, p4, ci_))
        return k <= k_target

    # the whole grid in one evaluation (few corners per phase: the call overhead dominates);
    # each corner takes its first feasible grid value, as a scan down the grid would
    g = len(_LAMBDA_GRID)
    rows = np.tile(np.arange(n), g)
    ok_grid = feasible_at(rows, np.repeat(_LAMBDA_GRID, n)).reshape(g, n)
    found = ok_grid.any(axis=0)
    first = np.argmax(ok_grid, axis=0)
    best = np.where(found, _LAMBDA_GRID[first], 0.0)
    bad = np.where(found, _LAMBDA_GRID[np.maximum(first - 1, 0)], 0.0)
    # Refine toward the larger (shorter-path) side between the feasible grid value and the
    # infeasible one above it.
    refine = np.flatnonzero(found & (bad > best))
    if refine.size:
        lo = best[refine]
        hi = bad[refine]
        for _ in range(10):
            mid = 0.5 * (lo + hi)
            ok = feasible_at(refine, mid)
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
        best[refine] = lo
    p2 = v + best[:, None] * (a - v)
    p4 = v + best[:, None] * (c - v)
    return found, p2, p4


def _vertex_k(p, v):
    """Peak curvature of the corners at vertices ``v`` (interior indices of p)."""
    return _triple_k(p[v - 1], p[v], p[v + 1])


def bound_polyline(points, k_max, method="auto", max_phases=25):
    """Bound the corner curvature of a polyline's midpoint B-spline to ``k_max``.

    Internal: inputs are assumed validated (finite, (n, 2), no repeated consecutive points,
    ``k_max`` > 0) by :func:`uavspline.smooth_polyline`.

    Returns
    -------
    BoundResult
    """
    p = np.array(points, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _bound_loop(p, k_max, method, max_phases)


def _bound_loop(p, k_max, method, max_phases):
    n0 = len(p)
    origin = np.arange(n0, dtype=np.float64)
    split = np.zeros(n0, dtype=np.intp)  # double-peak generation that created the vertex
    # How often each vertex was moved. A corner that its neighbours' fixes keep pushing back
    # over the bound is aimed progressively lower, which gives the next fix slack to absorb:
    # without it two sharp neighbours can trade the violation back and forth for long.
    fixes = np.zeros(n0, dtype=np.intp)
    kv = np.zeros(n0)  # peak curvature of the corner at each vertex (0 at the two ends)
    if n0 >= 3:
        kv[1:-1] = _corner_k(p)
    k_target = k_max * _TARGET
    tiny = _MERGE_REL * float(np.max(np.abs(p - p[0]))) if n0 else 0.0
    # symmetric in the two ends (reversal) and exact under power-of-two scaling
    ref = 0.5 * (p[0] + p[-1])
    scale = max(float(np.max(np.abs(p - ref))), np.finfo(float).tiny)
    n_single = n_double = n_deleted = 0
    phase = 0
    legs = None  # legs to check for merging (None: all)
    while True:
        m = len(p)
        # Vertices the fixes brought together (a collinear chain can keep one a hair apart
        # with k = 0) are merged: a near-zero leg leaves the curve a near-zero speed.
        if legs is None:
            close = np.flatnonzero(np.hypot(*np.diff(p, axis=0).T) <= tiny)
        else:
            d = p[legs + 1] - p[legs]
            close = legs[np.hypot(d[:, 0], d[:, 1]) <= tiny]
        legs = None
        if close.size:
            # Merge each close pair into its midpoint (an end point stays put): symmetric
            # under reversal, unlike keeping either one. Chains: one pair per pass.
            i = close[np.concatenate(([True], np.diff(close) > 1))]
            mid = 0.5 * (p[i] + p[i + 1])
            mid = np.where((i == 0)[:, None], p[i], mid)
            mid = np.where((i + 1 == m - 1)[:, None], p[i + 1], mid)
            p[i] = p[i + 1] = mid
            origin[i] = origin[i + 1] = 0.5 * (origin[i] + origin[i + 1])
            keep = np.ones(m, dtype=bool)
            last = i + 1 == m - 1
            keep[i[~last] + 1] = False
            keep[i[last]] = False
            p, origin, split, fixes = p[keep], origin[keep], split[keep], fixes[keep]
            kv = np.zeros(len(p))
            if len(p) >= 3:
                kv[1:-1] = _corner_k(p)
            continue
        vv = np.flatnonzero(kv > k_target)
        if not vv.size:
            break
        vi = _independent_set(vv, (p[vv] - ref) / scale, phase)
        phase += 1
        dirty = np.zeros(m, dtype=bool)
        delete = np.zeros(m, dtype=bool)
        if phase > max_phases:
            # Legs far shorter than the turn: cut the picked vertices out altogether.
            delete[vi] = True
            n_deleted += len(vi)
            vi = vi[:0]
        use_double = np.zeros(len(vi), dtype=bool)
        if method in ("auto", "double") and len(vi):
            cand = split[vi] < _MAX_GENERATION
            if cand.any():
                found, p2, p4 = _double_moves(p, vi[cand] - 1, k_target)
                use_double[np.flatnonzero(cand)[found]] = True
                p2, p4 = p2[found], p4[found]
        single = ~use_double
        if single.any():
            vs = vi[single]
            tgt = k_target * np.maximum(_RELAX_FLOOR, _RELAX ** fixes[vs])
            moved, frac = _single_moves(p, vs - 1, tgt)
            p[vs] = moved
            fixes[vs] += 1
            dirty[vs] = True
            # A corner that must be all but straightened is better removed: the chord as one
            # leg instead of two collinear ones keeps its neighbours' legs long. So is an
            # exact reversal (k = inf): sliding its vertex jumps from a cusp to straight.
            flat = (frac >= _FLATTEN) | ~np.isfinite(kv[vs])
            delete[vs[flat]] = True
            n_single += int((~flat).sum())
            n_deleted += int(flat.sum())
        if use_double.any() or delete.any():
            # One pass rebuilds every array: 0 copies of a removed vertex, 2 of a split one.
            reps = np.ones(m, dtype=np.intp)
            # The neighbours of a removed vertex get a new leg.
            dirty[:-1] |= delete[1:]
            dirty[1:] |= delete[:-1]
            reps[delete] = 0
            vd = vi[use_double] if use_double.any() else vi[:0]
            reps[vd] = 2
            first = (np.cumsum(reps) - reps)[vd]  # index of each split vertex's first copy
            p, origin, split, fixes, dirty, kv = (
                np.repeat(x, reps, axis=0) for x in (p, origin, split, fixes, dirty, kv))
            if vd.size:
                n_double += len(vd)
                p[first] = p2
                p[first + 1] = p4
                off = 0.25 * 0.5 ** split[first]  # nested splits stay between their neighbours
                origin[first] = origin[first] - off
                origin[first + 1] = origin[first + 1] + off
                split[first] += 1
                split[first + 1] += 1
                dirty[first] = dirty[first + 1] = True
        # Re-evaluate the corners whose vertex or a neighbour moved.
        near = dirty.copy()
        near[1:] |= dirty[:-1]
        near[:-1] |= dirty[1:]
        near[0] = near[-1] = False
        v = np.flatnonzero(near)
        if v.size:
            kv[v] = _vertex_k(p, v)
        legs = np.unique(np.concatenate((v - 1, v)))
    return BoundResult(points=p, origin=origin, corner_k=kv[1:-1].copy(), phases=phase,
                       n_single=n_single, n_double=n_double, n_deleted=n_deleted)
