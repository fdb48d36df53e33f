"""The 3D path of one run: horizontal curve (E, N) and vertical curve (s, alt).

The horizontal plane is smoothed first, with ``k_h``. Along-track distance ``s`` is arc length
on that smoothed curve; each waypoint gets the ``s`` of the curve point nearest to it (looked
for only near its own corner, so a hairpin cannot hand it the other branch). The polyline
(s, alt) is then smoothed by the same method with ``k_v``. Its control points must be
non-decreasing in ``s``: a B-spline is then monotone in ``s`` (variation diminishing), i.e. the
altitude stays a function of the distance flown. The 3D path at ``s`` is
(E(s), N(s), alt(s)).

Everything here is pure numpy/scipy: arrays in, arrays out, no I/O.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from uavspline.errors import InfeasibleError, InputError
from uavspline.geometry.corner import CORNER_ROOM_SLACK, subdivide_for_corners
from uavspline.geometry.ppoly import CubicPieces, curvature, norm2, speed_curvature, unique_sorted

#: Sample spacing is ``SAMPLE_FACTOR * sqrt(tol / k)``: the sagitta between two samples is then
#: k·h²/8 = tol/65, so chord deviations measured on the samples miss at most ~1.5 % of tol.
SAMPLE_FACTOR = 0.35
#: Probes per knot span used to estimate its length and peak curvature.
_PROBES = 9
#: Rows per chunk of the per-sample computations (temporaries of 16k doubles stay in cache).
_CHUNK = 16384


@dataclass(frozen=True)
class PathSamples:
    """The path sampled densely, ordered by along-track distance.

    All arrays have shape (m,). ``k_h_1_m``: curvature of the horizontal curve; ``k_v_1_m``:
    curvature of the vertical curve in the (s, alt) plane; ``slope``: d alt / d s;
    ``alt_dd_1_m``: d² alt / d s².
    """

    s_m: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    alt_m: np.ndarray
    k_h_1_m: np.ndarray
    k_v_1_m: np.ndarray
    slope: np.ndarray
    alt_dd_1_m: np.ndarray


@dataclass(frozen=True)
class LegGrade:
    """Steepest climb and descent of the flown path over one leg (vertex i to i+1)."""

    index: int
    climb_rad: float
    descent_rad: float


@dataclass(frozen=True)
class RunPath:
    """The smoothed 3D path of one run.

    Attributes
    ----------
    horizontal, vertical : smoothing results
        As returned by ``smooth_polyline`` for (east, north) and (s, alt).
    points : ndarray (n, 3)
        The run's nodes in local east, north (metres) and altitude in the mission frame.
    s_vertex_m : ndarray (n,)
        Along-track distance of the curve point nearest each node (0 and length at the ends).
    s_corner_m : ndarray (n,)
        Along-track distance of each node's corner of the curve (``vertex_u`` of the
        horizontal result).
    length_m : float
        Horizontal length of the smoothed curve.
    corner_deviation_m : ndarray (n,)
        For each node, how far the smoothed path leaves the drawn one there: the larger of the
        distance from the node to the curve (anywhere) and the largest horizontal distance from
        the node's part of the curve to the legs next to it.
    miss_m : ndarray (n,)
        Distance from each node to the nearest point of the curve.
    deviation_mean_m : float
        Mean horizontal distance from the curve to the nearest adjacent leg (by arc length).
    grades : tuple of LegGrade
        Per original leg.
    samples : PathSamples
    """

    horizontal: Any
    vertical: Any
    points: np.ndarray
    s_vertex_m: np.ndarray
    s_corner_m: np.ndarray
    length_m: float
    corner_deviation_m: np.ndarray
    miss_m: np.ndarray
    deviation_mean_m: float
    grades: tuple
    samples: PathSamples
    _h_u: np.ndarray
    _h_s: np.ndarray
    _v_u: np.ndarray
    _v_s: np.ndarray
    _h_pp: Any = None
    _v_pp: Any = None
    #: Groups of corners turned outside (:class:`uavspline.geometry.turns.OutsideTurn`), by node index.
    outside_turns: tuple = ()

    def _pieces(self):
        h = self._h_pp if self._h_pp is not None else _as_pieces(self.horizontal)
        v = self._v_pp if self._v_pp is not None else _as_pieces(self.vertical)
        return h, v

    def at_samples(self, indices) -> np.ndarray:
        """Points (k, 3) of the path at sample indices: the samples' horizontal positions (on the
        curve at their along-track distance) and the vertical curve's altitude there."""
        idx = np.asarray(indices, dtype=int)
        s = self.samples.s_m[idx]
        _, vp = self._pieces()
        uv = _invert_monotone(vp, s, self._v_s, self._v_u)
        alt = vp(uv)[:, 1]
        return np.column_stack([self.samples.east_m[idx], self.samples.north_m[idx], alt])

    def at(self, s_m) -> np.ndarray:
        """Points (k, 3) of the path at along-track distances ``s_m`` (k,), exactly on both curves."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        hp, vp = self._pieces()
        uh = u_at_s(hp, s, self._h_s, self._h_u)
        en = hp(uh)
        uv = _invert_monotone(vp, s, self._v_s, self._v_u)
        alt = vp(uv)[:, 1]
        return np.column_stack([en, alt])


class _Laps:
    """Accumulates wall time per stage into a dict (no-op without one)."""

    def __init__(self, store: dict | None):
        import time
        self._now = time.perf_counter
        self.store = store
        self.t = self._now()

    def __call__(self, name: str) -> None:
        if self.store is not None:
            t = self._now()
            self.store[name] = self.store.get(name, 0.0) + (t - self.t)
            self.t = t


class CollapsedRun(Exception):
    """The horizontal smoothing left no curve (a reversal far tighter than the turn radius
    bounded down to a point). Internal: the pipeline then keeps the run as drawn."""


def _default_smoother() -> Callable:
    from uavspline import smooth_polyline  # lands from the smoothing module
    return smooth_polyline


def _as_pieces(spline) -> CubicPieces:
    """The :class:`CubicPieces` of a BSpline, of a smoothing result (which may carry them
    already) or the pieces themselves."""
    if isinstance(spline, CubicPieces):
        return spline
    pp = getattr(spline, "pieces", None)
    if isinstance(pp, CubicPieces):
        return pp
    return CubicPieces(getattr(spline, "spline", spline))


def _derivs(spline, u, span=None):
    """Value, first and second derivative at u, (k, d) each."""
    return _as_pieces(spline).derivs(u, span=span)


def sample_parameters(spline, tol_m: float, h_min_m: float, h_max_m: float) -> np.ndarray:
    """Curve parameters u in [0, 1] spaced so neighbouring samples are close in arc length.

    Spacing per knot span: ``clip(SAMPLE_FACTOR*sqrt(tol/k_span), h_min, h_max)`` metres, with
    ``k_span`` the span's peak curvature estimated from a few probes. ``spline``: a BSpline on
    [0, 1] (or its :class:`uavspline.geometry.ppoly.CubicPieces`).
    """
    return _sample_parameters(_as_pieces(spline), tol_m, h_min_m, h_max_m)[0]


def _sample_parameters(pp: CubicPieces, tol_m: float, h_min_m: float, h_max_m: float):
    """:func:`sample_parameters` and the span of ``pp`` holding each sample."""
    breaks = pp.breaks
    lo, hi = breaks[:-1], breaks[1:]
    frac = (np.arange(_PROBES) + 0.5) / _PROBES

    def probe(spans):
        # each span's length and peak curvature from its probes
        d1, d2 = pp.derivs_at_fractions(frac, orders=(1, 2), spans=spans)
        speed, k = speed_curvature(d1, d2)
        speed, k = speed.reshape(-1, _PROBES), k.reshape(-1, _PROBES)
        a, b = spans
        return speed.mean(axis=1) * (hi[a:b] - lo[a:b]), k.max(axis=1)

    span_len, k_span = (np.concatenate(v) for v in zip(*_in_halves(probe, lo.size, _PROBES * lo.size)))
    with np.errstate(divide="ignore"):
        h = SAMPLE_FACTOR * np.sqrt(tol_m / np.maximum(k_span, 1e-300))
    h = np.clip(h, h_min_m, h_max_m)
    n_span = np.maximum(1, np.ceil(span_len / h).astype(np.int64))
    n_span = np.minimum(n_span, 200_000)
    return _spread_in_spans(lo, hi, n_span)


def _spread_in_spans(lo: np.ndarray, hi: np.ndarray, n_span: np.ndarray):
    """``n_span[i]`` parameters evenly spaced from ``lo[i]`` (included) towards ``hi[i]`` in
    every span i, then ``hi[-1]``; and the span of each. In cache-sized chunks of spans (the
    same arithmetic per sample as over the whole array: ``lo + (hi - lo) * (j / n)``)."""
    ends = np.cumsum(n_span)
    total = int(ends[-1]) if ends.size else 0
    u = np.empty(total + 1)
    span_id = np.empty(total + 1, dtype=np.intp)
    u[total], span_id[total] = hi[-1], lo.size - 1
    width = hi - lo
    cuts = np.searchsorted(ends, np.arange(_CHUNK, total, _CHUNK), side="right")
    bounds = unique_sorted(np.concatenate([[0], np.minimum(cuts, lo.size), [lo.size]])).tolist()
    for a, b in zip(bounds[:-1], bounds[1:]):
        cnt = n_span[a:b]
        j0, j1 = int(ends[a] - cnt[0]), int(ends[b - 1])
        sid = np.repeat(np.arange(a, b), cnt)
        span_id[j0:j1] = sid
        j = np.arange(j1 - j0) - np.repeat(ends[a:b] - cnt - j0, cnt)  # index inside the span
        uc = u[j0:j1]
        np.divide(j, np.repeat(cnt, cnt), out=uc)
        uc *= np.repeat(width[a:b], cnt)
        uc += np.repeat(lo[a:b], cnt)
    return u, span_id


#: Work of at least this many points is done in two halves, one in a worker thread (numpy
#: releases the GIL in its loops: on two cores the halves overlap).
PARALLEL_MIN_POINTS = 200_000


def _in_halves(fn, n: int, points: int) -> list:
    """``[fn((0, n))]``, or ``[fn((0, h)), fn((h, n))]`` with the second half in a worker
    thread when the work has at least :data:`PARALLEL_MIN_POINTS` ``points``. ``fn`` must
    give each item the same result whatever range it is computed in."""
    if points < PARALLEL_MIN_POINTS or n < 2:
        return [fn((0, n))]
    from concurrent.futures import ThreadPoolExecutor

    h = n // 2
    with ThreadPoolExecutor(max_workers=1) as pool:
        upper = pool.submit(fn, (h, n))
        lower = fn((0, h))
        return [lower, upper.result()]


def _derivs_in_halves(pp: CubicPieces, u: np.ndarray, span: np.ndarray, orders=(0, 1, 2)) -> tuple:
    """``pp.derivs(u, span=span, orders=orders)`` (same layout: views of (d, k) arrays), the two
    halves of a long ``u`` in two threads (:func:`_in_halves`)."""
    parts = _in_halves(lambda r: pp.derivs(u[r[0]:r[1]], span=span[r[0]:r[1]], orders=orders), u.size, u.size)
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate([a.T, b.T], axis=1).T for a, b in zip(*parts))


def arc_length(points: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Cumulative arc length through samples (m, 2), chords corrected by curvature.

    A chord c of an arc with curvature k is shorter than the arc by about k²c³/24.
    In cache-sized chunks (overlapping by one sample), the running sum carried into each
    chunk's first step: the additions of one whole-array ``np.cumsum``, so the same bits.
    """
    m = len(points)
    out = np.empty(m)
    if m == 0:
        return out
    out[0] = 0.0
    x, y = points[:, 0], points[:, 1]
    for i0 in range(0, m - 1, _CHUNK):
        i1 = min(m - 1, i0 + _CHUNK)  # steps i0 .. i1 - 1
        c = norm2(np.diff(x[i0:i1 + 1]), np.diff(y[i0:i1 + 1]))
        km = k[i0:i1] + k[i0 + 1:i1 + 1]
        km *= 0.5
        km *= c
        km **= 2
        km /= 24.0
        km += 1.0
        km *= c  # ds = c (1 + (km c)² / 24)
        if i0:
            km[0] += out[i0]
        np.cumsum(km, out=out[i0 + 1:i1 + 1])
    return out


