"""uavspline.mission.fidelity against a naive reference (plain Python loops, dense sampling), hypothesis
over random polylines, and cases checkable by hand."""
import contextlib
import doctest
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import uavspline.mission.fidelity as fid
from uavspline import LocalFrame, Mission, MissionItem
from tests.project_data import real_mission



# --------------------------------------------------------------------------- naive reference


def ref_point_segment(px, py, ax, ay, bx, by):
    """Distance from a point to a segment, by minimising over a parameter (plain floats)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    if L2 == 0.0:
        return math.hypot(px - ax, py - ay)
    t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / L2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def ref_distance(points, poly):
    poly = [tuple(map(float, p)) for p in poly]
    if len(poly) == 1:
        poly = poly * 2
    out = []
    for px, py in points:
        out.append(min(ref_point_segment(px, py, *a, *b) for a, b in zip(poly[:-1], poly[1:])))
    return out


def dense_samples(poly, spacing):
    """Points along a polyline no more than ``spacing`` apart (by walking each segment)."""
    pts = []
    for (ax, ay), (bx, by) in zip(poly[:-1], poly[1:]):
        L = math.hypot(bx - ax, by - ay)
        n = max(1, int(math.ceil(L / spacing)))
        pts.extend((ax + (bx - ax) * i / n, ay + (by - ay) * i / n) for i in range(n))
    pts.append(tuple(poly[-1]))
    return pts


def ref_leg_shares(path, route, min_leg_m=200.0, bin_m=5.0, within_m=10.0, angle_deg=20.0, step_m=2.5):
    """The fidelity.md leg share, one leg, one segment at a time."""
    track = dense_samples([tuple(p) for p in path], step_m)
    cos_lim = math.cos(math.radians(angle_deg))
    rows = []
    for (ax, ay), (bx, by) in zip(route[:-1], route[1:]):
        L = math.hypot(bx - ax, by - ay)
        if L < min_leg_m or L == 0:
            continue
        ux, uy = (bx - ax) / L, (by - ay) / L
        n = int(math.ceil(L / bin_m - 1e-9))
        width = L / n
        hit = set()
        for (x0, y0), (x1, y1) in zip(track[:-1], track[1:]):
            sl = math.hypot(x1 - x0, y1 - y0)
            if sl == 0:
                continue
            mx, my = (x0 + x1) / 2 - ax, (y0 + y1) / 2 - ay
            along = mx * ux + my * uy
            across = abs(mx * uy - my * ux)
            c = abs(((x1 - x0) * ux + (y1 - y0) * uy) / sl)
            if 0 <= along <= L and across <= within_m and c >= cos_lim - 1e-12:
                hit.add(min(int(along / width), n - 1))
        rows.append((n, len(hit)))
    return rows


# --------------------------------------------------------------------------- strategies

coord = st.floats(-2000.0, 2000.0, allow_nan=False, allow_infinity=False)
polyline = st.lists(st.tuples(coord, coord), min_size=2, max_size=12).map(np.array)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points=st.lists(st.tuples(coord, coord), min_size=1, max_size=30).map(np.array), poly=polyline)
def test_distance_matches_reference(points, poly):
    got, near = fid.distance_to_polyline(points, poly, return_nearest=True)
    want = ref_distance(points, poly)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-7)
    # the nearest point is on the polyline and at that distance
    np.testing.assert_allclose(np.hypot(*(points - near).T), got, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(ref_distance(near, poly), 0.0, atol=1e-6)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points=st.lists(st.tuples(coord, coord), min_size=1, max_size=40).map(np.array), poly=polyline)
def test_tree_search_is_exact(points, poly):
    """The k-d tree path (forced here) gives the brute-force distances."""
    with tree_search():
        got = fid.distance_to_polyline(points, poly)
    np.testing.assert_allclose(got, ref_distance(points, poly), rtol=1e-9, atol=1e-7)


@contextlib.contextmanager
def tree_search():
    """Force the k-d tree code paths (no brute force at any size)."""
    old = fid._BRUTE_PAIRS
    fid._BRUTE_PAIRS = 0
    try:
        yield
    finally:
        fid._BRUTE_PAIRS = old


def test_tree_search_large_against_dense_sampling():
    """A 2,000-vertex random walk against 5,000 points (the tree path): every distance equals
    the distance to the polyline sampled every 5 cm, to within the sampling."""
    rng = np.random.default_rng(3)
    poly = np.cumsum(rng.uniform(-300, 300, (2000, 2)), axis=0)
    pts = poly[rng.integers(0, 2000, 5000)] + rng.normal(0, 200, (5000, 2))
    assert len(pts) * (len(poly) - 1) > fid._BRUTE_PAIRS
    got = fid.distance_to_polyline(pts, poly)
    sub = rng.choice(5000, 40, replace=False)
    for i in sub:
        # the polyline sampled every 5 cm (numpy, not the module), on every segment that can
        # be within 1 m of the result (a segment is no closer than its midpoint's distance less
        # half its length)
        d = np.diff(poly, axis=0)
        mid = 0.5 * (poly[:-1] + poly[1:])
        near = np.flatnonzero(np.hypot(*(mid - pts[i]).T) - 0.5 * np.hypot(*d.T) <= got[i] + 1.0)
        d, a = d[near], poly[:-1][near]
        n = np.ceil(np.hypot(*d.T) / 0.05).astype(int)
        seg = np.repeat(np.arange(len(d)), n)
        frac = (np.arange(seg.size) - (np.cumsum(n) - n)[seg]) / n[seg]
        dense = a[seg] + frac[:, None] * d[seg]
        best = float(np.min(np.hypot(*(dense - pts[i]).T)))
        assert got[i] <= best + 1e-9
        assert best - got[i] <= 0.025 + 1e-9
    np.testing.assert_allclose(got[sub], ref_distance(pts[sub], poly), rtol=1e-9, atol=1e-7)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(route=polyline, path=polyline, jitter=st.floats(0.0, 15.0))
def test_leg_shares_match_reference(route, path, jitter):
    # a path made of the route itself, shifted by up to 15 m, then random bits: hits and misses
    shifted = np.vstack([route + jitter * np.array([0.6, 0.8]), path])
    legs, bins, got = fid.leg_shares(shifted, route, 200.0)
    want = ref_leg_shares(shifted, route)
    assert list(zip(bins.tolist(), got.tolist())) == want


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(route=polyline, seed=st.integers(0, 2**32 - 1), spacing=st.floats(1.0, 40.0),
       noise=st.floats(0.0, 12.0))
def test_leg_shares_noisy_track_match_reference(route, seed, spacing, noise):
    """A track wandering along the route (points every ``spacing`` m, noise across): partial
    coverage, segments in and out of the 10 m band and the 20 degree cone."""
    rng = np.random.default_rng(seed)
    track = np.array(dense_samples([tuple(p) for p in route], spacing))
    track = track + rng.normal(0.0, noise + 1e-9, track.shape)
    legs, bins, got = fid.leg_shares(track, route, 200.0)
    assert list(zip(bins.tolist(), got.tolist())) == ref_leg_shares(track, route)


@settings(max_examples=40, deadline=None)
@given(poly=polyline, step=st.floats(0.5, 10.0))
def test_resample_keeps_shape(poly, step):
    r = fid.resample_polyline(poly, step)
    seg = np.hypot(*np.diff(r, axis=0).T)
    assert np.all(seg <= step * (1 + 1e-9)) and np.all(seg > 0)
    # same length, every point on the original, every original vertex kept
    L0 = float(np.sum(np.hypot(*np.diff(poly, axis=0).T)))
    assert math.isclose(float(seg.sum()), L0, rel_tol=1e-9, abs_tol=1e-6)
    assert max(ref_distance(r[::11], poly)) < 1e-6
    assert max(ref_distance(poly, r)) < 1e-6


# --------------------------------------------------------------------------- by hand


def route_of(points, seqs=None, commands=None):
    p = np.asarray(points, dtype=float)
    n = len(p)
    return fid.DrawnRoute(p, np.arange(n), np.arange(1, n + 1) if seqs is None else np.asarray(seqs),
                          np.full(n, 16) if commands is None else np.asarray(commands), False)


SQUARE = [[0.0, 0.0], [600.0, 0.0], [600.0, 400.0], [0.0, 400.0], [0.0, 0.0]]


def test_path_on_the_drawn_legs():
    r = route_of(SQUARE)
    f = fid.path_fidelity(r, SQUARE, planned_length_m=r.length_m)
    assert f.excursion_m == pytest.approx(0.0, abs=1e-9)
    assert f.length_ratio == 1.0
    assert [g.share for g in f.legs] == [1.0] * 4
    assert f.leg_share_mean == 1.0 and f.worst_leg.share == 1.0
    assert max(w.distance_m for w in f.waypoints) == pytest.approx(0.0, abs=1e-9)
    assert [g.bins for g in f.legs] == [120, 80, 120, 80]


def test_offset_12_m_counts_nothing_8_m_counts_all():
    r = route_of([[0.0, 0.0], [500.0, 0.0]])
    off12 = fid.path_fidelity(r, [[0.0, 12.0], [500.0, 12.0]])
    assert off12.legs[0].share == 0.0
    assert off12.excursion_m == pytest.approx(12.0)
    assert off12.worst_waypoint.distance_m == pytest.approx(12.0)
    off8 = fid.path_fidelity(r, [[0.0, -8.0], [500.0, -8.0]])
    assert off8.legs[0].share == 1.0


def test_reversed_direction_counts():
    r = route_of(SQUARE)
    f = fid.path_fidelity(r, SQUARE[::-1])
    assert [g.share for g in f.legs] == [1.0] * 4


def test_direction_and_crossing():
    r = route_of([[0.0, 0.0], [500.0, 0.0]])
    # a zigzag across the leg at 45 degrees: inside 10 m, never within 20 degrees of the line
    zig = [[x, (5.0 if (x // 10) % 2 else -5.0)] for x in np.arange(0.0, 501.0, 10.0)]
    assert fid.path_fidelity(r, zig).legs[0].share == 0.0
    # at 15 degrees, within 10 m, it counts wherever the midpoints fall
    x = np.arange(0.0, 511.0, 30.0)
    zig15 = np.column_stack([x, np.where((x // 30) % 2 == 0, -4.0, 4.0)])
    assert fid.path_fidelity(r, zig15).legs[0].share == 1.0
    # a perpendicular crossing counts no bin
    assert fid.path_fidelity(r, [[250.0, -100.0], [250.0, 100.0]]).legs[0].share == 0.0


def test_half_a_leg():
    r = route_of([[0.0, 0.0], [400.0, 0.0]])
    f = fid.path_fidelity(r, [[0.0, 0.0], [200.0, 0.0], [200.0, 300.0]])
    assert f.legs[0].bins == 80
    assert f.legs[0].share == pytest.approx(0.5, abs=1 / 80)
    assert f.excursion_m == pytest.approx(300.0)


def test_min_leg_parameter_and_scored_points():
    pts = [[0.0, 0.0], [150.0, 0.0], [150.0, 600.0]]
    r = route_of(pts, seqs=[1, 2, 3], commands=[16, 19, 21])
    f = fid.path_fidelity(r, pts)
    assert [(g.from_seq, g.to_seq) for g in f.legs] == [(2, 3)]
    assert [g.from_seq for g in fid.path_fidelity(r, pts, min_leg_m=100.0).legs] == [1, 2]
    assert [w.seq for w in f.waypoints] == [1, 2]  # the land (21) is not scored


def test_far_excursion_is_found():
    r = route_of([[0.0, 0.0], [1000.0, 0.0]])
    path = [[0.0, 0.0], [500.0, 0.0], [500.0, 300.0], [520.0, 300.0], [520.0, 0.0], [1000.0, 0.0]]
    f = fid.path_fidelity(r, path, turn_radius_m=50.0)
    assert f.excursion_m == pytest.approx(300.0)
    assert f.excursion_turn_radii == pytest.approx(6.0)
    assert 500 <= f.excursion_en[0] <= 520 and f.excursion_en[1] == pytest.approx(300.0)


def test_bad_input_is_one_clear_error():
    r = route_of(SQUARE)
    with pytest.raises(fid.InputError, match="path_en"):
        fid.path_fidelity(r, [[0.0, float("nan")]])
    with pytest.raises(fid.InputError, match="step_m"):
        fid.path_fidelity(r, SQUARE, step_m=20.0)
    with pytest.raises(fid.InputError, match="shape"):
        fid.distance_to_polyline([1.0, 2.0], SQUARE)


# --------------------------------------------------------------------------- drawn route

F = LocalFrame(-35.363262, 149.165237)


def item(cmd, e=None, n=None, **kw):
    if e is None:
        return MissionItem(0, cmd, **kw)
    lat, lon, _ = F.enu_to_geodetic([e], [n])
    return MissionItem(0, cmd, lat_deg=float(lat[0]), lon_deg=float(lon[0]), **kw)


def test_drawn_route_from_home_after_takeoff():
    m = Mission.from_items([item(16, 0, 0, frame=0), item(22, 0, 150), item(178), item(16, 0, 400),
                            item(16, 300, 400), item(177, param1=3, param2=2), item(189, 300, 0),
                            item(21, 0, -50), item(22)])
    r = fid.drawn_route(m, F)
    assert r.from_home
    assert r.seq.tolist() == [0, 3, 4, 6, 7]  # home, waypoints, DO_LAND_START, land; no takeoff, no jump
    np.testing.assert_allclose(r.points_en, [[0, 0], [0, 400], [300, 400], [300, 0], [0, -50]], atol=1e-6)
    assert r.scored.tolist() == [False, True, True, False, False]
    assert r.length_m == pytest.approx(400 + 300 + 400 + math.hypot(300, 50))


def test_drawn_route_without_takeoff_leaves_home_out():
    m = Mission.from_items([item(16, 0, 0, frame=0), item(16, 100, 0), item(16, 0, 0, frame=2),
                            item(18, 100, 300), item(16, lat_deg=0.0, lon_deg=0.0)])
    r = fid.drawn_route(m, F)
    assert not r.from_home
    assert r.seq.tolist() == [1, 2, 3]
    # the frame of fidelity.md: centred on the first positioned nav item after home
    f = fid.fidelity_frame(m)
    np.testing.assert_allclose(fid.drawn_route(m, f).points_en[0], [0.0, 0.0], atol=1e-6)


def test_drawn_route_px4_style_without_home():
    m = Mission.from_items([item(22, 0, 0), item(16, 0, 300), item(16, 300, 300)], has_home=False)
    r = fid.drawn_route(m, F)
    assert r.seq.tolist() == [1, 2] and not r.from_home


@pytest.mark.parametrize("name, seqs", [
    ("flaps.waypoints", None),
    ("CMAC-grid.waypoints", None),
])
def test_real_missions_drawn_route(name, seqs):
    from uavspline import read_mission
    path = real_mission(name)
    if not path.exists():
        pytest.skip(f"{path} absent")
    m = read_mission(str(path))
    r = fid.drawn_route(m)
    items = m.items
    starts_with_takeoff = next(it for it in items[1:] if it.is_nav).command == 22
    assert r.from_home == starts_with_takeoff
    # every positioned nav item but takeoffs, in order, each once (DO_JUMP not unrolled)
    want = [it.seq for it in items[1:] if it.command in fid.POSITIONED_NAV and it.command != 22
            and not (it.lat_deg == 0 and it.lon_deg == 0)]
    assert r.seq.tolist() == ([0] if starts_with_takeoff else []) + want
    f = fid.mission_fidelity(m, m)
    assert f.excursion_m == pytest.approx(0.0, abs=1e-6) and f.length_ratio == pytest.approx(1.0)
    assert all(g.share == 1.0 for g in f.legs)


def test_examples():
    result = doctest.testmod(fid, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(route=polyline, path=polyline, step=st.floats(0.5, 10.0))
def test_excursion_is_the_sampled_maximum(route, path, step):
    """The pruned search gives the largest distance over every sample, found the slow way."""
    r = route_of(route)
    f = fid.path_fidelity(r, path, step_m=step)
    samples = fid.resample_polyline(path, step)
    want = max(ref_distance(samples, route))
    assert f.excursion_m == pytest.approx(want, rel=1e-9, abs=1e-7)
    # the point reported is a sample at that distance, the nearest point on the route
    assert min(np.hypot(*(samples - f.excursion_en).T)) < 1e-6
    assert math.dist(f.excursion_en, f.excursion_nearest_en) == pytest.approx(want, rel=1e-9, abs=1e-7)


def test_degenerate_routes_and_paths():
    one = route_of([[0.0, 0.0]])
    f = fid.path_fidelity(one, [[3.0, 4.0]])
    assert f.excursion_m == pytest.approx(5.0) and f.legs == () and f.worst_waypoint.distance_m == pytest.approx(5.0)
    # a track standing still: a point, no direction, no bin
    leg = route_of([[0.0, 0.0], [300.0, 0.0]])
    f = fid.path_fidelity(leg, [[3.0, 4.0], [3.0, 4.0]])
    assert f.excursion_m == pytest.approx(4.0) and f.legs[0].bins_followed == 0
    assert [w.distance_m for w in f.waypoints] == pytest.approx([5.0, math.hypot(297.0, 4.0)])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(route=polyline, seed=st.integers(0, 2**32 - 1), angle=st.floats(-math.pi, math.pi),
       shift=st.tuples(coord, coord))
def test_invariant_under_rigid_motion_and_path_reversal(route, seed, angle, shift):
    rng = np.random.default_rng(seed)
    track = np.array(dense_samples([tuple(p) for p in route], 7.0)) + rng.normal(0.0, 6.0, (1, 2))
    track = track + rng.normal(0.0, 3.0, track.shape)
    f0 = fid.path_fidelity(route_of(route), track)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])

    def move(p):
        return np.asarray(p) @ rot.T + np.asarray(shift)

    for f in (fid.path_fidelity(route_of(move(route)), move(track)),
              fid.path_fidelity(route_of(route), track[::-1])):
        assert f.excursion_m == pytest.approx(f0.excursion_m, rel=1e-6, abs=1e-6)
        np.testing.assert_allclose([w.distance_m for w in f.waypoints], [w.distance_m for w in f0.waypoints],
                                   rtol=1e-6, atol=1e-6)
        # a midpoint exactly on a bin edge or the 10 m line may fall either way after rounding
        assert all(abs(a.bins_followed - b.bins_followed) <= 1 for a, b in zip(f.legs, f0.legs))


# --------------------------------------------------------------------------- pairs without a tree

def _tree_pairs(X, Y, r):
    """The oracle: scipy's k-d trees, as _segment_pairs used them for every input."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(X).sparse_distance_matrix(cKDTree(Y), r, output_type="ndarray")
    return set(zip(pairs["i"].tolist(), pairs["j"].tolist()))


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), m=st.integers(1, 60),
       r=st.floats(0.1, 600.0), on_circle=st.booleans())
