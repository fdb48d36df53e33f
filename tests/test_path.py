"""The 3D path of a run, checked against scipy BSplines built here by hand (uniform cubic
B-spline through the polyline with a midpoint on every leg, clamped at the ends: the curve the
segment method smooths), sampled densely as the oracle."""
import numpy as np
import pytest
from scipy.interpolate import BSpline

from uavspline.errors import InputError
from uavspline.geometry.corner import CORNER_ROOM_SLACK, corner_room, subdivide_for_corners
from uavspline.geometry.path import build_run_path, spread_collapsed


class _Res:
    pass


def midpoint_spline(points, k_max=None, method="auto"):
    """Hand-built curve with the smooth_polyline result fields (no curvature bounding)."""
    P = np.asarray(points, float)
    M = 0.5 * (P[:-1] + P[1:])
    poly = np.empty((2 * len(P) - 1, 2))
    poly[0::2], poly[1::2] = P, M
    # clamp by a phantom point 2*P0 - M01 (and at the end), then knot insertion: use the
    # equivalent control points of the lead's construction
    ctrl = np.vstack([P[:1], (2 * P[:1] + M[:1]) / 3, poly[1:-1], (2 * P[-1:] + M[-1:]) / 3, P[-1:]])
    m = len(ctrl)
    inner = np.arange(1, m - 3, dtype=float)
    t = np.concatenate([[0.0] * 4, inner, [m - 3.0] * 4]) / (m - 3.0)
    r = _Res()
    r.spline = BSpline(t, ctrl, 3)
    r.control_points = ctrl
    r.k_max = k_max
    u = np.linspace(0, 1, 20001)
    d1, d2 = r.spline(u, 1), r.spline(u, 2)
    r.max_curvature = float(np.max(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) /
                                   np.maximum(np.hypot(*d1.T), 1e-12) ** 3))
    # vertex j owns knot 2j (the polyline index 2j in the midpoint-inserted sequence)
    r.vertex_u = np.clip(2.0 * np.arange(len(P)) / (m - 3.0), 0, 1)
    return r


def _oracle_curvature(spline, u):
    d1, d2 = spline(u, 1), spline(u, 2)
    return np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(*d1.T) ** 3


@pytest.mark.parametrize("deg", [30.0, 60.0, 90.0, 135.0])
def test_corner_room_gives_the_bound_at_the_corner(deg):
    k_max = 1 / 40.0
    a = np.radians(180.0 - deg)  # turn by deg
    P = np.array([[-3000.0, 0.0], [0.0, 0.0], [3000.0 * np.cos(a), 3000.0 * np.sin(a)]])
    poly, idx = subdivide_for_corners(P, k_max)
    assert len(poly) == 5 and list(idx) == [0, 2, 4]
    # inserted points lie on the original legs, L* from the corner
    room = corner_room(P, k_max)[1]
    assert np.hypot(*(poly[1] - P[1])) == pytest.approx(room)
    assert np.hypot(*(poly[3] - P[1])) == pytest.approx(room)
    sp = midpoint_spline(poly).spline
    k = _oracle_curvature(sp, np.linspace(0, 1, 400001))
    # the peak of the corner is the bound (reduced by the slack)
    assert k.max() == pytest.approx(k_max / CORNER_ROOM_SLACK, rel=2e-3)


def test_subdivide_leaves_short_legs_alone():
    P = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]])
    poly, idx = subdivide_for_corners(P, 1 / 40.0)
    assert np.array_equal(poly, P) and list(idx) == [0, 1, 2, 3]


def test_spread_collapsed_spreads_a_skipped_vertex():
    pts = np.array([[0.0, 0], [100, 0], [200, 0], [300, 0]])
    s = spread_collapsed(np.array([0.0, 100.0, 100.0, 300.0]), pts, 300.0)
    assert np.all(np.diff(s) > 0) and s[0] == 0 and s[-1] == 300
    s2 = spread_collapsed(np.array([0.0, 100.0, 200.0, 300.0]), pts, 300.0)
    assert np.array_equal(s2, [0, 100, 200, 300])


