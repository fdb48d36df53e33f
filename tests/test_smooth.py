import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st
from scipy.spatial import ConvexHull, QhullError

from oracle import curvature_scipy, max_curvature_scipy
from uavspline import InputError, smooth_polyline

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def make_polyline(n, kind, seed, scale):
    """A test polyline of ``n`` points: ``kind`` in walk, repeat, collinear, zigzag."""
    rng = np.random.default_rng(seed)
    if kind == "walk":
        legs = rng.uniform(0, 1, n - 1) * scale
        ang = np.cumsum(rng.uniform(-np.pi, np.pi, n - 1))
    elif kind == "zigzag":
        legs = np.full(n - 1, scale)
        ang = np.where(np.arange(n - 1) % 2 == 0, 0.0, rng.uniform(-np.pi, np.pi))
        ang = np.cumsum(ang)
    elif kind == "collinear":
        legs = rng.uniform(-1, 1, n - 1) * scale
        ang = np.zeros(n - 1)
    else:
        legs = rng.choice([0.0, scale], n - 1)
        ang = np.cumsum(rng.uniform(-np.pi, np.pi, n - 1))
    d = np.stack([legs * np.cos(ang), legs * np.sin(ang)], axis=1)
    # Offsets up to 10x the polyline's size (local ENU frames are centred near the mission):
    # a mm-sized feature 10 km from the origin is below float64's resolution of it.
    p = np.concatenate([[[0.0, 0.0]], np.cumsum(d, axis=0)])
    p += rng.uniform(-10, 10, 2) * max(scale, 1e-3) * np.sqrt(n)
    # ensure at least two distinct points
    if np.allclose(p, p[0], rtol=0, atol=1e-6 * max(1.0, scale)):
        p[-1] = p[0] + [max(scale, 1.0), 0.0]
    return p


@st.composite
def polylines(draw, max_points=300):
    n = draw(st.integers(2, max_points))
    kind = draw(st.sampled_from(["walk", "repeat", "collinear", "zigzag"]))
    seed = draw(st.integers(0, 2**32 - 1))
    scale = draw(st.sampled_from([0.0, 1e-3, 1.0, 50.0, 500.0, 1e5]))
    return make_polyline(n, kind, seed, scale)


k_maxes = st.floats(1e-4, 1.0)


def _derivative_size(sp, der):
    """max |der-th derivative| on a grid, the knots and the span midpoints.

    Up to der = 3 that is the true maximum or close to it: the second derivative of a cubic
    is piecewise linear (largest on a knot), the third piecewise constant. A grid alone can
    land only on zeros (a zigzag's straight legs and leg midpoints) and see none of it.
    """
    knots = np.unique(sp.t)
    u = np.concatenate([np.linspace(0, 1, 50), knots, 0.5 * (knots[1:] + knots[:-1])])
    return float(np.max(np.abs(sp(u, der))))


def c2_tolerance(sp, der, du):
    """Largest jump of ``sp``'s ``der``-th derivative between ``u - du/2`` and ``u + du/2``
    around a knot ``u`` (one ulp either side) that an exactly C2 spline can show in float64.

    * 1e-6 of the derivative's size: the relative check.
    * the next derivative's size times ``du``: the exact change over the two ulps.
    * float64's resolution of the coefficients: each is known to |c|max * eps / 2 (about
      7e-10 m at 6.5e6 m). The der-th derivative is 2**der of them (der-th differences)
      times 3!/(3-der)! / h**der, with h the smallest knot spacing, so each side carries up
      to 2**der * 3!/(3-der)! * |c|max * eps / h**der; the jump takes two sides and de
      Boor's own roundings: 8x (measured on random polylines: at most 2.4x). An absolute
      1e-6 (as before) is far below this for coordinates of 6.5e6 m on a zigzag.

    A knot of multiplicity 2 (C1 only) jumps by the derivative's own size, far above all.
    """
    h = float(np.min(np.diff(np.unique(sp.t))))
    fact = math.factorial(3) / math.factorial(3 - der)
    c_max = float(np.max(np.abs(sp.c)))
    return (1e-6 * _derivative_size(sp, der) + _derivative_size(sp, der + 1) * du
            + 8.0 * 2**der * fact * c_max * np.finfo(float).eps / h**der)