def test_pairs_within_are_the_k_d_trees_pairs(seed, n, m, r, on_circle):
    """The all-pairs search that spares a small mission's fidelity the import of scipy.spatial
    finds the trees' pairs, or gives way to them (None) where a pair lies at ``r`` to rounding."""
    rng = np.random.default_rng(seed)
    X, Y = rng.uniform(-500, 500, (n, 2)), rng.uniform(-500, 500, (m, 2))
    if on_circle:  # some pairs exactly r apart along an axis: ties the trees settle their way
        k = min(n, m)
        Y[:k] = X[:k] + np.column_stack([np.full(k, r), np.zeros(k)])
    got = fid._pairs_within(X, Y, r)
    if got is None:
        d = np.hypot(X[:, None, 0] - Y[None, :, 0], X[:, None, 1] - Y[None, :, 1])
        assert np.any(np.abs(d - r) <= 1e-6 * r)  # only for a pair at r
        return
    assert set(zip(got[0].tolist(), got[1].tolist())) == _tree_pairs(X, Y, r)


def test_segment_pairs_same_with_and_without_the_trees(monkeypatch):
    """_segment_pairs on a noisy path along random legs: the same pairs by the all-pairs
    search as by the trees (forced)."""
    rng = np.random.default_rng(5)
    legs = np.cumsum(rng.uniform(-400, 400, (12, 2)), axis=0)
    path = np.repeat(legs, 20, axis=0)[:-19] + rng.normal(0, 3, (12 * 20 - 19, 2))
    path = np.vstack([legs[0], path, legs[-1]])
    small = fid._segment_pairs(path[:-1], path[1:], legs[:-1], legs[1:], 10.0)
    monkeypatch.setattr(fid, "_BRUTE_PIECE_PAIRS", 0)  # the trees, as for a large input
    tree = fid._segment_pairs(path[:-1], path[1:], legs[:-1], legs[1:], 10.0)
    assert small[0].size > 0
    assert np.array_equal(small[0], tree[0]) and np.array_equal(small[1], tree[1])