def _zigzag():
    return np.array([[0.0, 0.0, 100.0], [400.0, 0.0, 100.0], [500.0, 300.0, 130.0], [900.0, 350.0, 130.0],
                     [1000.0, -100.0, 90.0], [1500.0, -50.0, 90.0]])


def test_run_path_against_the_oracle():
    pts = _zigzag()
    k_h, k_v = 1 / 40.0, 1 / 60.0
    p = build_run_path(pts, k_h, k_v, smoother=midpoint_spline, seqs=range(10, 16))
    H, V = p.horizontal.spline, p.vertical.spline
    u = np.linspace(0, 1, 400001)
    C = H(u)
    s_or = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(C, axis=0).T))])
    assert p.length_m == pytest.approx(s_or[-1], rel=1e-7)
    assert p.s_vertex_m[0] == 0 and p.s_vertex_m[-1] == pytest.approx(s_or[-1])
    assert np.all(np.diff(p.s_vertex_m) > 0)
    # s of each vertex is the s of the curve point nearest to it
    for i in range(1, len(pts) - 1):
        j = np.argmin(np.hypot(*(C - pts[i, :2]).T))
        assert p.s_vertex_m[i] == pytest.approx(s_or[j], abs=0.05)
    # the vertical curve passes through the ends and is a function of s
    VC = V(u)
    assert np.all(np.diff(VC[:, 0]) >= -1e-9)
    assert VC[0, 1] == pytest.approx(pts[0, 2]) and VC[-1, 1] == pytest.approx(pts[-1, 2])
    # points from at(s) lie on the horizontal curve at that arc length and on the vertical curve
    s_q = np.linspace(0, p.length_m, 37)
    q = p.at(s_q)
    for (e, n, a), s in zip(q, s_q):
        ce, cn = np.interp(s, s_or, C[:, 0]), np.interp(s, s_or, C[:, 1])
        assert np.hypot(ce - e, cn - n) < 0.01
        assert a == pytest.approx(np.interp(s, VC[:, 0], VC[:, 1]), abs=1e-3)
    # sampled curvature agrees with the oracle
    S = p.samples
    k_or = np.interp(S.s_m, s_or[1:-1], _oracle_curvature(H, u[1:-1]))
    assert np.max(np.abs(S.k_h_1_m - k_or)) < 1e-3 * max(k_h, k_or.max())
    assert len(p.grades) == len(pts) - 1 and len(p.corner_deviation_m) == len(pts)


def test_grades_per_leg_follow_the_profile():
    pts = np.array([[0.0, 0, 100], [1000, 0, 100], [2000, 0, 300], [3000, 0, 300]])
    p = build_run_path(pts, 1 / 40.0, 1 / 60.0, smoother=midpoint_spline)
    g = p.grades
    assert g[0].descent_rad == pytest.approx(0, abs=1e-9) and g[2].descent_rad == pytest.approx(0, abs=1e-9)
    # the smoothed climb over leg 1 is at least the drawn 11.3° (the curve is tangent to the leg)
    assert np.degrees(g[1].climb_rad) >= np.degrees(np.arctan(0.2)) - 0.05
    assert g[1].descent_rad == pytest.approx(0, abs=1e-9)


def test_bad_input():
    with pytest.raises(InputError, match="shape"):
        build_run_path(np.zeros((3, 2)), 0.1, 0.1, smoother=midpoint_spline)
    with pytest.raises(InputError, match="k_h_1_m"):
        build_run_path(_zigzag(), 0.0, 0.1, smoother=midpoint_spline)


def test_distance_to_polyline_against_brute_force():
    from uavspline.geometry.path import _segment_distance, distance_to_polyline
    rng = np.random.default_rng(3)
    t = np.linspace(0, 6 * np.pi, 300)
    poly = np.column_stack([t * 40 * np.cos(t), t * 40 * np.sin(t)])  # a spiral: many near misses
    pts = rng.uniform(-800, 800, (400, 2))
    d = distance_to_polyline(pts, poly)
    brute = np.min([_segment_distance(pts, np.repeat(poly[i:i + 1], len(pts), 0),
                                      np.repeat(poly[i + 1:i + 2], len(pts), 0)) for i in range(len(poly) - 1)],
                   axis=0)
    assert np.allclose(d, brute, atol=1e-9)


