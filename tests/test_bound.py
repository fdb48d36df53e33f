"""The bounding loop's corner curvature on Python floats must be bit-identical to the arrays."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uavspline.geometry.bound as B


def _arrays_only(a, v, c):
    old = B._SCALAR_MAX
    try:
        B._SCALAR_MAX = -1
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return B._triple_k(a, v, c)
    finally:
        B._SCALAR_MAX = old


def _only_arrays(mp):
    """Every float path of the bounding off (monkeypatch context ``mp``)."""
    mp.setattr(B, "_SCALAR_MAX", -1)
    mp.setattr(B, "_SINGLE_SCALAR_MAX", -1)


def _corners(rng, k):
    """Corners of every kind: random, collinear, reversals, repeated points, huge and tiny."""
    a, v, c = (rng.normal(0, 10.0 ** rng.uniform(-3, 5), (k, 2)) for _ in range(3))
    kind = rng.integers(0, 6, k)
    c[kind == 1] = v[kind == 1] + 2.5 * (v[kind == 1] - a[kind == 1])      # straight on
    c[kind == 2] = v[kind == 2] + 0.7 * (a[kind == 2] - v[kind == 2])      # exact reversal
    a[kind == 3] = v[kind == 3]                                            # zero-length leg
    c[kind == 4] = v[kind == 4] + 1e-12 * rng.normal(size=(int((kind == 4).sum()), 2))
    v[kind == 5] += 1e7
    return a, v, c


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 48))
def test_floats_equal_arrays_bit_for_bit(seed, k):
    a, v, c = _corners(np.random.default_rng(seed), k)
    got = B._triple_k_floats(a, v, c)
    want = _arrays_only(a, v, c)
    if got is not None:  # None: the arrays handle it (the caller falls back)
        assert np.array_equal(got, want)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        assert np.array_equal(B._triple_k(a, v, c), want)


@pytest.mark.parametrize("seed", range(8))
def test_bounding_unchanged_by_the_float_path(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 120))
    p = np.cumsum(rng.normal(0, rng.uniform(5, 300), (n, 2)), axis=0)
    for method in ("auto", "single", "double"):
        fast = B.bound_polyline(p, 0.02, method)
        with monkeypatch.context() as mp:
            _only_arrays(mp)
            slow = B.bound_polyline(p, 0.02, method)
        assert np.array_equal(fast.points, slow.points)
        assert np.array_equal(fast.corner_k, slow.corner_k)
        assert np.array_equal(fast.origin, slow.origin)


@pytest.mark.parametrize("seed", range(12))
def test_single_moves_floats_equal_arrays(seed):
    """The regula falsi on floats lands on the same bits as on arrays, corner by corner."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 60))
    p = np.cumsum(rng.normal(0, 10.0 ** rng.uniform(-1, 4), (n + 2, 2)), axis=0)
    if seed % 3 == 0:
        p[2] = p[1]  # a zero-length leg
    if seed % 4 == 1:
        p[3] = p[2] + 0.5 * (p[1] - p[2])  # an exact reversal
    ci = np.arange(n)
    kt = 0.02 * rng.uniform(0.3, 1.0, n) if seed % 2 else 0.02
    old = B._SCALAR_MAX, B._SINGLE_SCALAR_MAX
    try:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            B._SCALAR_MAX = B._SINGLE_SCALAR_MAX = 64
            fast = B._single_moves(p, ci, kt)
            B._SCALAR_MAX = B._SINGLE_SCALAR_MAX = -1
            slow = B._single_moves(p, ci, kt)
    finally:
        B._SCALAR_MAX, B._SINGLE_SCALAR_MAX = old
    assert np.array_equal(fast[0], slow[0], equal_nan=True)
    assert np.array_equal(fast[1], slow[1], equal_nan=True)


@pytest.mark.parametrize("seed", range(3))
def test_bounding_of_a_long_sharp_walk_unchanged_by_the_float_paths(seed, monkeypatch):
    """Many phases that each fix a few dozen corners (the sizes where the float paths take
    over from the arrays): the same polygon, bit for bit, with every float path off."""
    rng = np.random.default_rng(100 + seed)
    n = 600
    heading = np.cumsum(rng.uniform(-np.radians(170), np.radians(170), n))
    leg = rng.uniform(20.0, 400.0, n)
    p = np.column_stack([np.cumsum(leg * np.cos(heading)), np.cumsum(leg * np.sin(heading))])
    fast = B.bound_polyline(p, 1 / 49.4)
    with monkeypatch.context() as mp:
        _only_arrays(mp)
        slow = B.bound_polyline(p, 1 / 49.4)
    assert fast.phases > 10
    assert np.array_equal(fast.points, slow.points)
    assert np.array_equal(fast.corner_k, slow.corner_k)
    assert np.array_equal(fast.origin, slow.origin)