# ------------------------------------------------------------------ forever DO_JUMP connectors

def _forever_lap(n_lap=4, side_m=700.0, seed=0):
    """Home, a takeoff, a square lap of ``n_lap`` waypoints flown again forever by a DO_JUMP to
    its first, then a waypoint after the jump (never flown)."""
    from uavspline.mission.model import DO_JUMP, NAV_TAKEOFF

    f0 = LocalFrame(-35.363262, 149.165237)
    rng = np.random.default_rng(seed)
    corners = np.array([[0.0, 300.0], [side_m, 300.0], [side_m, 300.0 + side_m], [0.0, 300.0 + side_m]])[:n_lap]
    corners = corners + rng.uniform(-60.0, 60.0, corners.shape)
    lat, lon, _ = f0.enu_to_geodetic(corners[:, 0], corners[:, 1])
    items = [MissionItem(0, 16, 0, lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0),
             MissionItem(0, NAV_TAKEOFF, 3, param1=15.0, alt_m=100.0)]
    items += [MissionItem(0, 16, 3, lat_deg=float(a), lon_deg=float(b), alt_m=100.0) for a, b in zip(lat, lon)]
    items.append(MissionItem(0, DO_JUMP, 0, param1=2.0, param2=-1.0))
    items.append(MissionItem(0, 16, 3, lat_deg=float(lat[0]), lon_deg=float(lon[0]), alt_m=100.0))
    return Mission.from_items(items), f0


