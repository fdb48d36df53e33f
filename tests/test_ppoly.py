"""CubicPieces and BSplineCurve against scipy's BSpline (the oracle): values and derivatives
everywhere; BSplineCurve to the bit."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from uavspline.geometry.ppoly import BSplineCurve, CubicPieces
from uavspline.geometry.smooth import midpoint_curve, smooth_polyline, spline_from_polyline

SETTINGS = settings(max_examples=40, deadline=None)


def _close(got, want, rel=1e-9):
    """Agreement to rounding, relative to the size of the values compared."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape
    scale = max(1.0, float(np.nanmax(np.abs(want))) if want.size else 1.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=rel * scale)


def _check(sp, u):
    pp = CubicPieces(sp)
    for nu in range(4):
        _close(pp(u, nu), sp(u, nu))
    p0, p1, p2 = pp.derivs(u)
    _close(p0, sp(u))
    _close(p1, sp(u, 1))
    _close(p2, sp(u, 2))
    return pp


@st.composite
def clamped_splines(draw):
    """Clamped cubic splines with uneven, sometimes repeated interior knots; 1 to 3 coordinates."""
    n_int = draw(st.integers(0, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    a = draw(st.floats(-5.0, 5.0))
    width = draw(st.floats(1e-3, 1e3))
    inner = np.sort(rng.uniform(a, a + width, n_int))
    if n_int >= 2 and draw(st.booleans()):
        inner[1] = inner[0]  # a double knot: C1 there, the pieces must still match
    t = np.concatenate([[a] * 4, inner, [a + width] * 4])
    dim = draw(st.integers(0, 3))
    shape = (len(t) - 4,) if dim == 0 else (len(t) - 4, dim)
    c = rng.normal(0.0, draw(st.floats(1e-2, 1e5)), shape)
    return BSpline(t, c, 3, extrapolate=False), rng


@SETTINGS
@given(clamped_splines())
def test_matches_scipy_at_knots_and_random_points(case):
    sp, rng = case
    a, b = sp.t[3], sp.t[-4]
    u = np.concatenate([np.unique(sp.t), rng.uniform(a, b, 200), [a, b]])
    _check(sp, u)


@SETTINGS
@given(st.integers(2, 60), st.integers(0, 2**32 - 1))
def test_midpoint_splines_uniform_lookup(n, seed):
    """The smoother's splines have uniform breaks: the multiplicative span lookup must agree
    with a search at every knot and on random parameters."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0, 100, (n, 2)), axis=0)
    pts = pts[np.r_[True, np.any(np.diff(pts, axis=0) != 0, axis=1)]]
    if len(pts) < 2:
        return
    sp = spline_from_polyline(pts)
    u = np.concatenate([np.unique(sp.t), rng.uniform(0, 1, 300), np.nextafter(np.unique(sp.t), 2.0)])
    u = np.clip(u, 0.0, 1.0)
    pp = _check(sp, u)
    assert pp._uniform
    ends = np.array([0.0, 1.0])
    assert np.array_equal(pp(ends), sp(ends))  # the curve ends exactly at the end points
    i = pp.span(u)
    br = pp.breaks
    assert np.all(br[i] <= u)
    assert np.all((u < br[i + 1]) | ((i == pp.n_int - 1) & (u <= br[-1])))


def test_smoothing_result_carries_its_pieces():
    res = smooth_polyline([[0, 0], [300, 0], [300, 300], [0, 320], [50, 600]], k_max=1 / 40)
    assert isinstance(res.pieces, CubicPieces)
    u = np.linspace(0, 1, 1001)
    for nu in range(3):
        _close(res.pieces(u, nu), res.spline(u, nu))


def test_known_span_and_orders():
    rng = np.random.default_rng(3)
    sp = spline_from_polyline(np.cumsum(rng.normal(0, 50, (30, 2)), axis=0))
    pp = CubicPieces(sp)
    u = np.sort(rng.uniform(0, 1, 5000))  # more than one chunk is not needed for this check
    d1, d3 = pp.derivs(u, span=pp.span(u), orders=(1, 3))
    _close(d1, sp(u, 1))
    _close(d3, sp(u, 3))
    many = rng.uniform(0, 1, 40000)  # several internal chunks
    _close(pp(many), sp(many))


@SETTINGS
@given(clamped_splines(), st.lists(st.floats(0.0, 0.999), min_size=1, max_size=9))
def test_at_fractions_is_derivs_there(case, frac):
    """The gather-free evaluation at fixed fractions of every span: the same bits as
    ``derivs`` at those parameters, and scipy's values."""
    sp, _ = case
    pp = CubicPieces(sp)
    frac = np.array(frac)
    lo, hi = pp.breaks[:-1], pp.breaks[1:]
    u = (lo[:, None] + (hi - lo)[:, None] * frac[None, :]).ravel()
    span = np.repeat(np.arange(lo.size), frac.size)
    got = pp.derivs_at_fractions(frac, orders=(0, 1, 2))
    want = pp.derivs(u, span=span, orders=(0, 1, 2))
    for g, w, nu in zip(got, want, range(3)):
        assert np.array_equal(g, w)
        _close(g, sp(u, nu))
    # a range of spans gives those spans' rows, the same bits
    a, b = pp.n_int // 3, max(pp.n_int // 3 + 1, pp.n_int - 1)
    part = pp.derivs_at_fractions(frac, orders=(0, 1, 2), spans=(a, b))
    for p_, g in zip(part, got):
        assert np.array_equal(p_, g[a * frac.size:b * frac.size])
    with pytest.raises(ValueError):
        pp.derivs_at_fractions([0.5, 1.0])


def test_outside_the_base_interval():
    t = np.r_[[0.0] * 4, 0.3, 0.5, [1.0] * 4]
    c = np.arange(6.0)
    sp = BSpline(t, c, 3, extrapolate=False)
    out = CubicPieces(sp)(np.array([-0.1, 0.0, 1.0, 1.1]))
    assert np.isnan(out[0]) and np.isnan(out[3])
    _close(out[1:3], sp(np.array([0.0, 1.0])))
    ext = BSpline(t, c, 3, extrapolate=True)
    u = np.array([-0.1, 1.1])
    _close(CubicPieces(ext)(u), ext(u))


def test_rejects_other_degrees():
    t = np.r_[[0.0] * 3, 0.5, [1.0] * 3]
    with pytest.raises(ValueError):
        CubicPieces(BSpline(t, np.arange(4.0), 2))
    with pytest.raises(ValueError):
        CubicPieces(spline_from_polyline([[0, 0], [1, 0]])).derivs(np.array([0.5]), orders=(4,))


@SETTINGS
@given(clamped_splines(), st.integers(1, 7))
def test_first_derivative_rows_is_derivs_with_the_span_given(case, per_row):
    """Coefficients gathered per row instead of per point: the same bits as ``derivs`` with
    each point's span (the row's, or the next one's on its right break), also at the curve's
    right end and outside the base interval (NaN without extrapolation)."""
    sp, rng = case
    pp = CubicPieces(sp)
    rows = 50
    span = rng.integers(0, pp.n_int, rows)
    lo, hi = pp.breaks[span], pp.breaks[span + 1]
    u = lo[:, None] + (hi - lo)[:, None] * rng.uniform(0.0, 1.0, (rows, per_row))
    pick = rng.random((rows, per_row))
    u = np.where(pick < 0.15, hi[:, None], u)            # on the row's right break
    u = np.where((pick >= 0.15) & (pick < 0.2), lo[:, None], u)  # on its left break
    u[0, 0] = pp.b
    u[-1, -1] = pp.a - 1.0  # outside
    got = pp.first_derivative_rows(u, span)
    point_span = span[:, None] + ((u >= pp.breaks[np.minimum(span + 1, pp.n_int)][:, None])
                                  & (span < pp.n_int - 1)[:, None])
    (want,) = pp.derivs(u.ravel(), span=point_span.ravel(), orders=(1,))
    want = np.asarray(want).reshape(rows * per_row, -1)
    assert len(got) == want.shape[1]
    for j, g in enumerate(got):
        assert g.shape == u.shape
        assert np.array_equal(g.ravel(), want[:, j], equal_nan=True)


def _same_bits(got, want):
    """Equal shapes and bytes: the same doubles, signed zeros and NaNs included."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape and got.dtype == want.dtype
    assert got.tobytes() == want.tobytes(), np.argwhere(~((got == want) | (np.isnan(got) & np.isnan(want))))[:5]


@st.composite
def any_splines(draw):
    """B-splines of degree 0 to 5 on random, sometimes repeated or unclamped knots, with
    coefficients of 1 to 3 coordinates (zeros among them), extrapolating or not."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    k = draw(st.integers(0, 5))
    n = k + 1 + draw(st.integers(0, 10))
    t = np.sort(rng.uniform(-3.0, 5.0, n + k + 1))
    uniform = draw(st.booleans())  # evenly spaced (the interval is then computed, not searched)
    if uniform:
        t = draw(st.floats(-1e3, 1e3)) + draw(st.floats(1e-3, 1e3)) * np.arange(n + k + 1.0)
    if draw(st.booleans()):  # clamped ends
        t[:k + 1], t[n:] = t[k], t[n]
    if not uniform and n + k > 2 and draw(st.booleans()):  # repeated interior knots (multiplicity <= k + 1)
        i = draw(st.integers(1, n + k - 1))
        t[i:i + draw(st.integers(1, k + 1))] = t[i]
        t = np.sort(t)
    if not uniform and draw(st.booleans()):
        t = np.round(t)  # many coincident knots
    dim = draw(st.integers(0, 3))
    c = rng.normal(0.0, draw(st.floats(1e-3, 1e6)), (n,) if dim == 0 else (n, dim))
    c[rng.random(c.shape) < 0.2] = 0.0
    assume(t[n] > t[k])  # scipy's own condition: a base interval of some length
    return t, c, k, draw(st.booleans()), rng


@settings(max_examples=300, deadline=None)
@given(any_splines())
def test_bspline_curve_is_scipy_to_the_bit(case):
    """The numpy de Boor evaluation the pipeline uses instead of scipy (so smoothing imports no
    scipy.interpolate) gives scipy's bits: every derivative order, at random points, on and
    just beside every knot, outside the base interval, at NaN, for 0-d and 2-d inputs."""
    t, c, k, extrapolate, rng = case
    ours, theirs = BSplineCurve(t, c, k, extrapolate=extrapolate), BSpline(t, c, k, extrapolate=extrapolate)
    span = t[-1] - t[0]
    x = np.concatenate([rng.uniform(t[0] - 0.3 * span, t[-1] + 0.3 * span, 60), t, np.nextafter(t, np.inf),
                        np.nextafter(t, -np.inf), [np.nan, -0.0, 0.0, np.inf, -np.inf]])
    got = ours.derivatives(x, range(k + 1))
    for nu in range(k + 1):
        _same_bits(got[nu], theirs(x, nu))
        _same_bits(ours(x, nu), theirs(x, nu))
        _same_bits(ours(x[:60].reshape(6, 10), nu), theirs(x[:60].reshape(6, 10), nu))
        _same_bits(ours(float(x[0]), nu), theirs(float(x[0]), nu))
        _same_bits(ours(x, nu, extrapolate=not extrapolate), theirs(x, nu, extrapolate=not extrapolate))


def test_bspline_curve_many_points_and_the_smoothers_curves():
    """Over several internal chunks, and on the curves the smoother builds (the midpoint
    spline; SmoothResult.curve and its scipy twin .spline)."""
    rng = np.random.default_rng(7)
    pts = np.cumsum(rng.normal(0, 80, (40, 2)), axis=0)
    curve = midpoint_curve(pts)
    sp = spline_from_polyline(pts)
    assert isinstance(sp, BSpline) and not curve.extrapolate
    assert np.array_equal(sp.t, curve.t) and np.array_equal(sp.c, curve.c) and sp.k == curve.k == 3
    u = np.concatenate([rng.uniform(-0.1, 1.1, 50_000), np.unique(curve.t)])
    for nu in range(4):
        _same_bits(curve(u, nu), sp(u, nu))
    res = smooth_polyline(pts, k_max=1 / 60)
    assert isinstance(res.spline, BSpline)
    assert np.array_equal(res.spline.t, res.curve.t) and np.array_equal(res.spline.c, res.curve.c)
    _same_bits(res.curve(u, 1), res.spline(u, 1))


def test_bspline_curve_rejects_what_is_no_spline():
    with pytest.raises(ValueError):
        BSplineCurve([0.0, 1.0], [1.0, 2.0], 3)  # too few knots for degree 3
    with pytest.raises(ValueError):
        BSplineCurve([0, 0, 0, 0, 0, 0, 0, 0], np.eye(4), 3)  # a base interval of no length
    curve = BSplineCurve([0, 0, 0, 0, 1, 1, 1, 1], np.eye(4), 3)
    with pytest.raises(ValueError):
        curve(0.5, 4)
    with pytest.raises(ValueError):
        curve(0.5, -1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-5, 5), max_size=30), st.booleans(), st.booleans(), st.booleans())
def test_unique_sorted_is_np_unique(values, as_float, negative_zero, nan):
    """What the knots' breaks and the pipeline's chunk bounds use instead of np.unique (which
    imports numpy.ma): the same array, dtype and bytes, zeros of both signs and NaN included."""
    from uavspline.geometry.ppoly import unique_sorted

    a = np.array(values, dtype=float if as_float else np.int64)
    if as_float and negative_zero and a.size:
        a[0] = -0.0
    if as_float and nan:
        a = np.append(a, np.nan)
    a = np.sort(a)
    _same_bits(unique_sorted(a), np.unique(a))