_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)


def _bracketed_newton_step(u, lo, hi, act, ui, f, df):
    """One safeguarded Newton step for the entries ``act`` (in place on u, lo, hi).

    ``f`` (increasing in u) and its derivative ``df`` at ``ui = u[act]`` shrink the bracket;
    a step that would leave it, or is not finite, bisects instead. Returns the bisected mask.
    """
    hi[act] = np.where(f > 0, ui, hi[act])
    lo[act] = np.where(f <= 0, ui, lo[act])
    with np.errstate(divide="ignore", invalid="ignore"):
        un = ui - f / df
    bad = ~np.isfinite(un) | (un < lo[act]) | (un > hi[act])
    u[act] = np.where(bad, 0.5 * (lo[act] + hi[act]), un)
    return bad


def _safeguarded_cubic_root(f_coef, fp_coef, target, t, rounds: int):
    """t in [0, 1] with t (p1 + t (p2 + t p3)) = target, elementwise, by Newton kept inside
    the bracket it shrinks (bisection where a step leaves it); ``fp_coef`` (q1, q2, q3) is the
    derivative q1 + t (q2 + t q3), passed in the caller's own form so the bits do not change."""
    n = t.size
    coefs = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in (*f_coef, *fp_coef, target)]
    out = np.array(t, dtype=float)
    act = None  # the entries still iterated (None: all)
    tlo, thi = np.zeros(n), np.ones(n)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for _ in range(rounds):
            p1, p2, p3, q1, q2, q3, tg = coefs
            t = out if act is None else out[act]
            f = t * (p1 + t * (p2 + t * p3)) - tg
            fp = q1 + t * (q2 + t * q3)
            thi = np.where(f > 0, t, thi)
            tlo = np.where(f <= 0, t, tlo)
            tn = t - f / fp
            t_next = np.where(np.isfinite(tn) & (tn >= tlo) & (tn <= thi), tn, 0.5 * (tlo + thi))
            # a round that leaves every t as it was leaves the brackets too: all later
            # rounds would repeat it, so stopping gives the same bits
            done = np.array_equal(t_next, t)
            if act is None:
                out = t_next
            else:
                out[act] = t_next
            if done:
                break
            # likewise for each entry: one whose t keeps its bits is done (the rounds after
            # would repeat it); the others go on alone once they are few
            moving = t_next.view(np.int64) != t.view(np.int64)
            k = int(np.count_nonzero(moving))
            if k <= n // 2 and k < t.size:
                keep = np.nonzero(moving)[0]
                act = keep if act is None else act[keep]
                coefs = [v[keep] for v in coefs]
                tlo, thi = tlo[keep], thi[keep]
    return out