def test_a_waypoint_the_curve_skips_counts_as_deviation():
    # a hairpin far tighter than the turn radius: the curve cannot reach its tip
    pts = np.array([[0.0, 0, 100], [1000, 0, 100], [1010, 30, 100], [0, 60, 100]])
    p = build_run_path(pts, 1 / 200.0, 1 / 60.0, smoother=midpoint_spline)
    C = p.horizontal.spline(np.linspace(0, 1, 200001))
    tip_miss = np.hypot(*(C - pts[2, :2]).T).min()
    assert p.miss_m[2] == pytest.approx(tip_miss, abs=0.05)
    assert p.corner_deviation_m[2] >= tip_miss - 0.05


def _pose_curve(p0, t0, p1, t1, k_max, straight_m=0.0):
    from uavspline import smooth_polyline
    from uavspline.geometry.path import pose_turn_polygon

    pt = pose_turn_polygon(p0, t0, p1, t1, k_max, straight_m=straight_m)
    assert pt is not None
    poly = np.vstack([p0, pt.vertices, p1])
    return pt, smooth_polyline(poly, k_max)


@pytest.mark.parametrize("t1_deg, straight_m", [(200.0, 0.0), (90.0, 0.0), (-60.0, 0.0), (200.0, 300.0),
                                                (20.0, 150.0)])
def test_a_single_leg_flown_from_pose_to_pose(t1_deg, straight_m):
    # a leg of 800 m east, left heading north-east and arrived at along t1: the curve starts and
    # ends on the two points along those directions, within the bound (scipy, dense sampling)
    k_max = 1 / 85.5
    p0, p1 = np.array([0.0, 0.0]), np.array([800.0, 0.0])
    t0 = np.array([np.cos(np.radians(45.0)), np.sin(np.radians(45.0))])
    t1 = np.array([np.cos(np.radians(t1_deg)), np.sin(np.radians(t1_deg))])
    pt, res = _pose_curve(p0, t0, p1, t1, k_max, straight_m)
    sp = res.spline
    assert np.allclose(sp(0.0), p0, atol=1e-9) and np.allclose(sp(1.0), p1, atol=1e-9)
    for u, t in ((0.0, t0), (1.0, t1)):
        d = sp(u, 1)
        assert np.dot(d / np.hypot(*d), t) > 1 - 1e-9
    u = np.linspace(0.0, 1.0, 40001)
    k = _oracle_curvature(sp, u)
    assert k.max() <= k_max * (1 + 1e-6)
    # the climb-out: the curve does not leave the straight before straight_m
    pts = sp(u)
    along = pts @ t0
    across = np.abs(pts @ np.array([-t0[1], t0[0]]))
    first = along <= straight_m
    first &= np.cumsum(~first) == 0  # up to the first point beyond it
    assert across[first].max(initial=0.0) < 1e-6 * max(straight_m, 1.0)
    # and the planned (Dubins) path is close to the smoothed one: within a tenth of its radius
    from uavspline.geometry.path import distance_to_polyline
    assert distance_to_polyline(pt.planned_en, pts).max() < 0.1 * pt.radius_m


