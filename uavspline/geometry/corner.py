"""Geometry of one corner of the segment method: parameters, curvature profile, peak.

The curve
---------
``smooth_polyline`` builds one cubic B-spline on uniform knots whose control polygon is the
waypoint polyline with a midpoint inserted on every leg. The curve passes through every
midpoint, tangent to its leg, with zero curvature there, so each interior vertex ``V`` owns an
isolated *corner piece* between the midpoints of its two legs. That piece is two uniform
cubic spans and depends on exactly five control points::

    A (previous vertex), M1 = (A+V)/2, V, M2 = (V+C)/2, C (next vertex)

A corner is described by ``L = |VA|`` (first leg), ``r = |VC| / |VA|`` and ``alpha``, the
angle at V between the legs (``alpha = pi``: straight on; ``alpha -> 0``: reversal).

Closed form (derived for this curve, checked against scipy in the tests)
-----------------------------------------------------------------------
Put ``c = cos(alpha)``, ``s = sin(alpha)``, ``A = 1 + r**2 + 2*r*c``, ``B = 4*(1 + r*c)``.
On the first span, with local parameter ``t`` in [0, 1] (corner parameter ``u = t/2``) and
``w = t**2``::

    D1(w) = 4 - B*w + A*w**2            (= 64 |c'(t)|**2 / L**2)
    k1(t) = 16 * r * t * s / (L * D1(w)**1.5)

The second span is the first span of the reversed corner (``L -> r*L``, ``r -> 1/r``), with
``u = 1 - t/2``. Setting dk1/dt = 0 gives ``5*A*w**2 - 2*B*w - 4 = 0``, whose positive root is
``w_c = 4 / (sqrt(B**2 + 20*A) - B)``. The span's maximum is at ``t = sqrt(min(1, w_c))``
(``w_c >= 1`` means it sits on the knot at the vertex, ``u = 1/2``). For ``r >= 1`` the first
span always holds the corner's peak, so with ``r' = max(r, 1/r)`` and ``L' = L*min(r, 1)`` the
peak of any corner is the first-span peak of ``(L', r', alpha)``, the chapter's symmetry
``u_peak(r) = 1 - u_peak(1/r)``. Check values: ``r = 1`` gives
``L*k_peak = 4*cos(alpha/2)/sin(alpha/2)**2``; ``r = 2, alpha = 90 deg`` gives 3.95463.

The lookup table
----------------
The chapter stores ``u_peak(r, alpha)`` in a small table. Here the table holds
``z = w_c * (1 + r') / 2`` on a regular grid of ``(log r', alpha)``, ``r'`` in [1, 100],
``alpha`` in [1 deg, 180 deg], float32 (see :data:`TABLE_SHAPE`); then
``u_peak = min(1/2, sqrt(2*z/(1 + r'))/2)``. Tabulating the *unclamped* critical point makes
the kink at ``u = 1/2`` exact (the clamp is applied after interpolation), and dividing out
``2/(1+r)``, the cusp position of a near-reversal, makes the tabulated function nearly flat
where the peak is narrowest. Queries outside the table fall back to the exact formula.
"""
from __future__ import annotations

import numpy as np

from uavspline.errors import InputError

__all__ = [
    "corner_parameters",
    "corner_curvature",
    "peak_curvature",
    "peak_curvature_exact",
    "peak_u",
    "TABLE_SHAPE",
    "table_nbytes",
    "CORNER_ROOM_SLACK",
    "corner_geometry",
    "corner_room",
    "subdivide_for_corners",
]

#: (n_log_r, n_alpha) of the u_peak lookup table.
TABLE_SHAPE = (32, 48)
_R_MAX = 100.0
_ALPHA_MIN = np.radians(1.0)
_ALPHA_MAX = np.pi
_CHUNK = 16384  # elements per block of the table path: its temporaries stay in L2 cache