def _arc_start(pp, s, sa, sb, ua, ub, rounds: int = 8, va=None, vb=None, span=None, vm=None):
    """Starting u for the arc-length inversion between the samples (ua, sa) and (ub, sb).

    The speed over [ua, ub] is modelled by the parabola through its values at both ends and
    the middle (exact on a straight span, where the speed is a quadratic in u; close on the
    short curved brackets), its integral F(t) (a cubic) scaled to the bracket, and
    F(t) / F(1) = (s - sa) / (sb - sa) solved by safeguarded Newton. On the long straight
    spans the parametric speed varies by an order of magnitude (unevenly spaced control
    points): a linear start is metres off there and the inversion then needs many rounds.
    ``va``, ``vb``: the speeds at ua and ub when known; ``span``: the span of each midpoint,
    when known (with ``va`` and ``vb``); ``vm``: the speed at the midpoints, when known (with
    ``va`` and ``vb``).
    """
    n = ua.size
    if va is None or vb is None:
        (d,) = pp.derivs(np.concatenate([ua, 0.5 * (ua + ub), ub]), orders=(1,))
        speed = norm2(d[:, 0], d[:, 1])
        v0, vm, v1 = speed[:n], speed[n:2 * n], speed[2 * n:]
    elif vm is None:
        (d,) = pp.derivs(0.5 * (ua + ub), span=span, orders=(1,))
        v0, vm, v1 = va, norm2(d[:, 0], d[:, 1]), vb
    else:
        v0, v1 = va, vb
    # speed(t) = v0 + b t + c t^2 through t = 0, 1/2, 1; F(t) = v0 t + b t^2 / 2 + c t^3 / 3
    b = -3.0 * v0 + 4.0 * vm - v1
    c = 2.0 * v0 - 4.0 * vm + 2.0 * v1
    total = v0 + 0.5 * b + c / 3.0
    ds = sb - sa
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(ds > 0, (s - sa) / ds, 0.0)
    frac = np.clip(frac, 0.0, 1.0)
    t = _safeguarded_cubic_root((v0, 0.5 * b, c / 3.0), (v0, b, c), frac * total, frac.copy(), rounds)
    t = np.where(np.isfinite(t), t, frac)
    return np.clip(ua + t * (ub - ua), ua, ub)


def u_at_s(spline, s, s_samples, u_samples, iterations: int = 30, tol_m: float = 1e-7,
           speed_samples=None, span_samples=None, below=None) -> np.ndarray:
    """Curve parameter at arc length ``s``.

    Newton on the arc length measured from the sample below (5-point Gauss-Legendre, exact for
    the speed of a straight cubic span), kept inside the bracket of the two samples around
    ``s`` and falling back to bisection: spans where the parametric speed drops to almost zero
    (points the bounding loop stacked) defeat a plain linear or Newton inversion. Iterates only
    on the entries not yet within ``tol_m``. ``speed_samples``: the parametric speed at the
    samples, when known (saves evaluations). ``span_samples``: the span of ``spline`` holding
    each sample, when no two samples straddle a break (as :func:`_sample_parameters` places
    them): every evaluation then takes its span from there instead of looking it up.
    ``below``: ``np.searchsorted(s_samples, s, side="right") - 1`` when the caller has it.
    """
    spline = _as_pieces(spline)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    if below is None:
        below = np.searchsorted(s_samples, s, side="right") - 1
    j = np.clip(below, 0, len(s_samples) - 2)
    ua, sa = u_samples[j], s_samples[j]
    lo, hi = ua.copy(), u_samples[j + 1].copy()
    va = vb = None
    if speed_samples is not None:
        va, vb = speed_samples[j], speed_samples[j + 1]
    speed_rows = None
    if span_samples is not None:
        # every point evaluated lies in [u_samples[j], u_samples[j + 1]], inside the span of
        # sample j (or on the next span's first break, at the bracket's top): the polynomial
        # coefficients are gathered once per entry, not once per point
        sj = np.asarray(span_samples)[j]

        def speed_rows(idx, pts):
            return norm2(*spline.first_derivative_rows(pts, sj[idx]))
    vm = None
    if speed_rows is not None and va is not None:
        vm = speed_rows(slice(None), (0.5 * (lo + hi))[:, None])[:, 0]
    u = _arc_start(spline, s, sa, s_samples[j + 1], lo, hi, va=va, vb=vb, vm=vm)
    x = 0.5 * (_GL_X + 1.0)
    w = 0.5 * _GL_W
    act = np.arange(s.size)
    for _ in range(iterations):
        if act.size == 0:
            break
        ui, uai = u[act], ua[act]
        span = ui - uai
        q = uai[:, None] + span[:, None] * x[None, :]
        # the speed at the Gauss points and at u itself, in one evaluation
        if speed_rows is None:
            pts = np.concatenate([q.ravel(), ui])
            (d,) = spline.derivs(pts, orders=(1,))
            speed = norm2(d[:, 0], d[:, 1])
            speed_q, speed_u = speed[:q.size].reshape(q.shape), speed[q.size:]
        else:
            speed = speed_rows(act, np.concatenate([q, ui[:, None]], axis=1))
            speed_q, speed_u = speed[:, :x.size], speed[:, x.size]
        # (the weighted speeds: a fresh C-ordered (k, 5) array either way, so its row sums
        # are added in the same order)
        f = sa[act] + span * (speed_q * w).sum(axis=1) - s[act]
        bad = _bracketed_newton_step(u, lo, hi, act, ui, f, speed_u)
        act = act[(np.abs(f) > tol_m) | bad]
    return u


def _cubic_start(pp, s, ua, ub, rounds: int = 8):
    """Starting u for x(u) = s (x: the first coordinate) between the samples ua and ub.

    Inside one span x(u) is a cubic, which the Hermite cubic of its values and slopes at
    both ends reproduces; that cubic is solved by safeguarded Newton (no spline evaluation).
    A linear start is metres off where the parametric speed varies along a span, and the
    inversion then takes many rounds.
    """
    n = ua.size
    c0, c1 = pp.derivs(np.concatenate([ua, ub]), orders=(0, 1))
    du = ub - ua
    x0, x1 = c0[:n, 0], c0[n:, 0]
    m0, m1 = c1[:n, 0] * du, c1[n:, 0] * du
    # H(t) = x0 + m0 t + (3 (x1 - x0) - 2 m0 - m1) t^2 + (2 (x0 - x1) + m0 + m1) t^3
    a2 = 3.0 * (x1 - x0) - 2.0 * m0 - m1
    a3 = 2.0 * (x0 - x1) + m0 + m1
    target = s - x0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.where(x1 > x0, target / (x1 - x0), 0.0), 0.0, 1.0)
    t = _safeguarded_cubic_root((m0, a2, a3), (m0, 2.0 * a2, 3.0 * a3), target, t, rounds)
    t = np.where(np.isfinite(t), t, 0.0)
    return np.clip(ua + t * du, ua, ub)


def _invert_monotone(spline, s, s_samples, u_samples, iterations: int = 40, tol_m: float = 1e-9):
    """u with spline(u)[0] == s for a curve non-decreasing in its first coordinate.

    Newton kept inside the bracket of samples around ``s`` (bisection when a step would leave
    it): near a vertical-plane corner the first coordinate's speed drops and plain Newton
    converges slowly. Iterates only on the entries not yet within ``tol_m`` (or a few units
    in the last place of s, where those are larger).
    """
    spline = _as_pieces(spline)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    j = np.clip(np.searchsorted(s_samples, s, side="right") - 1, 0, len(s_samples) - 2)
    lo, hi = u_samples[j].copy(), u_samples[j + 1].copy()
    u = _cubic_start(spline, s, lo, hi)
    # a few units in the last place of s: 1e-9 m is below the rounding of s beyond ~2 km,
    # where the residual only ever reaches it by chance
    tol = np.maximum(tol_m, 4.0 * np.spacing(np.abs(s)))
    act = np.arange(s.size)
    for _ in range(iterations):
        if act.size == 0:
            break
        ui = u[act]
        c0, c1 = spline.derivs(ui, orders=(0, 1))
        x = c0[:, 0] - s[act]
        bad = _bracketed_newton_step(u, lo, hi, act, ui, x, c1[:, 0])
        act = act[(np.abs(x) > tol[act]) | bad]
    return u


