"""A planned path of straights and arcs, and the C2 cubic B-spline laid on it.

The segment method (:mod:`uavspline.geometry.smooth`) inserts a midpoint on every leg of its polygon,
where the curve has zero curvature: along an arc planned as a polygon the aircraft banks up to
its limit and back to level once per vertex, and on average turns on about twice its radius.
Here the turns are planned first, as arcs of one radius joined by straights (a G1 path,
:class:`PlannedPath`, made by :mod:`uavspline.geometry.turnplan`), and the B-spline's control polygon is
laid on that plan: points of the plan evenly spaced in distance, ``rho * step`` apart
(:data:`STEP_DEG`), except in the middle of long straights, where collinear points need no
company (zero curvature whatever their spacing).

Why that works: a uniform cubic B-spline of evenly spaced points of a curve is the curve
smoothed by the B-spline kernel (weights 1/6, 4/6, 1/6 at the knots). Its curvature is the
plan's (0 on straights, ``1 / rho`` on arcs) averaged over about two steps: it ramps up into
each turn over one step on either side of the tangent point, holds ``1 / rho`` within 2 % along
the steady part of the turn (no zero at every other knot as in the midpoint construction), and
lies about ``rho step^2 / 6`` inside the arc (1.2 m at 50 m and 15 degrees). Its largest
curvature, times ``rho``, is :data:`PEAK_FACTOR` (measured with scipy's derivatives on every
arrangement the planner makes; ``tests/test_arcs.py`` checks it again): planned at
``rho = PEAK_FACTOR / k_max`` (:func:`planning_radius_m`) the curve is within ``k_max``.

The ends are clamped as in :func:`uavspline.geometry.smooth.spline_from_polyline` (the reflected phantom
point, inserted as ``(2 Q0 + Q1) / 3``): the curve starts and ends exactly at the run's ends,
along the plan, with zero curvature.

Pure numpy: arrays in, arrays out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavspline.errors import InputError
from uavspline.geometry.ppoly import BSplineCurve

__all__ = ["PlannedPath", "PathBuilder", "spline_on_plan", "planning_radius_m", "STEP_DEG", "PEAK_FACTOR"]

#: Largest turn of one step of the control points along an arc (degrees): the points are
#: ``rho * step`` apart along the plan.
STEP_DEG = 15.0
#: Largest curvature of the spline on a plan of radius rho, times rho (module docstring;
#: measured with scipy at most 1.0191 for 15-degree steps, over isolated arcs of 1 to 359
#: degrees, S-bends and same-way arcs joined by straights of 0 to 80 m, arcs at the run ends).
PEAK_FACTOR = 1.03


#: A straight is along the heading when within this of it (rad).
_G1_TOLERANCE_RAD = 1e-4


def planning_radius_m(k_max_1_m: float) -> float:
    """The radius the turns are planned on so the spline stays within ``k_max_1_m`` (m)."""
    return PEAK_FACTOR / float(k_max_1_m)


@dataclass(frozen=True)
class PlannedPath:
    """A G1 path of straights and arcs.

    Attributes
    ----------
    start : ndarray (2,)
        First point (m).
    pieces : ndarray (p, 8)
        One row per piece: kind (0 straight, 1 arc), length (m), start point x, y (m), then for
        a straight its unit direction x, y and two zeros; for an arc its centre x, y, radius
        (m) and sweep (rad, counter-clockwise positive).
    node_s_m : ndarray (n,)
        Distance along the path of each drawn node's closest point (non-decreasing).
    """

    start: np.ndarray
    pieces: np.ndarray
    node_s_m: np.ndarray
    #: Every straight runs along the heading the path has there (False: a corner in the plan).
    g1: bool = True

    @property
    def length_m(self) -> float:
        return float(np.sum(self.pieces[:, 1])) if len(self.pieces) else 0.0

    @property
    def bounds_m(self) -> np.ndarray:
        """Along-path distance of each piece's start, and the total length (p + 1,)."""
        return np.concatenate([[0.0], np.cumsum(self.pieces[:, 1])])

    def at(self, s_m) -> np.ndarray:
        """Points (k, 2) of the plan at along-path distances ``s_m`` (clipped to the path)."""
        s = np.atleast_1d(np.asarray(s_m, dtype=float))
        if not len(self.pieces):
            return np.tile(np.asarray(self.start, float), (s.size, 1))
        bounds = self.bounds_m
        s = np.clip(s, 0.0, bounds[-1])
        idx = np.clip(np.searchsorted(bounds, s, side="right") - 1, 0, len(self.pieces) - 1)
        row = self.pieces[idx]
        d = s - bounds[idx]
        arc = row[:, 0] == 1.0
        out = row[:, 2:4] + d[:, None] * row[:, 4:6]  # straights
        if arc.any():
            r = row[arc]
            c = r[:, 4:6]
            a0 = np.arctan2(r[:, 3] - c[:, 1], r[:, 2] - c[:, 0])
            ang = a0 + np.sign(r[:, 7]) * d[arc] / r[:, 6]
            out[arc] = c + r[:, 6:7] * np.column_stack([np.cos(ang), np.sin(ang)])
        return out

    def sample(self, step_m: float = 5.0) -> np.ndarray:
        """Points (k, 2) along the path, every ``step_m`` or closer, ends included."""
        L = self.length_m
        k = max(1, int(math.ceil(L / step_m)))
        return self.at(np.linspace(0.0, L, k + 1))


