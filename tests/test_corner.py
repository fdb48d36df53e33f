"""Corner geometry against an independent oracle: scipy BSpline on the assembled curve."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import minimize_scalar

from oracle import curvature_scipy
from uavspline import InputError, peak_curvature
from uavspline.geometry.corner import (TABLE_SHAPE, corner_curvature, corner_parameters,
                              peak_curvature_exact, table_nbytes)
from uavspline.geometry.smooth import spline_from_polyline


def _interior_corner_spline(L, r, alpha):
    """A long polyline whose middle corner has (L, r, alpha); returns spline and the corner's
    parameter interval [u0, u1] (between its leg midpoints)."""
    a = np.array([np.cos(np.pi - alpha), np.sin(np.pi - alpha)])  # first leg direction
    v = np.array([0.0, 0.0])
    prev = v - L * np.array([1.0, 0.0])
    nxt = v + r * L * a
    # straight lead-in and lead-out legs far away, collinear with the corner's legs
    pts = np.array([prev - 3 * L * np.array([1.0, 0.0]), prev, v, nxt, nxt + 3 * r * L * a])
    sp = spline_from_polyline(pts)
    n_span = 2 * len(pts) - 2
    return sp, 3.0 / n_span, 5.0 / n_span  # vertex 2 owns knots 3..5 (midpoint to midpoint)


def _scipy_profile(L, r, alpha, n=4001):
    sp, u0, u1 = _interior_corner_spline(L, r, alpha)
    u = np.linspace(u0, u1, n)
    return (u - u0) / (u1 - u0), curvature_scipy(sp, u)


@pytest.mark.parametrize("r, alpha_deg, expected", [
    (1.0, 90.0, 5.65685), (1.0, 60.0, 13.8564), (1.0, np.degrees(2.5), 1.40054), (2.0, 90.0, 3.95463)])
def test_check_values_from_the_method_notes(r, alpha_deg, expected):
    k, _ = peak_curvature_exact(1.0, r, np.radians(alpha_deg))
    assert float(k) == pytest.approx(expected, abs=1e-5)
    # and the same peak on the assembled curve, by scipy
    _, kap = _scipy_profile(1.0, r, np.radians(alpha_deg), n=20001)
    assert kap.max() == pytest.approx(expected, rel=1e-4)


@settings(max_examples=80, deadline=None)
@given(st.floats(0.5, 500.0), st.floats(0.02, 50.0), st.floats(np.radians(2), np.pi - 1e-3))
def test_closed_form_profile_matches_scipy(L, r, alpha):
    s, kap = _scipy_profile(L, r, alpha)
    mine = corner_curvature(L, r, alpha, s)
    np.testing.assert_allclose(mine, kap, rtol=1e-7, atol=1e-12 / L)
    k_peak, u_peak = peak_curvature_exact(L, r, alpha)
    assert kap.max() <= k_peak * (1 + 1e-9)
    # refine the sampled maximum with a bounded scalar search on the scipy curve
    sp, u0, u1 = _interior_corner_spline(L, r, alpha)
    i = int(np.argmax(kap))
    lo, hi = s[max(i - 1, 0)], s[min(i + 1, len(s) - 1)]
    res = minimize_scalar(lambda x: -curvature_scipy(sp, np.array([u0 + x * (u1 - u0)]))[0],
                          bounds=(lo, hi), method="bounded", options={"xatol": 1e-14})
    assert -res.fun == pytest.approx(float(k_peak), rel=1e-6)
    assert res.x == pytest.approx(float(u_peak), abs=1e-4)


def test_peak_on_bisector_at_right_angle():
    # r = 1, 90 deg: the peak sits on the bisector, L/12 from the corner along each axis
    L = 12.0
    sp, u0, u1 = _interior_corner_spline(L, 1.0, np.pi / 2)
    _, u = peak_curvature_exact(L, 1.0, np.pi / 2)
    x, y = sp(u0 + float(u) * (u1 - u0))
    assert abs(x - (-1.0)) < 1e-9 or abs(x - 1.0) < 1e-9 or abs(abs(x) - L / 12) < 1e-9
    assert abs(abs(x)) == pytest.approx(L / 12) and abs(y) == pytest.approx(L / 12)


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-3, 1e4), st.floats(0.01, 100.0), st.floats(np.radians(1.0), np.pi))
def test_symmetry_r_inverse(L, r, alpha):
    k1, u1 = peak_curvature_exact(L, r, alpha)
    k2, u2 = peak_curvature_exact(L * r, 1.0 / r, alpha)  # the reversed corner
    assert float(k1) == pytest.approx(float(k2), rel=1e-12)
    assert float(u1) == pytest.approx(1.0 - float(u2), abs=1e-12)


def test_table_size_and_accuracy_off_grid():
    assert table_nbytes() <= 10_000
    rng = np.random.default_rng(7)
    n = 400_000
    L = rng.uniform(0.1, 1e4, n)
    r = np.exp(rng.uniform(np.log(0.01), np.log(100), n))
    alpha = rng.uniform(np.radians(1), np.pi, n)
    # points right next to the table's edges and the knot kink
    alpha[:2000] = np.pi - rng.uniform(0, 1e-6, 2000)
    alpha[2000:4000] = np.radians(1) + rng.uniform(0, 1e-6, 2000)
    r[4000:6000] = np.exp(rng.uniform(-1e-3, 1e-3, 2000))
    # off-grid: midway between grid nodes in both directions
    n_r, n_a = TABLE_SHAPE
    i = rng.integers(0, n_r - 1, 2000)
    j = rng.integers(0, n_a - 1, 2000)
    r[6000:8000] = np.exp((i + 0.5) * np.log(100) / (n_r - 1))
    alpha[6000:8000] = np.radians(1) + (j + 0.5) * (np.pi - np.radians(1)) / (n_a - 1)
    kt = peak_curvature(L, r, alpha, method="table")
    ke = peak_curvature(L, r, alpha, method="exact")
    rel = np.abs(kt - ke) / ke
    assert rel.max() <= 1e-3


def test_table_falls_back_to_exact_outside_its_range():
    L = np.array([1.0, 1.0, 1.0])
    r = np.array([1e-3, 1e3, 1.0])
    alpha = np.array([1.0, 1.0, np.radians(0.2)])
    np.testing.assert_array_equal(peak_curvature(L, r, alpha),
                                  peak_curvature(L, r, alpha, method="exact"))


def test_peak_scales_as_one_over_L_and_broadcasts():
    k = peak_curvature(np.array([[1.0], [10.0]]), np.array([0.5, 2.0]), np.pi / 3, method="exact")
    assert k.shape == (2, 2)
    np.testing.assert_allclose(k[1], k[0] / 10, rtol=1e-12)


def test_straight_and_reversal():
    assert float(peak_curvature(5.0, 1.0, np.pi, method="exact")) == 0.0
    assert np.isinf(peak_curvature(5.0, 1.0, 0.0, method="exact"))


def test_corner_parameters_vectorized():
    p = np.array([[0, 0], [10, 0], [10, 20], [0, 20], [0, 20 + 1e-9]])
    L, r, a = corner_parameters(p[:4])
    np.testing.assert_allclose(L, [10, 20])
    np.testing.assert_allclose(r, [2, 0.5])
    np.testing.assert_allclose(np.degrees(a), [90, 90])


@pytest.mark.parametrize("args, match", [
    ((0.0, 1.0, 1.0), r"L\[\(\)\]|L"),
    ((1.0, -1.0, 1.0), "r"),
    ((1.0, 1.0, 4.0), "alpha"),
    ((1.0, np.nan, 1.0), "r"),
    (([1.0, 2.0, np.inf], 1.0, 1.0), r"L\[2\]"),
])
def test_peak_curvature_validation(args, match):
    with pytest.raises(InputError, match=match):
        peak_curvature(*args)
    with pytest.raises(InputError, match="method"):
        peak_curvature(1.0, 1.0, 1.0, method="fast")