def _group_reduce(ufunc, values: np.ndarray, group: np.ndarray, n: int, empty: float) -> np.ndarray:
    """``ufunc`` over the values of each group 0..n-1, for non-decreasing ``group`` (``ufunc.at``
    is an order of magnitude slower); ``empty`` for groups without values."""
    out = np.full(n, empty)
    if values.size == 0:
        return out
    starts = np.concatenate([[0], np.nonzero(np.diff(group))[0] + 1])
    out[group[starts]] = ufunc.reduceat(values, starts)
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p (m, 2) to segments a->b (m, 2) row by row."""
    ab = b - a
    ap = p - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L2 > 0, np.einsum("ij,ij->i", ap, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = ap - t[:, None] * ab
    return np.hypot(d[:, 0], d[:, 1])


def _corner_leg_distance(p: np.ndarray, poly: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Distance from each point p (m, 2) to the nearer of the legs poly[w-1] -> poly[w] and
    poly[w] -> poly[w+1] (the legs around vertex w; only those that exist; 0 with none).
    ``poly`` has at least two vertices.

    Squared distances per component in cache-sized chunks, the square root once at the end.
    Where ``w`` is non-decreasing (the corner windows follow each other along the curve) the
    points without a leg before (w = 0) or after (w = n - 1) their vertex are a prefix and a
    suffix, not masks.
    """
    n = len(poly)
    ax, ay = np.ascontiguousarray(poly[:, 0]), np.ascontiguousarray(poly[:, 1])
    bx, by = np.diff(ax), np.diff(ay)
    L2 = bx * bx + by * by
    # t = (ap . b) / |b|^2 on legs with a length, 0 on the others
    has_length = L2 > 0
    l2_safe = np.where(has_length, L2, 1.0)
    degenerate = not bool(np.all(has_length))
    sorted_w = bool(np.all(w[1:] >= w[:-1]))
    if sorted_w:
        first_before = int(np.searchsorted(w, 1, side="left"))
        last_after = int(np.searchsorted(w, n - 2, side="right"))
    out = np.empty(len(p))
    for i in range(0, len(p), _CHUNK):
        px, py, wc = p[i:i + _CHUNK, 0], p[i:i + _CHUNK, 1], w[i:i + _CHUNK]
        best = None
        for before in (True, False):
            seg = np.maximum(wc - 1, 0) if before else np.minimum(wc, n - 2)
            apx, apy = px - ax.take(seg), py - ay.take(seg)
            sx, sy = bx.take(seg), by.take(seg)
            t = apx * sx
            t += apy * sy
            t /= l2_safe.take(seg)
            if degenerate:
                t[~has_length.take(seg)] = 0.0
            np.clip(t, 0.0, 1.0, out=t)
            sx *= t
            apx -= sx
            sy *= t
            apy -= sy
            apx *= apx
            apy *= apy
            d2 = apx
            d2 += apy
            # the points whose vertex has no such leg
            if not sorted_w:
                d2[(wc < 1) if before else (wc > n - 2)] = np.inf
            elif before and first_before > i:
                d2[:first_before - i] = np.inf
            elif not before and last_after < i + len(wc):
                d2[max(last_after - i, 0):] = np.inf
            best = d2 if best is None else np.minimum(best, d2, out=best)
        best[~np.isfinite(best)] = 0.0
        out[i:i + _CHUNK] = np.sqrt(best)
    return out


def _leg_grade(index: int, climb_rad: float, descent_rad: float) -> LegGrade:
    """A LegGrade without the frozen dataclass constructor (10,000 legs add up)."""
    g = object.__new__(LegGrade)
    g.__dict__.update(index=index, climb_rad=climb_rad, descent_rad=descent_rad)
    return g


def _leg_grades(climb_rad: list, descent_rad: list) -> tuple:
    """The LegGrade of every leg (as :func:`_leg_grade`), their fields made in one
    comprehension and the objects in one ``map``."""
    from collections import deque
    from itertools import repeat

    fields = [{"index": i, "climb_rad": c, "descent_rad": d}
              for i, c, d in zip(range(len(climb_rad)), climb_rad, descent_rad)]
    out = list(map(object.__new__, repeat(LegGrade, len(fields))))
    deque(map(object.__setattr__, out, repeat("__dict__"), fields), maxlen=0)
    return tuple(out)


#: Point-anchor pairs up to which the nearest anchors are found by comparing every pair
#: (numpy, ~1 ms at the limit; a 20-waypoint run has ~5,000); beyond, a k-d tree (importing
#: scipy.spatial costs ~0.3 s of start-up, more than a small mission's whole smoothing).
_BRUTE_PAIRS = 100_000


def _nearest_anchors(P: np.ndarray, A: np.ndarray, k: int) -> np.ndarray:
    """Indices (n, k) of the ``k`` anchors ``A`` nearest each point of ``P``, in any order.

    The set is what a k-d tree finds (distances have no rounding that could reorder them,
    checked here): on small inputs by comparing all pairs; where the k-th and the next
    anchor are as near as rounding allows (a tie, which the tree breaks its own way), on
    large inputs and for non-finite points, by the tree itself.
    """
    n, a = len(P), len(A)
    if 0 < n * a <= _BRUTE_PAIRS and np.isfinite(P).all() and np.isfinite(A).all():
        dx = P[:, None, 0] - A[None, :, 0]
        dy = P[:, None, 1] - A[None, :, 1]
        d2 = dx * dx + dy * dy
        if a <= k:
            return np.broadcast_to(np.arange(a), (n, a))
        part = np.argpartition(d2, k, axis=1)  # the k nearest first, then the (k+1)-th
        rows = np.arange(n)[:, None]
        near, nxt = d2[rows, part[:, :k]], d2[rows[:, 0], part[:, k]]
        # a clear gap between the k-th and the (k+1)-th: no rounding of either makes them swap
        if np.all(nxt > near.max(axis=1) * (1.0 + 1e-9) + 1e-12):
            return part[:, :k]
    from scipy.spatial import cKDTree

    # an unbalanced tree builds in half the time and finds the same neighbours
    return cKDTree(A, balanced_tree=False, compact_nodes=False).query(P, k=k)[1]