def _critical_w(r, omc):
    """Unclamped critical point w_c = t**2 of the first span (dk/dt = 0); inf where A = 0.

    ``omc = 1 - cos(alpha)``, passed instead of cos(alpha) so that near-reversals keep their
    precision.
    """
    a_ = (1.0 + r) ** 2 - 2.0 * r * omc
    b_ = 4.0 * (1.0 + r) - 4.0 * r * omc
    root = np.sqrt(np.maximum(b_ * b_ + 20.0 * a_, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        # 4/(S - B) is the rationalized positive root: no cancellation when A -> 0.
        return 4.0 / (root - b_)


def _span1_curvature(L, r, s, omc, w):
    """|k| on the first span at w = t**2 (vectorized; s = sin, omc = 1 - cos alpha).

    ``D1 = (2 - (1+r) w)**2 + 2 r (1 - cos alpha) w (2 - w)``: a sum of two non-negative
    terms, so a near-cusp (alpha -> 0) loses no precision to cancellation.
    """
    e = 2.0 - (1.0 + r) * w
    d = e * e + 2.0 * r * omc * w * (2.0 - w)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 16.0 * r * np.sqrt(w) * s / (L * d * np.sqrt(d))
    # d = 0 only at an exact reversal (s = 0), where the velocity vanishes: a cusp.
    return np.where(d > 0.0, k, np.inf)


def _canonical(L, r):
    """Map (L, r) to the form whose first span holds the peak (L', r' >= 1), and the flip."""
    flipped = r < 1.0
    rr = np.where(flipped, 1.0 / r, r)
    LL = np.where(flipped, L * r, L)
    return LL, rr, flipped


def _peak_so(L, r, s, omc):
    """Exact peak curvature and u_peak from sin and 1 - cos of alpha (no trigonometry)."""
    LL, rr, flipped = _canonical(L, r)
    w = np.minimum(1.0, _critical_w(rr, omc))
    w = np.where(np.isnan(w), 1.0, w)
    k = _span1_curvature(LL, rr, s, omc, w)
    # sin = 0 is straight on (omc = 2, k = 0) or an exact reversal (omc = 0): a cusp, whose
    # rounding could otherwise land on either side of D = 0.
    k = np.where((s == 0.0) & (omc < 1.0), np.inf, k)
    u = 0.5 * np.sqrt(w)
    return k, np.where(flipped, 1.0 - u, u)


def _sin_omc(alpha):
    """sin(alpha) and 1 - cos(alpha), both without cancellation at 0 and at pi."""
    h = 0.5 * alpha
    sh = np.sin(h)
    return 2.0 * sh * np.sin(0.5 * np.pi - h), 2.0 * sh * sh


def _validate(L, r, alpha):
    L = np.asarray(L, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    alpha = np.asarray(alpha, dtype=np.float64)
    try:
        L, r, alpha = np.broadcast_arrays(L, r, alpha)
    except ValueError as exc:
        raise InputError(f"L, r and alpha must broadcast together: shapes {L.shape}, {r.shape}, "
                         f"{alpha.shape}") from exc
    for name, v, ok in (("L", L, np.isfinite(L) & (L > 0)),
                        ("r", r, np.isfinite(r) & (r > 0)),
                        ("alpha", alpha, np.isfinite(alpha) & (alpha >= 0) & (alpha <= np.pi))):
        if not ok.all():
            idx = np.unravel_index(np.argmin(ok), ok.shape)
            idx = idx[0] if len(idx) == 1 else idx
            limit = "in [0, pi]" if name == "alpha" else "finite and > 0"
            raise InputError(f"{name}[{idx}] = {v[idx if v.ndim else ()]!r}: must be {limit}")
    return L, r, alpha


def peak_curvature_exact(L, r, alpha):
    """Exact peak curvature of corner pieces and where it sits.

    Parameters
    ----------
    L : array_like
        Length of the first leg (m), > 0.
    r : array_like
        Second leg / first leg, > 0.
    alpha : array_like
        Angle between the legs at the vertex (rad), in [0, pi]; pi is straight on.

    Returns
    -------
    k_peak : ndarray
        Peak curvature (1/m); ``inf`` for an exact reversal (alpha = 0).
    u_peak : ndarray
        Corner parameter of the peak, in [0, 1] (0.5 is the knot at the vertex).

    Examples
    --------
    >>> k, u = peak_curvature_exact(1.0, 1.0, np.pi / 2)
    >>> round(float(k), 5), float(u)
    (5.65685, 0.5)
    """
    L, r, alpha = _validate(L, r, alpha)
    return _peak_so(L, r, *_sin_omc(alpha))


def peak_u(r, alpha):
    """u_peak(r, alpha) of a corner piece (exact), in [0, 1]."""
    _, u = peak_curvature_exact(np.ones_like(np.asarray(r, dtype=float)), r, alpha)
    return u


def corner_curvature(L, r, alpha, u):
    """Curvature |k(u)| along a corner piece, u in [0, 1] (closed form, vectorized).

    Examples
    --------
    >>> float(corner_curvature(1.0, 1.0, np.pi / 2, 0.5))  # doctest: +ELLIPSIS
    5.656854...
    """
    L, r, alpha = _validate(L, r, alpha)
    u = np.asarray(u, dtype=np.float64)
    s, omc = _sin_omc(alpha)
    first = u <= 0.5
    t = np.where(first, 2.0 * u, 2.0 * (1.0 - u))
    k1 = _span1_curvature(L, r, s, omc, t * t)
    k2 = _span1_curvature(L * r, 1.0 / r, s, omc, t * t)
    return np.where(first, k1, k2)


# ---------------------------------------------------------------------------------------------
# The lookup table
def _build_table():
    n_r, n_a = TABLE_SHAPE
    log_r = np.linspace(0.0, np.log(_R_MAX), n_r)
    alpha = np.linspace(_ALPHA_MIN, _ALPHA_MAX, n_a)
    rr = np.exp(log_r)[:, None]
    w = _critical_w(rr, _sin_omc(alpha)[1][None, :])
    # Where w_c is far past the knot the clamp decides; 2 keeps the cells smooth near w = 1.
    z = np.minimum(np.nan_to_num(w, nan=2.0, posinf=2.0) * (1.0 + rr) / 2.0, 2.0)
    return np.ascontiguousarray(z, dtype=np.float32)


_TABLE = _build_table()
_TABLE_FLAT = _TABLE.ravel()
_INV_DLOGR = np.float32((TABLE_SHAPE[0] - 1) / np.log(_R_MAX))
_INV_DALPHA = np.float32((TABLE_SHAPE[1] - 1) / (_ALPHA_MAX - _ALPHA_MIN))


def table_nbytes() -> int:
    """Size of the u_peak lookup table in bytes."""
    return int(_TABLE.nbytes)


def _table_block(L, r, alpha, out):
    """Peak curvature of one block by the table, float32 inside; all inputs in the table range."""
    n_a = TABLE_SHAPE[1]
    r = r.astype(np.float32)
    a = alpha.astype(np.float32)
    inv = np.float32(1.0) / r
    rr = np.maximum(r, inv)
    LL = L.astype(np.float32) * np.minimum(r, np.float32(1.0))
    fi = np.log(rr) * _INV_DLOGR
    i = np.minimum(fi.astype(np.int32), TABLE_SHAPE[0] - 2)
    fi -= i
    fj = (a - np.float32(_ALPHA_MIN)) * _INV_DALPHA
    j = np.minimum(fj.astype(np.int32), n_a - 2)
    fj -= j
    idx = i * n_a + j
    z00 = _TABLE_FLAT[idx]
    z01 = _TABLE_FLAT[idx + 1]
    z10 = _TABLE_FLAT[idx + n_a]
    z11 = _TABLE_FLAT[idx + (n_a + 1)]
    z0 = z00 + fj * (z01 - z00)
    z = z0 + fi * (z10 + fj * (z11 - z10) - z0)
    one_r = np.float32(1.0) + rr
    w = np.minimum(np.float32(1.0), (z + z) / one_r)
    # Half-angle sines from float64 arguments: alpha/2 and pi/2 - alpha/2 are both exact enough
    # in float32, so sin(alpha) and 1 - cos(alpha) keep full precision at 0 and at pi.
    h = 0.5 * alpha
    sh = np.sin(h.astype(np.float32))
    ch = np.sin((0.5 * np.pi - h).astype(np.float32))
    e = np.float32(2.0) - one_r * w
    d = e * e + np.float32(4.0) * rr * sh * sh * w * (np.float32(2.0) - w)
    out[:] = np.float32(32.0) * rr * np.sqrt(w) * sh * ch / (LL * d * np.sqrt(d))
    return out


def peak_curvature(L, r, alpha, method: str = "table"):
    """Peak curvature (1/m) of corner pieces of the smoothing curve, vectorized.

    Parameters
    ----------
    L : array_like
        First leg length (m), > 0.
    r : array_like
        Second leg / first leg, > 0.
    alpha : array_like
        Angle between the legs at the vertex (rad), in [0, pi]; pi = straight on.
    method : {"table", "exact"}
        ``"table"``: the u_peak lookup table (relative error <= 1e-3 for r in [0.01, 100],
        alpha in [1 deg, 180 deg]; exact outside that range). ``"exact"``: the closed form.

    Returns
    -------
    ndarray
        Peak curvature, broadcast shape of the inputs; ``inf`` for alpha = 0.

    Examples
    --------
    >>> import numpy as np
    >>> round(float(peak_curvature(10.0, 1.0, np.pi / 2)), 4)
    0.5657
    >>> peak_curvature([1.0, 2.0], 2.0, np.pi / 2, method="exact").round(5)
    array([3.95463, 1.97731])
    """
    if method not in ("table", "exact"):
        raise InputError(f"method must be 'table' or 'exact', got {method!r}")
    L, r, alpha = _validate(L, r, alpha)
    if method == "exact":
        return _peak_so(L, r, *_sin_omc(alpha))[0]
    shape = L.shape
    Lf, rf, af = L.ravel(), r.ravel(), alpha.ravel()
    out = np.empty(Lf.size, dtype=np.float64)
    buf = np.empty(min(_CHUNK, Lf.size), dtype=np.float32)
    in_table = (rf >= 1.0 / _R_MAX) & (rf <= _R_MAX) & (af >= _ALPHA_MIN)
    all_in = bool(in_table.all())
    for start in range(0, Lf.size, _CHUNK):
        sl = slice(start, start + _CHUNK)
        n = min(_CHUNK, Lf.size - start)
        out[sl] = _table_block(Lf[sl], rf[sl], af[sl], buf[:n])
    if not all_in:
        miss = ~in_table
        out[miss] = _peak_so(Lf[miss], rf[miss], *_sin_omc(af[miss]))[0]
    return out.reshape(shape)


# ---------------------------------------------------------------------------------------------
def corner_parameters(points):
    """Corner parameters (L, r, alpha) of every interior vertex of a polyline, at once.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Polyline vertices (m); consecutive vertices must differ.

    Returns
    -------
    L, r, alpha : ndarray, shape (n-2,)
        First-leg length (m), leg ratio, angle between the legs at the vertex (rad).

    Examples
    --------
    >>> L, r, a = corner_parameters([[0, 0], [10, 0], [10, 20]])
    >>> float(L[0]), float(r[0]), round(float(np.degrees(a[0])), 6)
    (10.0, 2.0, 90.0)
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"points must have shape (n, 2), got {p.shape}")
    L, r, s, omc = _corner_so(p)
    return L, r, np.arctan2(s, 1.0 - omc)


def _corner_so(p):
    """L, r, sin alpha, 1 - cos alpha of every interior vertex; no validation.

    ``1 - cos alpha = |a_hat - b_hat|**2 / 2`` from the unit leg vectors, so a near-reversal
    keeps its precision (1 - dot product would cancel).
    """
    d = np.diff(p, axis=0)
    leg = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = d / leg[:, None]
        a = -u[:-1]  # unit vector vertex -> previous
        b = u[1:]    # unit vector vertex -> next
        s = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        dx = a[:, 0] - b[:, 0]
        dy = a[:, 1] - b[:, 1]
        omc = 0.5 * (dx * dx + dy * dy)
        r = leg[1:] / leg[:-1]
    return leg[:-1], r, s, omc


#: Room given to each corner, relative to the leg length at which its peak equals the bound.
CORNER_ROOM_SLACK = 1.05


def corner_geometry(points: np.ndarray):
    """Each interior vertex's legs and angle: ``(la, lb, alpha, ok)``, all (n - 2,).

    ``la`` / ``lb`` are the lengths of the legs before / after the vertex, ``alpha`` the angle
    between them (pi: straight on; pi where a leg has length 0), ``ok`` where both legs have a
    length.
    """
    P = np.asarray(points, dtype=float)
    a = P[:-2] - P[1:-1]
    b = P[2:] - P[1:-1]
    la = np.hypot(a[:, 0], a[:, 1])
    lb = np.hypot(b[:, 0], b[:, 1])
    ok = (la > 0) & (lb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cosang = np.where(ok, (a * b).sum(axis=1) / np.where(ok, la * lb, 1.0), -1.0)
    return la, lb, np.arccos(np.clip(cosang, -1.0, 1.0)), ok


def corner_room(points: np.ndarray, k_max: float, slack: float = CORNER_ROOM_SLACK) -> np.ndarray:
    """For each vertex, the leg length L* at which its corner piece peaks at ``k_max``.

    For the interior corner of the midpoint-inserted uniform cubic B-spline with equal legs
    (r = 1), L·k_peak = 4·cos(α/2)/sin²(α/2), α the angle between the legs (π: straight on).
    Ends and straight or degenerate vertices need no room (0).
    """
    P = np.asarray(points, dtype=float)
    n = len(P)
    room = np.zeros(n)
    if n < 3:
        return room
    _, _, alpha, ok = corner_geometry(P)
    half = 0.5 * alpha
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(np.sin(half) > 1e-9, 4.0 * np.cos(half) / np.sin(half) ** 2, np.inf)
    # a vertex within rounding of straight (arccos loses half the digits near pi) needs no room:
    # a point micrometres from it would only make a degenerate leg
    room[1:-1] = np.where(ok & (alpha < np.pi - 1e-6), slack * g / k_max, 0.0)
    return room


def subdivide_for_corners(points, k_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert points on long legs so each corner turns at about the bound, near its vertex.

    The midpoint construction rounds a corner over half of each adjacent leg: on long legs the
    curve would be far gentler than the aircraft can fly and far from the legs. A point on the
    leg at distance L* (:func:`corner_room`) from each vertex leaves the shape of the polygon
    unchanged (it is collinear) but confines every corner to L* of its vertex, where its peak
    is about ``k_max``. A leg too short to hold both its corners' L* is left alone; the
    bounding loop of the smoother then widens those corners.

    Returns
    -------
    points : ndarray (m, 2)
        The subdivided polyline.
    index : ndarray (n,)
        Position of each input point in it.
    """
    P = np.asarray(points, dtype=float)
    n = len(P)
    if n < 3:
        return P.copy(), np.arange(n)
    room = corner_room(P, k_max)
    d = P[1:] - P[:-1]
    ell = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(ell[:, None] > 0, d / np.where(ell > 0, ell, 1.0)[:, None], 0.0)
    da, db = room[:-1], room[1:]
    fits = np.isfinite(da) & np.isfinite(db) & (da + db < ell * (1.0 - 1e-6))
    use_a = fits & (da > 0)
    use_b = fits & (db > 0)
    A = P[:-1] + np.where(np.isfinite(da), da, 0.0)[:, None] * u
    B = P[1:] - np.where(np.isfinite(db), db, 0.0)[:, None] * u
    stack = np.stack([P[:-1], A, B], axis=1)  # (n-1, 3, 2)
    mask = np.stack([np.ones(n - 1, bool), use_a, use_b], axis=1)
    out = np.concatenate([stack[mask], P[-1:]])
    counts = mask.sum(axis=1)
    index = np.concatenate([[0], np.cumsum(counts)])
    return out, index