@pytest.mark.parametrize("seed", range(4))
def test_the_connector_of_a_forever_jump_is_found_on_the_items_and_stands_for_the_jump_leg(seed):
    import uavspline
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.limits import Limits

    m, _ = _forever_lap(seed=seed)
    res = uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME), place=False)
    # the pipeline's own record of the connector's dense waypoints (output seqs) ...
    (rec,) = [r for r in res.runs if r.run.before is not None]
    # ... is what the items alone say
    (found,) = fid.jump_connector_items(m, res.mission)
    assert list(found[0]) == list(rec.dense_seqs) and len(found[0]) >= 3
    assert res.mission.items[found[2]].seq == int(res.mission.items[[it.command for it in res.mission.items].index(177)].param1)
    # the planned route leaves the connector out, as the drawn route leaves the jump leg out:
    # its length is the route without those items
    frame = fid.fidelity_frame(m)
    full = fid.drawn_route(res.mission, frame)
    keep = ~np.isin(full.item_index, list(found[0]))
    rep = fid.mission_fidelity(m, res.mission, frame)
    want = float(np.hypot(*np.diff(full.points_en[keep], axis=0).T).sum())
    assert rep.planned_length_m == pytest.approx(want, rel=1e-12)
    # the excursion covers the connector, measured from the drawn legs and its jump leg
    b = res.mission.items
    seq = [found[1], *found[0], found[2]]
    e, n, _ = frame.geodetic_to_enu([b[k].lat_deg for k in seq], [b[k].lon_deg for k in seq], 0.0)
    C = fid.resample_polyline(np.column_stack([e, n]), 1.0)
    drawn = fid.drawn_route(m, frame).points_en
    lines = [drawn, C[[0, -1]]]
    d = np.min([_brute_distance(C, L) for L in lines], axis=0)
    assert rep.excursion_m >= d.max() - 1e-6