class PathBuilder:
    """Builds a :class:`PlannedPath` from a start pose: straights to points, arcs by sweep.

    The pose (point ``p``, heading ``h``) is carried along; every piece starts where the last
    one ended, so the path is G1 wherever straights run along the current heading.
    """

    def __init__(self, point, heading_rad: float):
        self.p = np.asarray(point, dtype=float).copy()
        self.h = float(heading_rad)
        self.start = self.p.copy()
        self.rows = []
        self.s = 0.0
        #: False once a straight left the heading (the plan is then not G1)
        self.g1 = True

    def straight_to(self, point) -> None:
        """A straight to ``point`` (ahead along the heading, up to rounding)."""
        q = np.asarray(point, dtype=float)
        dx, dy = float(q[0] - self.p[0]), float(q[1] - self.p[1])
        L = math.hypot(dx, dy)
        if L <= 1e-9:
            return
        if dx * math.cos(self.h) + dy * math.sin(self.h) < L * math.cos(_G1_TOLERANCE_RAD):
            self.g1 = False  # not along the heading: a corner (or a step back) in the plan
        self.rows.append((0.0, L, float(self.p[0]), float(self.p[1]), dx / L, dy / L, 0.0, 0.0))
        self.s += L
        self.p = q.copy()

    def straight(self, length_m: float) -> None:
        if length_m > 1e-9:
            self.straight_to(self.p + length_m * np.array([math.cos(self.h), math.sin(self.h)]))

    def arc(self, sweep_rad: float, radius_m: float) -> None:
        """An arc turning by ``sweep_rad`` (left positive) on ``radius_m``."""
        if abs(sweep_rad) <= 1e-12:
            return
        sgn = 1.0 if sweep_rad > 0 else -1.0
        x, y = float(self.p[0]), float(self.p[1])
        cx, cy = x - sgn * radius_m * math.sin(self.h), y + sgn * radius_m * math.cos(self.h)
        self.rows.append((1.0, abs(sweep_rad) * radius_m, x, y, cx, cy, float(radius_m), float(sweep_rad)))
        self.s += abs(sweep_rad) * radius_m
        a1 = math.atan2(y - cy, x - cx) + sweep_rad
        self.p = np.array([cx + radius_m * math.cos(a1), cy + radius_m * math.sin(a1)])
        self.h += sweep_rad

    def dubins(self, segments, radius_m: float) -> None:
        """Dubins segments ``(kind, length)`` (:func:`uavspline.geometry.turns.dubins_shortest`)."""
        for kind, L in segments:
            if kind == "S":
                self.straight(L)
            else:
                self.arc((1.0 if kind == "L" else -1.0) * L / radius_m, radius_m)

    def build(self, node_s_m) -> PlannedPath:
        rows = np.asarray(self.rows, dtype=float).reshape(-1, 8)
        return PlannedPath(self.start, rows, np.maximum.accumulate(np.asarray(node_s_m, float)), self.g1)