def _check_result(p, k_max, res):
    sp = res.spline
    assert sp.k == 3
    assert np.all(np.isfinite(sp.c))
    scale = max(1.0, float(np.max(np.abs(p))))
    # ends
    np.testing.assert_allclose(sp(0.0), p[0], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(sp(1.0), p[-1], rtol=0, atol=1e-9 * scale)
    # tangent to the first and last legs of the bounded polygon (the input's own legs unless
    # the bound had to move the second or second-to-last vertex)
    poly = res.polygon
    for u, leg in ((0.0, poly[1] - poly[0]), (1.0, poly[-1] - poly[-2])):
        d = sp(u, 1)
        cross = d[0] * leg[1] - d[1] * leg[0]
        assert abs(cross) <= 1e-7 * np.hypot(*d) * np.hypot(*leg)
        assert d @ leg > 0
    # curvature bound, measured independently
    kmax = max_curvature_scipy(sp, per_span=48)
    assert kmax <= k_max * (1 + 1e-6), (kmax, k_max)
    assert res.max_curvature <= k_max * (1 + 1e-6)
    # Turning between dense samples never exceeds k_max times the distance between them:
    # a second, derivative-free oracle, which also catches a cusp (a reversal traced back
    # along a line has zero curvature everywhere but turns by pi at one point).
    u = np.linspace(0, 1, 48 * len(sp.c) + 1)
    d1 = sp(u, 1)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    ok = speed > 1e-6 * np.median(speed)  # the tangent of a near-stationary point is noise
    q = sp(u[ok])
    th = np.unwrap(np.arctan2(d1[ok, 1], d1[ok, 0]))
    chord = np.hypot(*np.diff(q - q[0], axis=0).T)
    assert np.all(np.abs(np.diff(th)) <= k_max * chord * (1 + 1e-3) + 1e-7)
    # C2 at interior knots: a cubic B-spline with simple knots is C2 exactly, so a jump
    # across a knot is float64 rounding (c2_tolerance), or a knot of multiplicity > 1.
    inner = np.unique(sp.t)[1:-1]
    l_u, r_u = np.nextafter(inner, -np.inf), np.nextafter(inner, np.inf)
    du = float(np.max(r_u - l_u, initial=0.0))
    for der in (0, 1, 2):
        jump = np.abs(sp(l_u, der) - sp(r_u, der))
        tol = c2_tolerance(sp, der, du)
        assert np.all(jump <= tol), (der, float(jump.max()), tol)
    # convex hull of the input
    q = sp(np.linspace(0, 1, 20 * len(sp.c)))
    try:
        hull = ConvexHull(p)
    except QhullError:
        hull = None  # collinear input: check the segment's bounding box instead
    if hull is not None:
        eq = hull.equations
        dist = q @ eq[:, :2].T + eq[:, 2]
        assert dist.max() <= 1e-7 * scale
    else:
        lo, hi = p.min(axis=0), p.max(axis=0)
        assert np.all(q >= lo - 1e-7 * scale) and np.all(q <= hi + 1e-7 * scale)


@SETTINGS
@given(polylines(), k_maxes, st.sampled_from(["auto", "single", "double"]))
# Found by hypothesis: zigzags with coordinates of 6.4e6 and 1.4e7 m, where the old absolute
# C2 tolerance (1e-6, the grid having missed the second derivative) was below float64's.
@example(make_polyline(295, "zigzag", 3081979112, 1e5), 0.0005880092171377364, "single")
@example(make_polyline(295, "zigzag", 3982117832, 1e5), 0.14963102869663827, "double")
def test_bounded_c2_hull_ends(p, k_max, method):
    res = smooth_polyline(p, k_max, method=method)
    _check_result(p, k_max, res)


@pytest.mark.parametrize("alpha_deg", [10, 45, 90, 135, 170])
def test_straight_polyline_stays_straight(alpha_deg):
    a = np.radians(alpha_deg)
    t = np.array([0, 3, 7, 20, 21, 50.0])
    p = np.stack([t * np.cos(a), t * np.sin(a)], axis=1)
    res = smooth_polyline(p, 1e-3)
    u = np.linspace(0, 1, 1001)
    assert np.nanmax(curvature_scipy(res.spline, u)) < 1e-9
    assert res.max_curvature == 0.0 or res.max_curvature < 1e-12


@SETTINGS
@given(polylines(max_points=60), k_maxes, st.sampled_from([2.0**-10, 0.5, 8.0, 2.0**10]))
def test_scaling_exact(p, k_max, c):
    # Powers of two scale every floating-point operation exactly, so the whole computation,
    # discrete decisions included, must scale: any hidden absolute constant breaks this.
    a = smooth_polyline(p, k_max)
    b = smooth_polyline(p * c, k_max / c)
    assert a.spline.c.shape == b.spline.c.shape
    np.testing.assert_array_equal(b.spline.c, a.spline.c * c)
    assert b.deviation_max_m == pytest.approx(a.deviation_max_m * c, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("c", [1e-3, 0.37, 7.0, 1e3])
def test_scaling_generic(c):
    rng = np.random.default_rng(3)
    p = np.cumsum(rng.normal(size=(80, 2)) * 100, axis=0)
    a = smooth_polyline(p, 1 / 60)
    b = smooth_polyline(p * c, 1 / 60 / c)
    u = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(b.spline(u), a.spline(u) * c, rtol=0, atol=1e-6 * c * 1e4)


@SETTINGS
@given(polylines(max_points=60), k_maxes)
def test_reversal(p, k_max):
    a = smooth_polyline(p, k_max)
    b = smooth_polyline(p[::-1], k_max)
    scale = max(1.0, float(np.max(np.abs(p))))
    u = np.linspace(0, 1, 401)
    np.testing.assert_allclose(b.spline(u), a.spline(1 - u), rtol=0, atol=1e-6 * scale)


def test_lengths_and_deviation_against_dense_sampling():
    p = np.array([[0, 0], [200, 0], [200, 200], [400, 220], [380, 500.0]])
    res = smooth_polyline(p, 1 / 60)
    u = np.linspace(0, 1, 200001)
    q = res.spline(u)
    length = np.sum(np.hypot(*np.diff(q, axis=0).T))
    assert res.length_m == pytest.approx(length, rel=1e-6)
    assert res.polyline_length_m == pytest.approx(np.sum(np.hypot(*np.diff(p, axis=0).T)))
    # distance of dense curve samples to the polyline (all legs)
    a, b = p[:-1], p[1:]
    ab = b - a
    t = np.clip(((q[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    d = np.hypot(*(q[:, None, :] - a - t[..., None] * ab).transpose(2, 0, 1)).min(axis=1)
    assert res.deviation_max_m == pytest.approx(d.max(), rel=1e-2)
    assert 0 < res.deviation_mean_m < res.deviation_max_m


def test_feasible_polyline_is_left_alone_and_tangent_to_its_legs():
    p = np.array([[0, 0], [500, 0], [900, 300], [1500, 300.0]])
    res = smooth_polyline(p, 1 / 50)  # every corner already under the bound
    np.testing.assert_array_equal(res.polygon, p)
    assert res.n_single == res.n_double == res.n_deleted == 0
    d0, d1 = res.spline(0.0, 1), res.spline(1.0, 1)
    assert d0[1] == pytest.approx(0.0, abs=1e-12) and d0[0] > 0
    assert d1[1] == pytest.approx(0.0, abs=1e-12) and d1[0] > 0


def test_a_polyline_bounded_down_to_its_one_end_point_is_that_point():
    # ends where it starts, every reversal far tighter than the turn: the bound merges every
    # vertex into the ends, which coincide (a zero-length curve, not an IndexError)
    res = smooth_polyline([(0, 0), (0, -31), (0, 0), (0, -31), (0, 0)], 1 / 49.0)
    assert res.polygon.shape == (2, 2) and np.all(res.polygon == 0.0)
    assert np.all(res.spline(np.linspace(0.0, 1.0, 11)) == 0.0)
    assert res.vertex_u[0] == 0.0 and res.vertex_u[-1] == 1.0 and np.all(np.diff(res.vertex_u) >= 0)


def test_vertex_u_orders_and_maps_to_corners():
    p = np.array([[0, 0], [300, 0], [300, 300], [600, 300.0]])
    res = smooth_polyline(p, 1 / 40)
    assert res.vertex_u[0] == 0 and res.vertex_u[-1] == 1
    assert np.all(np.diff(res.vertex_u) > 0)
    near = res.spline(res.vertex_u)
    assert np.all(np.hypot(*(near - p).T) < 300 / 2)


@pytest.mark.parametrize("bad, match", [
    (np.zeros((1, 2)), "at least 2"),
    (np.zeros((5, 2)), "at least 2 distinct"),
    (np.zeros((3, 3)), r"shape \(n, 2\)"),
    (np.array([[0, 0], [1, np.nan], [2, 2]]), r"points\[1\]"),
    (np.array([[0, 0], [np.inf, 1]]), r"points\[1\]"),
    ("abc", "array"),
])
def test_bad_points(bad, match):
    with pytest.raises(InputError, match=match):
        smooth_polyline(bad, 0.1)


@pytest.mark.parametrize("k", [0.0, -1.0, np.nan, np.inf, "x"])
def test_bad_k_max(k):
    with pytest.raises(InputError, match="k_max"):
        smooth_polyline([[0, 0], [1, 1]], k)


def test_bad_method():
    with pytest.raises(InputError, match="method"):
        smooth_polyline([[0, 0], [1, 1]], 0.1, method="triple")
