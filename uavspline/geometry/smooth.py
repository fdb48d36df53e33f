"""``smooth_polyline``: one curvature-bounded, C2 cubic B-spline through a whole polyline.

Pipeline: validate once here → merge repeated points → bound the corners
(:mod:`uavspline.geometry.bound`) → insert midpoints → one clamped cubic B-spline
(:class:`uavspline.geometry.ppoly.BSplineCurve`; ``SmoothResult.spline`` is it as a
``scipy.interpolate.BSpline``, made on first use).

The spline
----------
For the bounded polyline ``V0 .. V(m-1)`` the control points are::

    V0, (2 V0 + M01) / 3, M01, V1, M12, V2, ..., M(m-2)(m-1), (2 V(m-1) + M) / 3, V(m-1)

with ``M`` the leg midpoints, on the clamped knot vector ``[0]*4, 1, 2, ..., 2m-3, [2m-2]*4``
scaled to [0, 1]. It is exactly the uniform B-spline of ``[V0, M01, V1, ...]`` (every corner
piece as in :mod:`uavspline.geometry.corner`) with the ends clamped by knot insertion at a phantom
point ``2 V0 - M01``: the end spans are straight, the curve starts at ``V0`` and ends at
``V(m-1)`` exactly, tangent to the first and last legs. Vertex ``Vj`` owns knot ``2j``; the
curve passes through ``M j(j+1)`` at knot ``2j + 1`` with zero curvature.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavspline.geometry.bound import bound_polyline
from uavspline.errors import InputError
from uavspline.geometry.ppoly import BSplineCurve, CubicPieces, norm2

__all__ = ["SmoothResult", "smooth_polyline", "spline_from_polyline", "midpoint_curve", "curvature"]

_METHODS = ("auto", "single", "double")
_DUP_REL = 1e-9  # points closer than this fraction of the polyline's extent are one point


@dataclass(frozen=True)
class SmoothResult:
    """Result of :func:`smooth_polyline`.

    Attributes
    ----------
    curve : uavspline.geometry.ppoly.BSplineCurve
        Degree 3, clamped, parameter u in [0, 1], coefficients of shape (m, 2) in metres.
    spline : scipy.interpolate.BSpline
        ``curve`` as a scipy BSpline (made on first access: the library itself evaluates
        ``curve``, which gives the same bits without importing scipy.interpolate).
    control_points : ndarray, shape (m, 2)
        The spline's coefficients (m).
    polygon : ndarray, shape (p, 2)
        The bounded waypoint polygon before midpoint insertion (m).
    k_max : float
        The bound asked for (1/m).
    max_curvature : float
        Largest curvature of ``spline`` (1/m): the exact peak of every corner piece.
    deviation_max_m, deviation_mean_m : float
        Distance from the curve to the input polyline, max and mean over the curve's length
        (measured on first access: the pipeline measures its own deviations).
    length_m, polyline_length_m : float
        Length of the curve (measured on first access) and of the input polyline.
    vertex_u : ndarray, shape (n,)
        For each input point, the curve parameter of the knot standing for it (0 and 1 at the
        ends; a vertex replaced by a double-peak pair maps to the knot between the pair).
    method : str
        The method asked for.
    n_single, n_double, n_deleted : int
        Corner fixes applied by the bounding loop.
    pieces : uavspline.geometry.ppoly.CubicPieces
        ``curve`` in piecewise-polynomial form, for fast evaluation.
    """

    curve: BSplineCurve
    control_points: np.ndarray
    polygon: np.ndarray
    k_max: float
    max_curvature: float
    polyline_length_m: float
    vertex_u: np.ndarray
    method: str
    n_single: int = 0
    n_double: int = 0
    n_deleted: int = 0
    #: (n_span, bounded origin, merged input points): what the lazy measures need
    _measure_args: Any = field(default=None, repr=False, compare=False)

    @functools.cached_property
    def _deviation_max_mean(self) -> tuple:
        n_span, origin, merged = self._measure_args
        return _deviation(self._pieces(), n_span, origin, merged)

    @property
    def deviation_max_m(self) -> float:
        return self._deviation_max_mean[0]

    @property
    def deviation_mean_m(self) -> float:
        return self._deviation_max_mean[1]

    @functools.cached_property
    def length_m(self) -> float:
        return _length(self._pieces(), self._measure_args[0])

    @functools.cached_property
    def spline(self):
        """``curve`` as a ``scipy.interpolate.BSpline`` (imports scipy.interpolate)."""
        return self.curve.to_scipy()

    @functools.cached_property
    def pieces(self) -> CubicPieces:
        """``curve`` in piecewise-polynomial form (built on first access)."""
        return CubicPieces(self.curve)

    def _pieces(self) -> CubicPieces:
        return self.pieces

    @property
    def max_curvature_1_m(self) -> float:
        return self.max_curvature

    @property
    def k_max_1_m(self) -> float:
        return self.k_max


def _validate_points(points):
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"points must be an (n, 2) array of numbers: {exc}") from exc
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"points must have shape (n, 2), got {p.shape}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"points[{i}] = {p[i].tolist()} is not finite")
    return p


def _merge_repeats(p):
    """Merge runs of (nearly) repeated consecutive points; returns points and source index.

    The first and last points are kept exactly; an interior run becomes its mean, which is
    symmetric under reversal and inside the convex hull.
    """
    extent = float(np.max(np.abs(p - p[0]))) if len(p) else 0.0
    step = np.hypot(*np.diff(p, axis=0).T)
    same = step <= _DUP_REL * extent  # point i+1 repeats point i
    group = np.concatenate(([0], np.cumsum(~same)))
    n_groups = int(group[-1]) + 1
    if n_groups < 2:
        raise InputError(f"points must hold at least 2 distinct points, got {len(p)} point(s) "
                         f"that all coincide within {_DUP_REL * max(extent, 0.0):.3g} m")
    counts = np.bincount(group, minlength=n_groups).astype(np.float64)
    out = np.empty((n_groups, 2))
    out[:, 0] = np.bincount(group, weights=p[:, 0], minlength=n_groups) / counts
    out[:, 1] = np.bincount(group, weights=p[:, 1], minlength=n_groups) / counts
    out[0] = p[0]
    out[-1] = p[-1]
    return out, group


def spline_from_polyline(polygon):
    """:func:`midpoint_curve` of ``polygon`` as a ``scipy.interpolate.BSpline``.

    Examples
    --------
    >>> s = spline_from_polyline([[0, 0], [10, 0], [10, 10]])
    >>> s(0.0).tolist(), s(1.0).tolist()
    ([0.0, 0.0], [10.0, 10.0])
    """
    return midpoint_curve(polygon).to_scipy()


def midpoint_curve(polygon) -> BSplineCurve:
    """The clamped midpoint cubic B-spline of a polygon (no bounding), domain [0, 1], as the
    numpy :class:`uavspline.geometry.ppoly.BSplineCurve` (what the library evaluates).

    Parameters
    ----------
    polygon : array_like, shape (m, 2), m >= 2
        Vertices; consecutive vertices distinct.

    Returns
    -------
    uavspline.geometry.ppoly.BSplineCurve
    """
    v = np.asarray(polygon, dtype=np.float64)
    m = len(v)
    mids = 0.5 * (v[:-1] + v[1:])
    c = np.empty((2 * m + 1, 2))
    c[2:-2:2] = mids
    c[3:-2:2] = v[1:-1]
    c[0] = v[0]
    c[-1] = v[-1]
    c[1] = (2.0 * v[0] + mids[0]) / 3.0
    c[-2] = (2.0 * v[-1] + mids[-1]) / 3.0
    n_span = 2 * m - 2
    t = np.concatenate((np.zeros(3), np.arange(n_span + 1), np.full(3, n_span))) / n_span
    return BSplineCurve(t, c, 3, extrapolate=False)


def curvature(spline, u):
    """Signed curvature (1/m) of a planar spline at parameters ``u`` (scipy derivatives)."""
    d1 = spline(u, 1)
    d2 = spline(u, 2)
    cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    speed = np.hypot(d1[..., 0], d1[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        return cross / speed**3


# Gauss-Legendre nodes on [0, 1] for the arc length of each span.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def _length(spline, n_span):
    """Arc length: Gauss-Legendre on every span (``spline``: BSpline or CubicPieces)."""
    edges = np.linspace(0.0, 1.0, n_span + 1)
    h = np.diff(edges)
    u = (edges[:-1, None] + h[:, None] * _GL_X[None, :]).ravel()
    if isinstance(spline, CubicPieces) and spline.n_int == n_span:
        (d1,) = spline.derivs(u, span=np.repeat(np.arange(n_span), _GL_X.size), orders=(1,))
    else:
        d1 = spline(u, 1)
    speed = norm2(d1[:, 0], d1[:, 1]).reshape(n_span, -1)
    return float(np.sum(speed @ _GL_W * h))


def _point_segment_distance2(qx, qy, ax, ay, bx, by):
    """Squared distance from points q to segments ab, component-wise (broadcasting)."""
    abx = bx - ax
    aby = by - ay
    aqx = qx - ax
    aqy = qy - ay
    den = abx * abx + aby * aby
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip((aqx * abx + aqy * aby) / den, 0.0, 1.0)
    t = np.where(den > 0, t, 0.0)
    ex = aqx - t * abx
    ey = aqy - t * aby
    ex *= ex
    ey *= ey
    ex += ey
    return ex


def _deviation(pieces, n_span, origin, raw):
    """Distance of the curve to the input legs near the corner each curve point belongs to.

    A curve point on the piece of bounded vertex j is compared with the input legs between
    the input vertices that j's neighbours stand for, so the measure
    is local (a far-away leg crossing the curve does not hide a deviation) and linear-time.
    Each knot span is sampled at a few points; the spans around the sampled maximum are then
    sampled densely. The mean is weighted by arc length. ``pieces``: the spline's
    :class:`uavspline.geometry.ppoly.CubicPieces`.
    """
    n_leg = len(raw) - 1
    span = np.arange(n_span)
    # span s lies between knots s and s+1; vertex j owns knots 2j-1 .. 2j+1
    j = np.clip((span + 1) // 2, 0, len(origin) - 1)
    jl = np.maximum(j - 1, 0)
    jr = np.minimum(j + 1, len(origin) - 1)
    # legs (indexed by their first vertex) from the input vertex j's left neighbour stands
    # for to the one its right neighbour stands for
    lo_all = np.clip(np.floor(origin[jl]).astype(np.intp), 0, n_leg - 1)
    hi_all = np.clip(np.ceil(origin[jr]).astype(np.intp) - 1, lo_all, n_leg - 1)
    rx, ry = np.ascontiguousarray(raw[:, 0]), np.ascontiguousarray(raw[:, 1])

    def dist(spans, frac, speed=False):
        u = (spans[:, None] + frac[None, :]) / n_span
        # span s of the pieces is knot span s: [s, s + 1] / n_span
        ev = pieces.derivs(u.ravel(), span=np.repeat(spans, len(frac)), orders=(0, 1) if speed else (0,))
        shape = (len(spans), len(frac))
        qx, qy = ev[0][:, 0].reshape(shape), ev[0][:, 1].reshape(shape)
        lo, hi = lo_all[spans], hi_all[spans]
        best = None  # squared distances (the square root of the minimum at the end)
        act = np.arange(len(spans))
        # Windows are a few legs wide except where vertices were cut out: walk the wider
        # ones only, so the cost follows the total window size, not the widest window.
        for off in range(65):
            if off:
                act = act[lo[act] + off <= hi[act]]
            if not act.size:
                break
            seg = (lo[act] + off)[:, None]
            if best is None:  # every window holds its first leg
                best = _point_segment_distance2(qx, qy, rx[seg], ry[seg], rx[seg + 1], ry[seg + 1])
                continue
            d = _point_segment_distance2(qx[act], qy[act], rx[seg], ry[seg], rx[seg + 1], ry[seg + 1])
            best[act] = np.minimum(best[act], d)
        return np.sqrt(best), (norm2(ev[1][:, 0], ev[1][:, 1]) if speed else None)

    frac = (np.arange(4) + 0.5) / 4
    d, w = dist(span, frac, speed=True)
    d = d.ravel()
    mean = float(np.sum(d * w) / np.sum(w)) if np.sum(w) > 0 else 0.0
    worst = np.argsort(d.reshape(n_span, -1).max(axis=1))[-4:] if n_span > 4 else span
    near = np.unique(np.clip(np.concatenate([worst - 1, worst, worst + 1]), 0, n_span - 1))
    fine, _ = dist(near, np.linspace(0.0, 1.0, 201))
    return float(max(d.max(), fine.max())), mean


def smooth_polyline(points, k_max, method="auto"):
    """Smooth a polyline into one C2 cubic B-spline whose curvature never exceeds ``k_max``.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Polyline vertices in metres (n >= 2 distinct points; repeated and collinear points
        are fine).
    k_max : float
        Curvature bound (1/m), finite and > 0; the turn radius is ``1 / k_max``.
    method : {"auto", "single", "double"}
        Bounding solution: single-peak, double-peak (single-peak where no double-peak
        solution exists), or auto: double-peak where it exists, else single-peak.

    Returns
    -------
    SmoothResult

    Raises
    ------
    InputError
        Wrong shape, non-finite values (naming the index), fewer than 2 distinct points,
        ``k_max`` not finite and > 0, unknown method.

    Examples
    --------
    >>> res = smooth_polyline([[0, 0], [100, 0], [100, 100]], k_max=1 / 20)
    >>> res.max_curvature <= 1 / 20 * (1 + 1e-9)
    True
    >>> res.spline(0.0).tolist(), res.spline(1.0).tolist()
    ([0.0, 0.0], [100.0, 100.0])
    """
    if method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    try:
        k_max = float(k_max)
    except (TypeError, ValueError) as exc:
        raise InputError(f"k_max must be a number, got {k_max!r}") from exc
    if not np.isfinite(k_max) or k_max <= 0:
        raise InputError(f"k_max = {k_max!r} 1/m: must be finite and > 0")
    raw = _validate_points(points)
    if len(raw) < 2:
        raise InputError(f"points must hold at least 2 distinct points, got {len(raw)}")
    merged, group = _merge_repeats(raw)
    # Work relative to the first point: corner geometry is made of differences, and a small
    # corner far from the origin would lose digits to its absolute coordinates.
    origin_xy = 0.5 * (merged[0] + merged[-1])  # symmetric, so a reversed input rounds alike
    bounded = bound_polyline(merged - origin_xy, k_max, method=method)
    poly = bounded.points + origin_xy
    b_origin = bounded.origin
    if len(poly) < 2:
        # a polyline that ends where it starts, every reversal far tighter than the turn, is
        # bounded down to that one point: the curve is that point (its length 0, which a run's
        # path reports as a collapsed run, kept as drawn)
        poly = np.array([raw[0], raw[-1]], dtype=np.float64)
        b_origin = np.array([0.0, len(merged) - 1.0])
    poly[0] = raw[0]
    poly[-1] = raw[-1]
    curve = midpoint_curve(poly)
    n_span = 2 * len(poly) - 2
    vertex_knot = np.arange(len(poly), dtype=np.float64) * 2.0 / n_span
    # Input vertex i -> merged vertex group[i] -> bounded vertex standing for it.
    vertex_u = np.interp(group.astype(np.float64), b_origin, vertex_knot)
    vertex_u[0], vertex_u[-1] = 0.0, 1.0
    # Deviation (measured on first access) is against the merged polyline: the legs as the
    # user drew them.
    kmax_found = float(bounded.corner_k.max()) if bounded.corner_k.size else 0.0
    return SmoothResult(
        curve=curve,
        control_points=curve.c,
        polygon=poly,
        k_max=k_max,
        max_curvature=kmax_found,
        polyline_length_m=float(np.sum(np.hypot(*np.diff(raw, axis=0).T))),
        vertex_u=vertex_u,
        method=method,
        n_single=bounded.n_single,
        n_double=bounded.n_double,
        n_deleted=bounded.n_deleted,
        _measure_args=(n_span, b_origin, merged),
    )