def _control_sequence(plan: PlannedPath, step_rad: float, radius_m: float):
    """The uniform control sequence Q (k, 2) and the along-path distance of each point.

    Points on the plan evenly spaced in distance, about ``radius_m * step_rad`` apart, over the
    whole path but the middle of straights longer than eight steps (collinear points give zero
    curvature whatever their spacing; three steps are kept next to each turn). A uniform cubic
    B-spline of evenly spaced points of a curve is that curve smoothed by the B-spline kernel:
    its curvature is the plan's (0 or ``1 / rho``) averaged over about two steps, so it ramps up
    into each turn and never exceeds the plan's by more than the rounding of a circle's
    polygon (:data:`PEAK_FACTOR`); the curve lies about ``rho step^2 / 6`` inside an arc.
    """
    delta = radius_m * step_rad
    bounds = plan.bounds_m
    total = float(bounds[-1])
    p = len(plan.pieces)
    # the kept intervals of distance: everything but the middles of long straights
    if p:
        long_ = np.flatnonzero((plan.pieces[:, 0] == 0.0) & (plan.pieces[:, 1] > 8.0 * delta))
    else:
        long_ = np.zeros(0, dtype=np.int64)
    gap_lo = bounds[long_] + np.where(long_ > 0, 3.0 * delta, 0.0)
    gap_hi = bounds[long_ + 1] - np.where(long_ < p - 1, 3.0 * delta, 0.0)
    lo = np.concatenate([[0.0], gap_hi])
    hi = np.concatenate([gap_lo, [total]])
    ok = hi > lo + 1e-9
    lo, hi = lo[ok], hi[ok]
    if not lo.size:
        lo, hi = np.array([0.0]), np.array([total])
    n = np.maximum(1, np.round((hi - lo) / delta).astype(np.int64))
    # n + 1 points per interval, its ends included
    k = np.repeat(np.arange(n.size), n + 1)
    j = np.arange(int(np.sum(n + 1))) - np.repeat(np.concatenate([[0], np.cumsum(n + 1)[:-1]]), n + 1)
    S = lo[k] + (hi - lo)[k] * (j / n[k])
    # the ends always (a long straight at either end leaves an interval of no length there)
    S = np.concatenate([[0.0], S, [total]])
    S = S[np.concatenate([[True], np.diff(S) > 1e-9])]
    S[-1] = total
    return plan.at(S), S


def clamped_spline(Q: np.ndarray) -> BSplineCurve:
    """The uniform cubic B-spline of ``Q`` (k >= 2) clamped at its ends by the reflected phantom
    point (:func:`uavspline.geometry.smooth.spline_from_polyline`'s ends): starts at Q[0] along Q[0]->Q[1]
    and ends at Q[-1]; domain [0, 1], point j at knot j / (k - 1)."""
    K = len(Q) - 1
    c = np.empty((K + 3, 2))
    c[0] = Q[0]
    c[1] = (2.0 * Q[0] + Q[1]) / 3.0
    c[2:K + 1] = Q[1:K]
    c[K + 1] = (2.0 * Q[K] + Q[K - 1]) / 3.0
    c[K + 2] = Q[K]
    t = np.concatenate((np.zeros(3), np.arange(K + 1), np.full(3, K))) / K
    return BSplineCurve(t, c, 3, extrapolate=False)


def spline_on_plan(plan: PlannedPath, k_max_1_m: float, step_deg: float = STEP_DEG, measure: bool = True):
    """The B-spline laid on ``plan`` as a :class:`uavspline.geometry.smooth.SmoothResult`.

    ``vertex_u`` holds the curve parameter of each drawn node (from ``plan.node_s_m``, by the
    control points' places along the plan); ``max_curvature`` is the largest curvature of the
    assembled spline, sampled 16 times per knot span (``measure``; else NaN, for a caller that
    samples the curve itself).

    Raises
    ------
    InputError
        ``k_max_1_m`` not positive, or a plan with no length.
    """
    from uavspline.geometry.ppoly import CubicPieces
    from uavspline.geometry.ppoly import speed_curvature
    from uavspline.geometry.smooth import SmoothResult

    k_max = float(k_max_1_m)
    if not (math.isfinite(k_max) and k_max > 0):
        raise InputError(f"k_max_1_m must be a positive number, got {k_max_1_m}")
    arcs = plan.pieces[:, 0] == 1.0 if len(plan.pieces) else np.zeros(0, bool)
    rho = float(plan.pieces[arcs, 6].min()) if arcs.any() else PEAK_FACTOR / k_max
    Q, S = _control_sequence(plan, math.radians(step_deg), rho)
    if len(Q) < 2:
        raise InputError("the planned path has no length")
    spline = clamped_spline(Q)
    pp = CubicPieces(spline)
    K = len(Q) - 1
    kk = np.array([np.nan])
    if measure:
        frac = (np.arange(16) + 0.5) / 16
        u = ((np.arange(K)[:, None] + frac[None, :]) / K).ravel()
        _, d1, d2 = pp.derivs(u)
        kk = speed_curvature(d1, d2)[1]
    knot_u = np.arange(K + 1) / K
    vertex_u = np.interp(plan.node_s_m, S, knot_u)
    vertex_u[0], vertex_u[-1] = 0.0, 1.0
    vertex_u = np.maximum.accumulate(vertex_u)
    res = SmoothResult(curve=spline, control_points=spline.c, polygon=Q, k_max=k_max,
                       max_curvature=float(np.max(kk)) if kk.size else 0.0,
                       polyline_length_m=float(np.sum(np.hypot(*np.diff(Q, axis=0).T))),
                       vertex_u=vertex_u, method="arcs",
                       _measure_args=(K, np.arange(len(Q), dtype=float), Q))
    res.__dict__["pieces"] = pp  # cached_property: the pieces made above
    return res