def distance_to_polyline(points: np.ndarray, poly: np.ndarray, stride: int = 8) -> np.ndarray:
    """Distance from each of ``points`` (n, 2) to the polyline through ``poly`` (m, 2).

    Candidates come from a k-d tree over every ``stride``-th vertex (the 4 nearest); the
    distance is then taken exactly to every segment within ``stride`` vertices of each
    candidate. Exact unless the polyline's nearest part lies further along it than that from
    every candidate, which takes a polyline folding back within a few samples.
    """
    P = np.asarray(points, dtype=float)
    Q = np.asarray(poly, dtype=float)
    m = len(Q)
    if m == 1:
        return np.hypot(*(P - Q[0]).T)
    anchors = np.arange(0, m, stride)
    if anchors[-1] != m - 1:
        anchors = np.append(anchors, m - 1)
    k = min(4, anchors.size)
    nn = _nearest_anchors(P, Q[anchors], k)
    nn = anchors[np.asarray(nn).reshape(len(P), k)]
    best = np.full(len(P), np.inf)  # squared distances
    Qx, Qy = np.ascontiguousarray(Q[:, 0]), np.ascontiguousarray(Q[:, 1])
    dx, dy = np.diff(Qx), np.diff(Qy)
    L2 = dx * dx + dy * dy
    inv = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)

    def nearest_squared(rows, windows):
        # min over the segments a -> a+1 of windows[r] (an index array per row) of the squared
        # distance from P[rows[r]]; in chunks of rows, so the temporaries stay in cache
        step = max(1, 16384 // windows.shape[1])
        for lo in range(0, rows.size, step):
            r = rows[lo:lo + step]
            a = windows[lo:lo + step]
            apx, apy = P[r, 0][:, None] - Qx[a], P[r, 1][:, None] - Qy[a]
            bx, by = dx[a], dy[a]
            t = (apx * bx + apy * by) * inv[a]
            np.clip(t, 0.0, 1.0, out=t)
            ex, ey = apx - t * bx, apy - t * by
            best[r] = np.minimum(best[r], (ex * ex + ey * ey).min(axis=1))

    # the windows of a point's candidates mostly overlap (neighbouring anchors): where they
    # leave no gap, their union is measured once; the minimum over the same set of segments
    # is the same number
    cs = np.sort(nn, axis=1)
    width = (k + 1) * stride + 1
    one = (cs[:, -1] - cs[:, 0] <= (k - 1) * stride) & \
        np.all(np.diff(cs, axis=1) <= 2 * stride + 1, axis=1)
    rows = np.nonzero(one)[0]
    if rows.size:
        # [first - stride, last + stride]: windows longer than that repeat its last segment
        span = cs[rows, :1] - stride + np.arange(width)[None, :]
        nearest_squared(rows, np.clip(np.minimum(span, cs[rows, -1:] + stride), 0, m - 2))
    rows = np.nonzero(~one)[0]
    if rows.size:
        offs = np.arange(-stride, stride + 1)
        for c in range(k):  # segment a -> a+1
            nearest_squared(rows, np.clip(nn[rows, c][:, None] + offs[None, :], 0, m - 2))
    return np.sqrt(best)


def nearest_parameters(spline, points: np.ndarray, vertex_u: np.ndarray, grid: int = 17) -> np.ndarray:
    """Parameter of the curve point nearest each vertex, searched only within its corner.

    The window of vertex i is [mid(u[i-1], u[i]), mid(u[i], u[i+1])]; the ends get 0 and 1.
    Returns non-decreasing parameters (n,).
    """
    spline = _as_pieces(spline)
    vu = np.asarray(vertex_u, dtype=float)
    n = vu.size
    out = vu.copy()
    if n <= 2:
        out[0], out[-1] = 0.0, 1.0
        return out
    mid = 0.5 * (vu[:-1] + vu[1:])
    lo = np.concatenate([[0.0], mid])[1:-1]
    hi = np.concatenate([mid, [1.0]])[1:-1]
    frac = np.linspace(0.0, 1.0, grid)
    U = lo[:, None] + (hi - lo)[:, None] * frac[None, :]
    P = points[1:-1, :2]
    C = spline(U.ravel()).reshape(n - 2, grid, 2)
    d2 = ((C - P[:, None, :]) ** 2).sum(axis=2)
    j = np.argmin(d2, axis=1)
    rows = np.arange(n - 2)
    u = U[rows, j]
    cell = (hi - lo) / (grid - 1)
    ulo = np.maximum(lo, u - cell)
    uhi = np.minimum(hi, u + cell)
    # Newton on f(u) = (C(u) - P) . C'(u), kept inside the cell found on the grid
    for _ in range(4):
        c0, c1, c2 = spline.derivs(u)
        r = c0 - P
        f = (r * c1).sum(axis=1)
        fp = (c1 * c1).sum(axis=1) + (r * c2).sum(axis=1)
        ok = fp > 1e-12
        u = np.clip(u - np.where(ok, f / np.where(ok, fp, 1.0), 0.0), ulo, uhi)
    out[1:-1] = u
    out[0], out[-1] = 0.0, 1.0
    return np.maximum.accumulate(out)


#: A leg whose along-track length on the curve is below this fraction of its share of the
#: curve (leg length / polyline length · curve length, at most the leg length) is "collapsed"
#: (see spread_collapsed).
COLLAPSED_LEG_FRACTION = 0.25


def spread_collapsed(s_vertex: np.ndarray, points_en: np.ndarray, length_m: float) -> np.ndarray:
    """Spread the waypoints of collapsed legs along the curve, in proportion to the legs.

    Where the smoothed curve cannot reach a vertex (a hairpin tip the bound removes), the
    nearest curve points of neighbouring waypoints coincide, and an altitude change between
    them would have to be flown over no distance at all. Each maximal group of collapsed legs
    gets its waypoints' ``s`` spread between the surrounding good ones in proportion to the
    original leg lengths. Vertices that really coincide keep their shared ``s``.
    """
    s = np.asarray(s_vertex, dtype=float).copy()
    leg = np.hypot(*np.diff(points_en, axis=0).T)
    total = leg.sum()
    if s.size < 3 or total <= 0:
        return s
    # a leg's share of the curve, but never more than the leg: where outside turns make the
    # curve several times the polyline, a straight lane is as long on the curve as drawn
    share = np.minimum(leg / total * length_m, leg)
    bad = (np.diff(s) < COLLAPSED_LEG_FRACTION * share) & (leg > 0)
    i = 0
    n_legs = bad.size
    while i < n_legs:
        if not bad[i]:
            i += 1
            continue
        j = i
        while j + 1 < n_legs and bad[j + 1]:
            j += 1
        a, b = i, j + 1  # vertices bounding the group of legs i..j
        # widen by one leg on each side until the group has room along the curve
        while s[b] - s[a] < COLLAPSED_LEG_FRACTION * share[a:b].sum() and (a > 0 or b < s.size - 1):
            a, b = max(a - 1, 0), min(b + 1, s.size - 1)
        cum = np.concatenate([[0.0], np.cumsum(leg[a:b])])
        if cum[-1] > 0 and s[b] > s[a]:
            s[a:b + 1] = s[a] + (s[b] - s[a]) * cum / cum[-1]
        i = max(j + 1, b)
    return s


def with_end_tangents(points, k_max: float, start_tangent=None, end_tangent=None, turns_out=None,
                      start_straight_m: float = 0.0):
    """Add a point after the first / before the last one so the curve ends along a direction.

    The smoothed curve leaves its first point along the first leg. To fly *through* an anchor
    waypoint (a DO_JUMP target, a pinned waypoint) without a corner there, the runs on both
    sides must meet it along one direction: the bisector of its two legs, or the direction of
    the straight leg on its other side. A point at distance d along that direction makes the
    first leg point that way; d is the corner room (:func:`uavspline.geometry.corner.corner_room`) of the turn from it
    onto the original first leg, at most half of that leg. A turn back of more than 120
    degrees gets a bulb beyond the end instead (:func:`end_turn_polygon`), when ``turns_out``
    is a list: ``(node, EndTurn)`` is appended to it for each (None: the corner stays).

    A single leg (two points) with both directions given is a curve from pose to pose: the
    Dubins path of :func:`pose_turn_polygon`, after ``start_straight_m`` flown straight along
    the start direction (a takeoff's climb-out), when ``turns_out`` is a list; otherwise, or
    when no such polygon fits the bound, a point at each end as above.

    Returns the polyline and the position of each input point in it.
    """
    P = np.asarray(points, dtype=float)
    n = len(P)
    index = np.arange(n)
    if n < 2:
        return P, index
    if n == 2 and start_tangent is not None and end_tangent is not None and turns_out is not None:
        pt = pose_turn_polygon(P[0], start_tangent, P[1], end_tangent, k_max, straight_m=start_straight_m)
        if pt is not None:
            turns_out.append((0, pt))
            return np.concatenate([P[:1], pt.vertices, P[1:]]), np.array([0, len(pt.vertices) + 1])
    def aux(end, nxt, t):
        t = np.asarray(t, dtype=float)
        t = t / np.hypot(*t)
        leg = nxt - end
        ell = float(np.hypot(*leg))
        if ell <= 0:
            return None
        cosang = float(np.clip(np.dot(t, leg / ell), -1.0, 1.0))
        if cosang > 1.0 - 1e-9:
            return None  # already along the leg
        if cosang < -0.5:
            # turning back more than 120 degrees: a bulb beyond the end along t, as a Dubins
            # path onto the leg (uavspline.geometry.turns), instead of a corner at the end; without
            # ``turns_out`` (no outside turns wanted) the corner stays
            return end_turn_polygon(end, t, nxt, k_max) if turns_out is not None else None
        turn = np.arccos(cosang)
        half = 0.5 * (np.pi - turn)
        d = CORNER_ROOM_SLACK * 4.0 * np.cos(half) / np.sin(half) ** 2 / k_max
        return (end + min(d, 0.5 * ell) * t)[None, :]

    first = aux(P[0], P[1], start_tangent) if start_tangent is not None else None
    last = aux(P[-1], P[-2], -np.asarray(end_tangent, float)) if end_tangent is not None else None
    if isinstance(first, EndTurn):
        if turns_out is not None:
            turns_out.append((0, first))
        first = first.vertices
    if isinstance(last, EndTurn):
        if turns_out is not None:
            turns_out.append((n - 1, last))
        last = last.vertices
    rows = [P[:1]]
    if first is not None:
        rows.append(first)
    rows.append(P[1:-1])
    if last is not None:
        rows.append(last[::-1])  # planned from the end backwards
    rows.append(P[-1:])
    out = np.concatenate(rows)
    index = np.arange(n) + (len(first) if first is not None else 0)
    index[0] = 0
    index[-1] = len(out) - 1
    return out, index


def end_turn_polygon(end, t, nxt, k_max: float) -> "EndTurn | None":
    """Vertices after ``end`` so the curve leaves it along ``t`` and joins the leg to ``nxt``.

    For a turn back of more than 120 degrees (a first waypoint that reverses the takeoff
    leg, a jump leg flown back the way it came): the shortest Dubins path from ``end`` along
    ``t`` to ``nxt`` along the leg ``end -> nxt``, as the tangent polygon the segment method
    rounds within the bound (the planning radius of :mod:`uavspline.geometry.turns`, raised until
    every corner's exact peak, the corner at ``nxt`` onto the straight leg included, is below
    ``k_max``). Returns an :class:`EndTurn` (the vertices, the Dubins word, the planning
    radius, the planned length and path), or None when no radius keeps the polygon within the
    bound.
    """
    end = np.asarray(end, float)
    nxt = np.asarray(nxt, float)
    leg = nxt - end
    ell = float(np.hypot(*leg))
    if ell <= 0:
        return None
    return pose_turn_polygon(end, t, nxt, leg / ell, k_max)


def pose_turn_polygon(p0, t0, p1, t1, k_max: float, straight_m: float = 0.0,
                      max_length_m: float | None = None) -> "EndTurn | None":
    """Vertices between ``p0`` and ``p1`` so the curve leaves ``p0`` along ``t0`` and arrives
    at ``p1`` along ``t1``.

    The shortest Dubins path from ``p0 + straight_m * t0`` (a straight flown first: the
    climb-out of a takeoff) to ``p1``, as the tangent polygon the segment method rounds
    within the bound: the planning radius of :mod:`uavspline.geometry.turns`, raised until every
    corner's exact peak is below ``k_max``, the corners onto the straights through ``p0``
    along ``t0`` and through ``p1`` along ``t1`` included (the runs on both sides go on
    along them). The polygon's first leg lies along ``t0`` and its last along ``t1``, so the
    curve has exactly those tangents at its ends.

    Returns an :class:`EndTurn`, or None when no radius keeps the polygon within the bound,
    the path needs no vertex (``p1`` straight ahead along ``t0 == t1``), or it would be
    longer than ``max_length_m``.
    """
    import math

    from uavspline.geometry.turns import (
        _RADIUS_ITERATIONS,
        RADIUS_MARGIN,
        REVERSAL_STRAIGHT_TURN_RADII,
        STEP_DEG,
        _corner_peaks,
        _tangent_polygon,
        dubins_points,
        planned_dubins,
    )

    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    t0 = np.asarray(t0, float) / float(np.hypot(*t0))
    t1 = np.asarray(t1, float) / float(np.hypot(*t1))
    dist = float(np.hypot(*(p1 - p0)))
    if not dist > 0:
        return None
    h0, h1 = math.atan2(t0[1], t0[0]), math.atan2(t1[1], t1[0])
    step = math.radians(STEP_DEG)
    rho = RADIUS_MARGIN * 2.0 / (k_max * math.cos(0.5 * step))
    for _ in range(_RADIUS_ITERATIONS):
        e = rho * math.tan(0.5 * step)
        s0 = p0 + (straight_m + e) * t0
        s1 = p1 - e * t1
        if 2.0 * e >= dist:
            return None  # the ends are closer than the room the first and last vertex need
        # the bulbs' Dubins path: straights between the opposite arcs of a CCC word
        word, segs = planned_dubins((s0[0], s0[1], h0), (s1[0], s1[1], h1), rho,
                                    REVERSAL_STRAIGHT_TURN_RADII / k_max)
        length = 2.0 * e + straight_m + sum(L for _, L in segs)
        if max_length_m is not None and length > max_length_m:
            return None
        verts = np.asarray(_tangent_polygon((s0[0], s0[1], h0), segs, rho, step),
                           dtype=float).reshape(-1, 2)
        # the curve must also turn off the straight before p0 and onto the one beyond p1
        local = np.vstack([(p0 - e * t0)[None], p0[None], verts, p1[None], (p1 + e * t1)[None]])
        peaks = _corner_peaks(local)
        worst = float(np.max(peaks)) if peaks.size else 0.0
        if worst <= k_max * (1.0 - 1e-3):
            if not len(verts):
                return None
            start = (s0[0], s0[1], h0)
            samples = np.vstack([p0[None], dubins_points(start, segs, rho, 0.1 * rho), p1[None]])
            if straight_m > 0:
                # a vertex where the straight ends keeps the curve on it up to there (the
                # segment method rounds a corner over half of each leg)
                verts = np.vstack([(p0 + straight_m * t0)[None], verts])
            return EndTurn(verts, word, rho, length, samples)
        rho *= min(2.0, worst / k_max) * 1.005
    return None


@dataclass(frozen=True)
class EndTurn:
    """A bulb planned at a run end (:func:`end_turn_polygon`)."""

    vertices: np.ndarray
    word: str
    radius_m: float
    length_m: float
    planned_en: np.ndarray


def _end_turn_record(node: int, et: "EndTurn", n: int):
    """An end bulb as an :class:`uavspline.geometry.turns.OutsideTurn` between the end node and its
    neighbour (``inside_miss_m`` None: the alternative is a corner at the end, not a cut)."""
    from uavspline.geometry.turns import OutsideTurn

    a, b = (0, 1) if node == 0 else (n - 2, n - 1)
    planned = et.planned_en if node == 0 else et.planned_en[::-1]
    return OutsideTurn(first_index=a, last_index=b, words=(et.word,), radius_m=et.radius_m,
                       length_m=et.length_m, inside_miss_m=None, excursion_m=0.0, planned_en=planned)


def _corner_deviations(c0, uh, sh, vertex_u, P, split_u=None):
    """Per node, how far the curve (samples c0 at parameters uh, arc lengths sh) leaves the
    drawn legs P; the distance of each node to the curve; the mean deviation.

    Each node's window of curve runs from halfway between it and the previous node (in curve
    parameter) to halfway to the next; ``split_u`` (n - 1,) may move those boundaries (the
    outside turn of a single corner belongs to it up to where it rejoins the leg).
    See :attr:`RunPath.corner_deviation_m`, ``miss_m`` and ``deviation_mean_m``.
    """
    n = len(P)
    if n >= 3:
        mid = 0.5 * (vertex_u[:-1] + vertex_u[1:]) if split_u is None else split_u
        # corner window of each sample, 0..n-1: np.searchsorted(mid, uh, side="right"), counted
        # from the other side (uh is sorted, mid short)
        if np.all(mid[1:] >= mid[:-1]):
            hits = np.bincount(np.searchsorted(uh, mid, side="left"), minlength=uh.size + 1)
            w = np.cumsum(hits[:uh.size])
        else:
            w = np.searchsorted(mid, uh, side="right")
    else:
        w = np.where(uh < 0.5, 0, 1)
    # distance of each sample to the leg before its window's vertex (w-1 -> w) and after it
    # (w -> w+1); none before the first vertex, none after the last
    dev = _corner_leg_distance(c0, P, w)
    corner_dev = _group_reduce(np.maximum, dev, w, n, 0.0)
    # a waypoint the curve does not come near (a vertex the bounding removed) is a deviation
    # too, though every curve point may be close to some leg
    miss = distance_to_polyline(P, c0)
    corner_dev = np.maximum(corner_dev, miss)
    wts = np.gradient(sh) if sh.size > 1 else np.ones(1)
    dev_mean = float(np.sum(dev * wts) / np.sum(wts)) if np.sum(wts) > 0 else 0.0
    return corner_dev, miss, dev_mean


#: Runs with at least this many samples measure their corner deviations in a worker thread
#: while the vertical plane is smoothed (numpy releases the GIL in its loops: on two cores
#: the two overlap).
PARALLEL_MIN_SAMPLES = 50_000


def _turns_step(poly: np.ndarray, node_index: np.ndarray, k_max: float, turns: str, fixed=None):
    """The outside-turns stage (:mod:`uavspline.geometry.turns`) on a polygon holding the nodes at
    ``node_index``: new polygon, position of each old vertex in it, turns (by node index)."""
    from uavspline.geometry.turns import TURN_MODES, plan_outside_turns, turns_by_node

    if turns not in TURN_MODES:
        raise InputError(f"turns must be one of {TURN_MODES}, got {turns!r}")
    if turns == "inside":
        return poly, np.arange(len(poly)), ()
    res = plan_outside_turns(poly, k_max, fixed=fixed)
    return res.points, res.index, turns_by_node(res.turns, node_index)


def _segment_horizontal(P2, k_h_1_m, start_tangent, end_tangent, turns, start_straight_m, smooth, method):
    """The horizontal curve by the segment method (``turns`` "outside" or "inside"): the
    smoothing result, the outside turns (by node), the subdivision index of the turns' polygon
    and the position of each node in the smoothed polygon."""
    pts = P2
    end_turns = []
    e_poly, e_index = with_end_tangents(pts, k_h_1_m, start_tangent, end_tangent,
                                        turns_out=end_turns if turns != "inside" else None,
                                        start_straight_m=start_straight_m)
    # after the end tangents: a turn next to a run end must start from the leg really flown
    fixed = np.zeros(len(e_poly), dtype=bool)
    for node, _ in end_turns:  # the bulb's vertices lie between the end node and its neighbour
        lo, hi = (e_index[0], e_index[1]) if node == 0 else (e_index[-2], e_index[-1])
        fixed[lo + 1:hi] = True
    t_poly, t_index, t_turns = _turns_step(e_poly, e_index, k_h_1_m, turns, fixed)
    t_turns = tuple(sorted(tuple(t_turns) + tuple(_end_turn_record(node, et, len(pts)) for node, et in end_turns),
                           key=lambda t: t.first_index))
    h_poly, h_sub = subdivide_for_corners(t_poly, k_h_1_m)
    h_index = h_sub[t_index[e_index]]
    H = smooth(h_poly, k_h_1_m, method=method)
    return H, t_turns, h_sub, h_index


def _fidelity_horizontal(P2, k_h_1_m, start_tangent, end_tangent, pass_m, start_straight_m):
    """The horizontal curve of turns chosen for fidelity (:mod:`uavspline.geometry.turnplan`): the
    B-spline laid on the plan (:func:`uavspline.geometry.arcs.spline_on_plan`) and no outside-turn
    records."""
    from uavspline.geometry.arcs import spline_on_plan
    from uavspline.geometry.turnplan import plan_run

    P2 = np.asarray(P2, dtype=float)
    # repeated nodes are one node of the plan (they share its place along the curve)
    step = np.hypot(*np.diff(P2, axis=0).T)
    extent = float(np.max(np.abs(P2 - P2[0]))) if len(P2) else 0.0
    new = np.concatenate([[True], step > 1e-9 * max(extent, 1.0)])
    group = np.cumsum(new) - 1
    U = P2[new]
    U[-1] = P2[-1]
    pm = None
    if pass_m is not None:
        pm = np.full(len(U), np.inf)
        np.minimum.at(pm, group, np.asarray(pass_m, dtype=float))
    plan = plan_run(U, k_h_1_m, start_tangent=start_tangent, end_tangent=end_tangent, pass_m=pm,
                    start_straight_m=start_straight_m)
    if not plan.g1:
        # a plan with a corner (a case the planner does not cover): the segment method's
        # outside turns instead, whose bound holds on every input
        return None, ()
    # the curvature is measured on the path's own samples (build_run_path)
    H = spline_on_plan(plan, k_h_1_m, measure=False)
    if len(U) != len(P2):
        import dataclasses
        vu = np.asarray(H.vertex_u)[group]
        vu[0], vu[-1] = 0.0, 1.0
        pieces = H.pieces
        H = dataclasses.replace(H, vertex_u=vu)
        H.__dict__["pieces"] = pieces
    return H, ()


def build_run_path(points, k_h_1_m: float, k_v_1_m: float, *, sample_tol_m: float = 1.0,
                   min_step_m: float = 0.05, max_step_m: float = 20.0,
                   seqs: Sequence[int] | None = None, smoother: Callable | None = None,
                   method: str = "auto", timings: dict | None = None,
                   start_tangent=None, end_tangent=None, turns: str = "fidelity",
                   start_straight_m: float = 0.0, pass_m=None) -> RunPath:
    """Smooth one run in both planes and sample the 3D path.

    Parameters
    ----------
    points : array_like (n, 3)
        Nodes: east, north (local metres) and altitude (mission frame, metres); n >= 2.
    k_h_1_m, k_v_1_m : float
        Curvature bounds of the horizontal and vertical planes (1/m).
    sample_tol_m : float
        Smallest tolerance the samples will be used for (sets the sampling density).
    min_step_m, max_step_m : float
        Bounds on the sample spacing along the path.
    seqs : sequence of int, optional
        Mission seq of each node, for error messages.
    smoother : callable, optional
        ``smoother(points (n, 2), k_max, method=...)`` with the ``smooth_polyline`` result
        contract; defaults to :func:`uavspline.smooth_polyline`.
    timings : dict, optional
        Seconds spent per stage are added to it (for benchmarks).
    start_tangent, end_tangent : array_like (2,), optional
        Direction the curve must have at its first / last point, when not along the first /
        last leg (a waypoint anchor the aircraft flies through: see :func:`with_end_tangents`).
    turns : {"outside", "inside"}
        ``"outside"``: U-turns too tight for the segment method are planned as bulbs beyond
        the legs (:func:`uavspline.geometry.turns.plan_outside_turns`); ``"inside"``: never (the curve
        stays in the hull of the waypoints, cutting across such turns).
    start_straight_m : float
        For a single leg with both tangents: distance flown straight along ``start_tangent``
        before the curve may turn (the climb-out of a takeoff; :func:`with_end_tangents`).

    Raises
    ------
    InputError
        Bad shapes, non-finite values, non-positive bounds.
    InfeasibleError
        When the altitude cannot be made a function of the distance flown.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise InputError(f"points must have shape (n >= 2, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("points must be finite")
    for name, v in (("k_h_1_m", k_h_1_m), ("k_v_1_m", k_v_1_m), ("sample_tol_m", sample_tol_m)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive finite number, got {v}")
    smooth = smoother or _default_smoother()
    seqs = list(seqs) if seqs is not None else list(range(len(pts)))

    lap = _Laps(timings)
    # --- horizontal plane
    H = None
    if turns == "fidelity":
        if len(pts) and float(np.max(np.hypot(*(pts[:, :2] - pts[0, :2]).T))) <= 0:
            raise CollapsedRun("every node of the run is on one spot")
        H, t_turns = _fidelity_horizontal(pts[:, :2], k_h_1_m, start_tangent, end_tangent, pass_m,
                                          start_straight_m)
        h_sub = np.arange(len(pts))
        h_index = h_sub
    if H is None or turns != "fidelity":
        H, t_turns, h_sub, h_index = _segment_horizontal(pts[:, :2], k_h_1_m, start_tangent, end_tangent,
                                                         "outside" if turns == "fidelity" else turns,
                                                         start_straight_m, smooth, method)
    hp = _as_pieces(H)
    lap("smooth horizontal")
    uh, uh_span = _sample_parameters(hp, sample_tol_m, min_step_m, max_step_m)
    c0, c1, c2 = _derivs_in_halves(hp, uh, uh_span)
    speed_h, kh = speed_curvature(c1, c2)
    if H.method == "arcs":
        k_found = float(kh.max()) if kh.size else 0.0
        if not k_found <= k_h_1_m:
            # over the bound (not seen on any plan measured; PEAK_FACTOR's margin): the
            # segment method instead
            H, t_turns, h_sub, h_index = _segment_horizontal(pts[:, :2], k_h_1_m, start_tangent, end_tangent,
                                                             "outside", start_straight_m, smooth, method)
            hp = _as_pieces(H)
            uh, uh_span = _sample_parameters(hp, sample_tol_m, min_step_m, max_step_m)
            c0, c1, c2 = _derivs_in_halves(hp, uh, uh_span)
            speed_h, kh = speed_curvature(c1, c2)
        else:
            import dataclasses
            H = dataclasses.replace(H, max_curvature=k_found)
            H.__dict__["pieces"] = hp
    sh = arc_length(c0, kh)
    L = float(sh[-1])
    poly_len = float(np.sum(np.hypot(*np.diff(pts[:, :2], axis=0).T)))
    if not L > 1e-6 * max(poly_len, 1.0):
        raise CollapsedRun(f"the smoothed curve of a {poly_len:.0f} m run has length {L:.3g} m")
    vertex_u = np.asarray(H.vertex_u, dtype=float)[h_index]
    # a single corner's outside turn is its own up to where it rejoins the outgoing leg
    split_u = None
    for t in t_turns:
        if getattr(t, "join_index", None) is not None and 0 <= t.first_index < len(pts) - 1:
            if split_u is None:
                split_u = 0.5 * (vertex_u[:-1] + vertex_u[1:])
            c = t.first_index
            split_u[c] = min(max(float(H.vertex_u[h_sub[t.join_index]]), vertex_u[c]), vertex_u[c + 1])
    u_near = nearest_parameters(hp, pts, vertex_u)
    s_vertex = np.interp(u_near, uh, sh)
    s_vertex[0], s_vertex[-1] = 0.0, L
    s_vertex = spread_collapsed(np.maximum.accumulate(s_vertex), pts[:, :2], L)
    s_corner = np.interp(vertex_u, uh, sh)
    lap("sample horizontal, s of waypoints")
    # the deviation from the drawn legs needs only the horizontal samples
    deviations = None
    if uh.size >= PARALLEL_MIN_SAMPLES:
        from concurrent.futures import ThreadPoolExecutor
        pool = ThreadPoolExecutor(max_workers=1)
        deviations = pool.submit(_corner_deviations, c0, uh, sh, vertex_u, pts[:, :2], split_u)
        pool.shutdown(wait=False)  # the thread ends with its one task

    # --- vertical plane, (s, alt)
    V = None
    last_err = None
    methods = [method] + [m for m in ("double", "single") if m != method]
    for m in methods:
        v_poly, _ = subdivide_for_corners(np.column_stack([s_vertex, pts[:, 2]]), k_v_1_m)
        V = smooth(v_poly, k_v_1_m, method=m)
        if np.all(np.diff(np.asarray(V.control_points)[:, 0]) >= -1e-9 * max(L, 1.0)):
            last_err = None
            break
        last_err = m
    if last_err is not None:
        ds = np.diff(s_vertex)
        da = np.abs(np.diff(pts[:, 2]))
        with np.errstate(divide="ignore", invalid="ignore"):
            steep = np.where(ds > 0, da / np.where(ds > 0, ds, 1.0), np.inf)
        i = int(np.argmax(steep))
        raise InfeasibleError(
            f"seq {seqs[i + 1]}: altitude change of {da[i]:.1f} m over {ds[i]:.1f} m along the "
            f"path cannot be smoothed as a function of distance (vertical bound "
            f"{k_v_1_m:.4g} 1/m)", seq=seqs[i + 1])
    lap("smooth vertical")
    vp = _as_pieces(V)
    uv, uv_span = _sample_parameters(vp, sample_tol_m, min_step_m, max_step_m)
    v0, v1, v2 = vp.derivs(uv, span=uv_span)
    sv = np.maximum.accumulate(v0[:, 0])
    sv[0], sv[-1] = 0.0, L
    with np.errstate(divide="ignore", invalid="ignore"):
        S1 = np.where(v1[:, 0] > 1e-12, v1[:, 0], np.nan)
        slope_v = v1[:, 1] / S1
        add_v = (v2[:, 1] * v1[:, 0] - v1[:, 1] * v2[:, 0]) / S1 ** 3
    slope_v = np.nan_to_num(slope_v, nan=0.0, posinf=0.0, neginf=0.0)
    add_v = np.nan_to_num(add_v, nan=0.0, posinf=0.0, neginf=0.0)
    kv = curvature(v1, v2)

    # --- one grid of along-track samples for both planes
    # the horizontal samples are already evaluated; only the vertical grid's extra distances
    # need a horizontal point (found by arc length)
    # (both grids are sorted: set difference and merge by binary search, not by sorting)
    s_extra = sv[(sv > 0) & (sv < L)]
    j = np.zeros(0, dtype=np.intp)
    if s_extra.size:
        s_extra = s_extra[np.concatenate([[True], s_extra[1:] != s_extra[:-1]])]
        j = np.searchsorted(sh, s_extra)
        fresh = sh[np.minimum(j, sh.size - 1)] != s_extra
        s_extra, j = s_extra[fresh], j[fresh]
    # (no extra distance is one of sh: the first sample at or after it is after it, and its
    # place among the samples is the same from either side)
    at_x = j + np.arange(s_extra.size)  # their places in the merge
    at_h = np.ones(sh.size + s_extra.size, dtype=bool)
    at_h[at_x] = False
    at_h = np.flatnonzero(at_h)  # (an index array assigns faster than a mask)

    def merged(h_values, x_values):
        out = np.empty(sh.size + s_extra.size)
        out[at_h] = h_values
        out[at_x] = x_values
        return out

    def vertical_columns():
        # the merged distances and the vertical curve's values there: they need no horizontal
        # point, so on long runs a worker thread makes them while the extra points are found
        s_all = merged(sh, s_extra)
        return s_all, [np.interp(s_all, sv, v) for v in (v0[:, 1], kv, slope_v, add_v)]

    columns = None
    if uh.size >= PARALLEL_MIN_SAMPLES:
        from concurrent.futures import ThreadPoolExecutor
        pool = ThreadPoolExecutor(max_workers=1)
        columns = pool.submit(vertical_columns)
        pool.shutdown(wait=False)
    u_extra = u_at_s(hp, s_extra, sh, uh, speed_samples=speed_h, span_samples=uh_span, below=j - 1) \
        if s_extra.size else np.empty(0)
    x0, x1, x2 = hp.derivs(u_extra) if s_extra.size else (np.empty((0, 2)),) * 3
    k_all = merged(kh, curvature(x1, x2))
    east, north = merged(c0[:, 0], x0[:, 0]), merged(c0[:, 1], x0[:, 1])
    s_all, (alt_all, kv_all, slope_all, add_all) = columns.result() if columns is not None else vertical_columns()
    samples = PathSamples(s_m=s_all, east_m=east, north_m=north, alt_m=alt_all, k_h_1_m=k_all,
                          k_v_1_m=kv_all, slope=slope_all, alt_dd_1_m=add_all)

    lap("sample vertical, merge grids")
    if deviations is not None:
        corner_dev, miss, dev_mean = deviations.result()
    else:
        corner_dev, miss, dev_mean = _corner_deviations(c0, uh, sh, vertex_u, pts[:, :2], split_u)
    n = len(pts)

    # --- climb / descent per leg on the flown (smoothed) profile
    leg = np.clip(np.searchsorted(s_vertex, sv, side="right") - 1, 0, n - 2)
    climb = _group_reduce(np.maximum, slope_v, leg, n - 1, -np.inf)
    descent = _group_reduce(np.minimum, slope_v, leg, n - 1, np.inf)
    ds_leg = np.diff(s_vertex)
    da_leg = np.diff(pts[:, 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        drawn = np.where(ds_leg > 0, da_leg / np.where(ds_leg > 0, ds_leg, 1.0), np.sign(da_leg) * np.inf)
    climb = np.where(np.isfinite(climb), climb, drawn)
    descent = np.where(np.isfinite(descent), descent, drawn)
    climb_rad = np.arctan(np.maximum(climb, 0.0)).tolist()
    descent_rad = np.arctan(np.maximum(-descent, 0.0)).tolist()
    grades = _leg_grades(climb_rad, descent_rad)

    lap("deviation and grades")
    return RunPath(horizontal=H, vertical=V, points=pts, s_vertex_m=s_vertex, s_corner_m=s_corner,
                   length_m=L, corner_deviation_m=corner_dev, miss_m=miss, deviation_mean_m=dev_mean,
                   grades=grades, samples=samples, _h_u=uh, _h_s=sh, _v_u=uv, _v_s=sv,
                   _h_pp=hp, _v_pp=vp, outside_turns=t_turns)