def test_pose_to_pose_needs_room():
    from uavspline.geometry.path import pose_turn_polygon

    # two points 10 m apart: less than the room of the polygon's first and last vertex
    assert pose_turn_polygon([0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [0.0, -1.0], 1 / 85.5) is None


def test_sampling_in_two_threads_gives_the_same_samples(monkeypatch):
    """Long runs sample and evaluate the horizontal curve in two halves, one per thread: the
    samples (parameters, spans, positions, derivatives) must be those of one pass."""
    import uavspline.geometry.path as P
    from uavspline import smooth_polyline

    rng = np.random.default_rng(5)
    heading = np.cumsum(rng.uniform(-1.5, 1.5, 60))
    pts = np.column_stack([np.cumsum(300 * np.cos(heading)), np.cumsum(300 * np.sin(heading))])
    pp = P._as_pieces(smooth_polyline(pts, 1 / 50).spline)
    runs = {}
    for threads in (False, True):
        monkeypatch.setattr(P, "PARALLEL_MIN_POINTS", 1 if threads else 10 ** 12)
        u, span = P._sample_parameters(pp, 1.0, 0.1, 100.0)
        runs[threads] = (u, span) + P._derivs_in_halves(pp, u, span)
    assert runs[True][0].size > 1000
    for a, b in zip(runs[False], runs[True]):
        assert np.array_equal(a, b) and a.strides == b.strides


def test_spread_collapsed_keeps_lanes_between_long_bulbs():
    # three 400 m lanes joined by 45 m connectors flown as 2.5 km bulbs: the curve is 4.8 times
    # the polyline, and each lane is as long on it as drawn (not a collapsed leg)
    pts = np.array([[0, 0], [0, 400], [45, 400], [45, 0], [90, 0], [90, 400]], dtype=float)
    s = np.array([0.0, 400.0, 2900.0, 3300.0, 5800.0, 6200.0])
    assert np.array_equal(spread_collapsed(s, pts, 6200.0), s)
    # a lane that really collapsed (its two ends at one place on the curve) is still spread
    s_bad = np.array([0.0, 400.0, 2900.0, 2900.0, 5800.0, 6200.0])
    out = spread_collapsed(s_bad, pts, 6200.0)
    assert out[3] - out[2] > 100.0 and np.all(np.diff(out) > 0)


def test_cubic_root_iterates_each_entry_only_until_it_settles():
    """The safeguarded Newton solver drops the entries whose t keeps its bits (later rounds
    would repeat them): the same bits as the plain loop over every entry until none moves."""
    from uavspline.geometry.path import _safeguarded_cubic_root

    def plain(f_coef, fp_coef, target, t, rounds):
        p1, p2, p3 = f_coef
        q1, q2, q3 = fp_coef
        tlo, thi = np.zeros(t.size), np.ones(t.size)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for _ in range(rounds):
                f = t * (p1 + t * (p2 + t * p3)) - target
                fp = q1 + t * (q2 + t * q3)
                thi = np.where(f > 0, t, thi)
                tlo = np.where(f <= 0, t, tlo)
                tn = t - f / fp
                t_next = np.where(np.isfinite(tn) & (tn >= tlo) & (tn <= thi), tn, 0.5 * (tlo + thi))
                done = np.array_equal(t_next, t)
                t = t_next
                if done:
                    break
        return t

    rng = np.random.default_rng(7)
    for n in (1, 5, 300, 5000):
        for rounds in (1, 3, 8, 40):
            # increasing cubics F(t) = v0 t + b t^2 / 2 + c t^3 / 3 (as the arc-length start
            # builds them), some with a speed that almost vanishes, and a few NaN entries
            v0, v1 = rng.uniform(0.0, 5.0, n), rng.uniform(0.0, 5.0, n)
            vm = 0.5 * (v0 + v1) * rng.uniform(0.0, 1.5, n)
            b, c = -3 * v0 + 4 * vm - v1, 2 * v0 - 4 * vm + 2 * v1
            frac = rng.uniform(0.0, 1.0, n)
            frac[rng.random(n) < 0.05] = np.nan
            total = v0 + 0.5 * b + c / 3.0
            args = ((v0, 0.5 * b, c / 3.0), (v0, b, c), frac * total)
            got = _safeguarded_cubic_root(*args, frac.copy(), rounds)
            want = plain(*args, frac.copy(), rounds)
            assert np.array_equal(got.view(np.int64), want.view(np.int64)), (n, rounds)


def _old_distance_to_polyline(P, Q, stride):
    """The per-candidate measure :func:`distance_to_polyline` replaced (its four candidates'
    windows one by one), for a bitwise comparison."""
    from scipy.spatial import cKDTree

    m = len(Q)
    if m == 1:
        return np.hypot(*(P - Q[0]).T)
    anchors = np.arange(0, m, stride)
    if anchors[-1] != m - 1:
        anchors = np.append(anchors, m - 1)
    k = min(4, anchors.size)
    _, nn = cKDTree(Q[anchors], balanced_tree=False, compact_nodes=False).query(P, k=k)
    nn = anchors[np.asarray(nn).reshape(len(P), k)]
    offs = np.arange(-stride, stride + 1)
    dx, dy = np.diff(Q[:, 0]), np.diff(Q[:, 1])
    L2 = dx * dx + dy * dy
    inv = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)
    best = np.full(len(P), np.inf)
    for c in range(k):
        a = np.clip(nn[:, c][:, None] + offs[None, :], 0, m - 2)
        apx, apy = P[:, 0][:, None] - Q[a, 0], P[:, 1][:, None] - Q[a, 1]
        t = np.clip((apx * dx[a] + apy * dy[a]) * inv[a], 0.0, 1.0)
        ex, ey = apx - t * dx[a], apy - t * dy[a]
        best = np.minimum(best, (ex * ex + ey * ey).min(axis=1))
    return np.sqrt(best)