def _brute_distance(Q, P):
    """Distance of every point of Q to the polyline P, by every segment (the reference)."""
    out = np.full(len(Q), np.inf)
    for a, b in zip(P[:-1], P[1:]):
        ab = b - a
        t = np.clip(((Q - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        out = np.minimum(out, np.hypot(*(a + t[:, None] * ab - Q).T))
    return out


def test_a_mission_without_connectors_has_none():
    m, _ = _forever_lap()
    assert fid.jump_connector_items(m, m) == []


def test_a_connector_whose_jump_names_a_do_item_ends_at_the_waypoint_the_jump_reaches():
    # param1 names the DO item before the loop's first waypoint: ArduPlane runs it and flies on to
    # that waypoint, the connector's end. Scored as ending at the DO item (lat/lon 0, 0) the
    # excursion was measured to a point ~10,000 km away
    import uavspline
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.limits import Limits
    from uavspline.mission.model import DO_CHANGE_SPEED, DO_JUMP

    f0 = LocalFrame(-35.363262, 149.165237)

    def wp(e, n, cmd=16):
        la, lo, _ = f0.enu_to_geodetic([e], [n], 0.0)
        return MissionItem(0, cmd, 3, lat_deg=float(la[0]), lon_deg=float(lo[0]), alt_m=100.0)

    def mission(target):
        return Mission.from_items([MissionItem(0, 16, 0, lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0),
                                   MissionItem(0, 22, 3, param1=15.0, alt_m=50.0), wp(400.0, 0.0),
                                   MissionItem(0, DO_CHANGE_SPEED, 0, param1=1.0, param2=20.0),
                                   wp(800.0, 0.0), wp(800.0, 400.0), wp(400.0, 400.0), wp(0.0, 500.0),
                                   MissionItem(0, DO_JUMP, 0, param1=float(target), param2=-1.0)])
    lim = Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME)
    via_do, direct = mission(3), mission(4)
    res_do, res_direct = uavspline.smooth_mission(via_do, lim), uavspline.smooth_mission(direct, lim)
    ((_, _, t),) = fid.jump_connector_items(via_do, res_do.mission)
    assert res_do.mission.items[t].command == 16
    a = fid.mission_fidelity(via_do, res_do.mission)
    b = fid.mission_fidelity(direct, res_direct.mission)
    assert a.excursion_m == pytest.approx(b.excursion_m, abs=1e-6) and a.excursion_m < 500.0