@pytest.mark.parametrize("seed", range(6))
def test_distance_to_polyline_measures_merged_windows_to_the_bit(seed):
    """Candidates whose windows leave no gap are measured on their union at once: the same
    bits as window by window (wiggly polylines that fold back, repeated vertices, points near
    the ends, every stride)."""
    from uavspline.geometry.path import distance_to_polyline

    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 4000))
    Q = np.cumsum(rng.normal(0.0, 1.0, (m, 2)), axis=0)
    Q[rng.random(m) < 0.05] = Q[0]
    P = np.vstack([Q[[0, -1]], rng.normal(Q.mean(axis=0), 15.0, (int(rng.integers(1, 2000)), 2))])
    for stride in (1, 2, 8):
        got = distance_to_polyline(P, Q, stride)
        assert np.array_equal(got, _old_distance_to_polyline(P, Q, stride))


@pytest.mark.parametrize("seed", range(4))
def test_corner_leg_distance_to_the_bit(seed):
    """The corner legs' distance with prefix/suffix ranges for the missing legs (sorted
    windows) or masks (unsorted), and zero-length legs: the same bits as the plain formula."""
    from uavspline.geometry.path import _corner_leg_distance

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 30))
    poly = rng.normal(0.0, 50.0, (n, 2))
    poly[rng.random(n) < 0.2] = poly[0]  # zero-length legs
    p = rng.normal(0.0, 50.0, (int(rng.integers(1, 40000)), 2))
    for w in (np.sort(rng.integers(0, n, len(p))), rng.integers(0, n, len(p))):
        want = np.full(len(p), np.inf)
        for seg, exists in ((w - 1, w >= 1), (w, w <= n - 2)):
            seg = np.clip(seg, 0, n - 2)
            a, b = poly[seg], poly[seg + 1] - poly[seg]
            ap = p - a
            l2 = b[:, 0] * b[:, 0] + b[:, 1] * b[:, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(l2 > 0, (ap[:, 0] * b[:, 0] + ap[:, 1] * b[:, 1]) / np.where(l2 > 0, l2, 1.0), 0.0)
            t = np.clip(t, 0.0, 1.0)
            ex, ey = ap[:, 0] - t * b[:, 0], ap[:, 1] - t * b[:, 1]
            want = np.minimum(want, np.where(exists, ex * ex + ey * ey, np.inf))
        want[~np.isfinite(want)] = 0.0
        assert np.array_equal(_corner_leg_distance(p, poly, w), np.sqrt(want))


@pytest.mark.parametrize("chunk", [1, 3, 64, 16384])
def test_chunked_arc_length_and_sample_spread_have_the_bits_of_the_whole_array(chunk, monkeypatch):
    """Arc length and the evenly spread sample parameters, computed in chunks (running sum
    carried), against the whole-array formulas they replace."""
    import uavspline.geometry.path as P

    monkeypatch.setattr(P, "_CHUNK", chunk)
    rng = np.random.default_rng(chunk)
    for m in (1, 2, 3, 200, 3001):
        pts = np.cumsum(rng.normal(0.0, 3.0, (m, 2)), axis=0)
        k = np.abs(rng.normal(0.0, 0.02, m))
        d = np.diff(pts, axis=0)
        c = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        want = np.concatenate([[0.0], np.cumsum(c * (1.0 + (0.5 * (k[:-1] + k[1:]) * c) ** 2 / 24.0))])
        assert np.array_equal(P.arc_length(pts, k), want)
    for n in (1, 2, 40):
        breaks = np.sort(rng.uniform(0.0, 1.0, n + 1))
        lo, hi = breaks[:-1], breaks[1:]
        n_span = rng.integers(1, 30, n)
        n_span[rng.random(n) < 0.1] = 200  # a span longer than the chunks
        span_id = np.repeat(np.arange(n), n_span)
        start = np.concatenate([[0], np.cumsum(n_span)[:-1]])
        j = np.arange(int(n_span.sum())) - start[span_id]
        want_u = lo[span_id] + (hi - lo)[span_id] * (j / n_span[span_id])
        u, sid = P._spread_in_spans(lo, hi, n_span)
        assert np.array_equal(u, np.concatenate([want_u, [hi[-1]]]))
        assert np.array_equal(sid, np.concatenate([span_id, [n - 1]]))


def test_speed_curvature_in_place_has_the_bits_of_the_plain_formula():
    """Speed and curvature written in place, zeroed only where the speed (nearly) vanishes
    or is not a number: the same bits as the plain formula."""
    from uavspline.geometry.ppoly import speed_curvature

    rng = np.random.default_rng(11)
    for n, chunk in ((0, 16384), (1, 16384), (50, 7), (40000, 16384)):
        d1, d2 = rng.normal(0, 3, (2, n)).T, rng.normal(0, 3, (2, n)).T
        if n > 3:
            d1[1], d1[2], d1[3, 0] = 0.0, 1e-13, np.nan
        speed, k = speed_curvature(d1, d2, chunk)
        cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        sp = np.sqrt(d1[:, 0] * d1[:, 0] + d1[:, 1] * d1[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            want_k = np.where(sp > 1e-12, np.abs(cross) / sp ** 3, 0.0)
        assert np.array_equal(speed, sp, equal_nan=True) and np.array_equal(k, want_k)


def _tree_nearest_sets(P, A, k):
    from scipy.spatial import cKDTree

    nn = cKDTree(A).query(P, k=k)[1]
    return [set(row) for row in np.asarray(nn).reshape(len(P), k).tolist()]


@pytest.mark.parametrize("seed", range(12))
def test_nearest_anchors_are_the_k_d_trees(seed):
    """The all-pairs nearest anchors (no scipy.spatial on a small mission) are the k-d tree's,
    ties included (there the tree itself answers)."""
    import uavspline.geometry.path as P_

    rng = np.random.default_rng(seed)
    A = rng.uniform(-300, 300, (int(rng.integers(1, 40)), 2))
    if seed % 3 == 0:
        A = np.round(A / 50) * 50  # a lattice: many points equally far from several anchors
    P = np.vstack([rng.uniform(-350, 350, (50, 2)), A[:3] + 25.0, np.zeros((1, 2))])
    k = min(4, len(A))
    got = [set(row) for row in np.asarray(P_._nearest_anchors(P, A, k)).reshape(len(P), k).tolist()]
    want = _tree_nearest_sets(P, A, k)
    for g, w, p in zip(got, want, P):
        if g != w:  # only a tie may be broken differently (and then the tree was asked)
            d = np.hypot(*(A - p).T)
            assert sorted(d[list(g)]) == pytest.approx(sorted(d[list(w)]), rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_distance_to_polyline_same_bits_without_the_tree(seed, monkeypatch):
    """The corner misses of a run: the same bits by the all-pairs candidates as by the tree."""
    import uavspline.geometry.path as P_

    rng = np.random.default_rng(seed)
    poly = np.cumsum(rng.normal(0, 20, (int(rng.integers(2, 400)), 2)), axis=0)
    pts = poly[rng.integers(0, len(poly), 30)] + rng.normal(0, 40, (30, 2))
    small = P_.distance_to_polyline(pts, poly)
    monkeypatch.setattr(P_, "_BRUTE_PAIRS", 0)
    assert np.array_equal(small, P_.distance_to_polyline(pts, poly))
