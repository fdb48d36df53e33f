"""The fidelity turns (uavspline.geometry.turnplan, uavspline.geometry.arcs), checked on the planned path.

Oracles: scipy's BSpline derivatives on the assembled curve (tests/oracle.py) for the curvature
bound, and the fidelity measures of :mod:`uavspline.mission.fidelity` (another implementation of the
team's fidelity.md) for how well the planned path keeps to the drawn legs: the closest
approach to every waypoint, the excursion, the length ratio and the share of every long leg
followed along its line. Hypothesis draws corners, hairpins, narrow circuits and lane patterns.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from oracle import curvature_scipy, max_curvature_scipy
from uavspline import turnplan
from uavspline.geometry.arcs import PEAK_FACTOR, PathBuilder, spline_on_plan
from uavspline.mission.fidelity import DrawnRoute, path_fidelity
from uavspline.geometry.path import build_run_path

R_TURN = 49.4  # 1 / k_max: 22 m/s at 45 degrees of bank
K = 1.0 / R_TURN
R_PLAN = PEAK_FACTOR * R_TURN
K_V = 0.01
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def planned(P, **kw):
    """The run's path (build_run_path, fidelity turns): its horizontal spline and its samples."""
    P = np.asarray(P, dtype=float)
    path = build_run_path(np.column_stack([P, np.full(len(P), 100.0)]), K, K_V, turns="fidelity", **kw)
    C = np.column_stack([path.samples.east_m, path.samples.north_m])
    return path, C


def fidelity(P, C, length_m):
    P = np.asarray(P, dtype=float)
    drawn = DrawnRoute(P, np.arange(len(P)), np.arange(len(P)), np.full(len(P), 16), False)
    return path_fidelity(drawn, C, planned_length_m=length_m, turn_radius_m=R_TURN)


def check_bound(path):
    sp = path.horizontal.spline
    assert max_curvature_scipy(sp) <= K * (1 + 1e-6)


def corner(turn_deg, a_m, b_m):
    t = math.radians(turn_deg)
    return np.array([[-a_m, 0.0], [0.0, 0.0], [b_m * math.cos(t), b_m * math.sin(t)]])


def planned_corner(turn_deg, a_r, b_r):
    """A corner of legs a_r, b_r turn radii planned: its points, path, samples and fidelity
    (the curvature bound checked on the way)."""
    P = corner(turn_deg, a_r * R_TURN, b_r * R_TURN)
    path, C = planned(P)
    check_bound(path)
    return P, path, C, fidelity(P, C, path.length_m)


# ------------------------------------------------------------------ the spline on a plan

@SETTINGS
@given(st.lists(st.tuples(st.floats(0.0, 6.0), st.floats(-350.0, 350.0)), min_size=1, max_size=6))
def test_the_spline_on_any_plan_keeps_the_bound_and_the_plans_ends(pieces):
    b = PathBuilder((0.0, 0.0), 0.3)
    b.straight(2.0 * R_PLAN * math.radians(15.0))
    for straight, sweep in pieces:
        b.straight(straight * R_PLAN)
        b.arc(math.radians(sweep), R_PLAN)
    b.straight(2.0 * R_PLAN * math.radians(15.0))
    plan = b.build([0.0, b.s])
    res = spline_on_plan(plan, K)
    assert max_curvature_scipy(res.spline) <= K * (1 + 1e-6)
    np.testing.assert_allclose(res.spline(0.0), plan.at([0.0])[0], atol=1e-6)
    np.testing.assert_allclose(res.spline(1.0), plan.at([plan.length_m])[0], atol=1e-6)
    # the curve runs on the plan: within 2 % of a radius of it everywhere
    C = res.spline(np.linspace(0.0, 1.0, 20001))
    Q = plan.sample(0.5)
    from scipy.spatial import cKDTree
    assert cKDTree(Q).query(C)[0].max() <= 0.02 * R_PLAN + 0.3


def test_a_turn_is_flown_at_the_planned_radius_not_twice_it():
    # the midpoint construction has zero curvature at every leg midpoint; on the arcs' spline
    # the curvature along the steady part of a turn stays within 15 % of the bound
    b = PathBuilder((0.0, 0.0), 0.0)
    b.straight(300.0)
    b.arc(math.radians(270.0), R_PLAN)
    b.straight(300.0)
    res = spline_on_plan(b.build([0.0, b.s]), K)
    u = np.linspace(0.0, 1.0, 40001)
    P = res.spline(u)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P, axis=0).T))])
    arc0, arc1 = 300.0, 300.0 + math.radians(270.0) * R_PLAN
    step = R_PLAN * math.radians(15.0)
    steady = (s > arc0 + 2 * step) & (s < arc1 - 2 * step)
    k = np.abs(curvature_scipy(res.spline, u[steady]))
    assert k.min() >= 0.85 * K and k.max() <= K * (1 + 1e-6)
    assert np.mean(k) >= 0.95 * K


# ------------------------------------------------------------------ corners

@SETTINGS
@given(st.floats(3.0, 178.0), st.sampled_from([-1.0, 1.0]), st.floats(8.0, 20.0), st.floats(8.0, 20.0))
def test_a_corner_keeps_to_its_legs(turn_deg, sign, a, b):
    P, path, C, f = planned_corner(sign * turn_deg, a, b)
    assert f.worst_waypoint.distance_m <= turnplan.PASS_M
    # a sharp corner's loop stays within the bulb's bound (a hairpin's loop beyond its waypoint
    # reached two planned turn radii from the incoming leg)
    assert f.excursion_m <= turnplan.BULB_EXCURSION_TURN_RADII * R_PLAN + 1.0
    assert f.length_ratio <= 1.4
    assert min(g.share for g in f.legs) >= 0.4


#: Where a planned path may pass a drawn waypoint: the pass distance less the flight margin,
#: plus the spline's own distance from the plan (about a metre).
FLOWN_PASS_PLAN_M = turnplan.PASS_M - turnplan.PASS_FLIGHT_MARGIN_M + 1.5


@pytest.mark.parametrize("turn_deg", [90.0, 120.0])
def test_the_full_flight_margin_where_both_turns_of_a_leg_still_fit(turn_deg):
    # a zig-zag: two sharp corners turning opposite ways, the leg between them just long enough
    # for both tight turns planned with the full margin. One turn takes more than half of it
    # (a tight turn leaves late and rejoins far), which alone used to drop to the smaller margin
    # (CMAC-grid's bottom corners: planned 12 m away, flown 18.7 m in SITL)
    a = math.radians(turn_deg)
    R = R_PLAN
    inside = R * math.radians(turnplan.STEP_DEG) ** 2 / 6.0 * 1.25
    d = turnplan.PASS_M - inside - turnplan.PASS_FLIGHT_MARGIN_M
    _, _, n_in, n_out = turnplan._corner_turns(np.array([a]), np.array([a / 2]),
                                                 np.array([R * (1 / math.cos(a / 2) - 1)]), np.array([d]), R)
    base = 1.05 * float(n_in[0] + n_out[0])
    assert max(n_in[0], n_out[0]) > 0.5 * base  # the old rule's case
    h = np.array([math.cos(a), math.sin(a)])
    P = np.array([[-1000.0, 0.0], [0.0, 0.0], base * h, base * h + [1000.0, 0.0]])
    path, C = planned(P)
    check_bound(path)
    for k in (1, 2):
        assert float(np.min(np.hypot(*(C - P[k]).T))) <= FLOWN_PASS_PLAN_M


@pytest.mark.parametrize("turn_deg", [20.0, 50.0, 60.0])
def test_a_gentle_corner_is_flown_inside_within_the_pass_distance(turn_deg):
    P = corner(turn_deg, 600.0, 600.0)
    path, C = planned(P)
    d = float(np.min(np.hypot(*(C - P[1]).T)))
    expected = R_PLAN * (1.0 / math.cos(math.radians(turn_deg) / 2) - 1.0)
    # inside: no point of the path beyond the corner's bisector on the outside
    assert d <= turnplan.PASS_M and d == pytest.approx(expected, abs=1.5)
    assert np.all(C[:, 0] <= 1e-6 + np.max(C[:, 0]))


def test_param2_asks_for_a_closer_pass():
    P = corner(50.0, 600.0, 600.0)
    _, C = planned(P)
    assert np.min(np.hypot(*(C - P[1]).T)) > 5.0
    _, C = planned(P, pass_m=[15.0, 5.0, 15.0])
    assert np.min(np.hypot(*(C - P[1]).T)) <= 5.0


@pytest.mark.parametrize("turn_deg", [90.0, 135.0, 179.0])
def test_a_sharp_corner_is_passed_close_and_turned_tight_rejoining_early(turn_deg, monkeypatch):
    # (a hairpin is a bulb by default: the tight loop is what BULB_EXCURSION_TURN_RADII None keeps)
    monkeypatch.setattr(turnplan, "BULB_EXCURSION_TURN_RADII", None)
    P = corner(turn_deg, 800.0, 800.0)
    path, C = planned(P)
    check_bound(path)
    d_plan = turnplan.PASS_M - turnplan.PASS_FLIGHT_MARGIN_M
    d = float(np.min(np.hypot(*(C - P[1]).T)))
    # passed within the pass distance less the flight's margin, not through the waypoint (the
    # spline runs within a metre or so of the plan)
    assert d_plan - 2.0 <= d <= d_plan + 1.5
    _, _, rejoin_beyond = turnplan._beyond_geometry(np.array([1.0, 0.0]), (P[2] - P[1]) / 800.0, R_PLAN)
    u = (P[2] - P[1]) / 800.0
    n = np.array([-u[1], u[0]])
    after = C[int(np.argmin(np.hypot(*(C - P[1]).T))):]  # the path from the corner on
    along = (after - P[1]) @ u
    off = np.abs((after - P[1]) @ n)
    # on the outgoing leg's line before a turn through the waypoint would be (plus the
    # spline's ramp of a step or two)
    late = along > rejoin_beyond + 3 * R_PLAN * math.radians(15.0)
    assert late.any() and np.all(off[late & (along < 790.0)] < 0.5)
    # and it leaves the legs by at most a turn radius (a hairpin: two)
    assert off.max() <= 2.0 * R_PLAN


@SETTINGS
@given(st.floats(150.0, 179.9), st.sampled_from([-1.0, 1.0]), st.floats(8.0, 20.0), st.floats(8.0, 20.0))
def test_a_corner_too_sharp_for_a_loop_close_to_its_legs_is_turned_about_its_waypoint(turn_deg, sign, a, b):
    # the loop beyond a sharp corner's waypoint leaves its legs by 1.7 (150 deg) to 2 (a
    # hairpin) turn radii; the bulb swings out first and turns about the waypoint
    P, path, C, f = planned_corner(sign * turn_deg, a, b)
    cap = turnplan.BULB_EXCURSION_TURN_RADII * R_PLAN
    assert f.excursion_m <= cap + 1.0  # the spline runs within a metre of the plan
    # through its waypoint (a tight turn passes it the flight margin inside the pass distance)
    assert f.worst_waypoint.distance_m <= 1.5
    # every leg keeps at least half its length flown along its line
    assert min(g.share for g in f.legs) >= turnplan._BULB_SHARE
    # and the plan it replaces went further out: the loop beyond the waypoint
    loop = turnplan._tight_points(P[1], np.array([1.0, 0.0]), (P[2] - P[1]) / (b * R_TURN),
                                  math.radians(sign * turn_deg), *_tight_beta_x(turn_deg), R_PLAN)
    assert float(turnplan._polyline_distance(loop, P).max()) > cap


@SETTINGS
@given(st.floats(0.0, 1.0), st.floats(0.0, 0.3))
def test_no_corner_below_the_bulbs_turn_leaves_its_legs_by_more_than_the_bound(f, d_r):
    # plan_run checks only corners turning at least _bulb_min_turn_rad for a bulb: a tight turn
    # of less, passing its waypoint at any distance d, stays within the bound (dense sampling
    # of its two arcs, flown with the PathBuilder)
    cap = turnplan.BULB_EXCURSION_TURN_RADII
    a = 0.5 + f * (turnplan._bulb_min_turn_rad(cap) - 0.5)
    R = 100.0
    d = d_r * R
    x = math.sqrt(d * d + 2 * R * d)
    cb = (x * math.sin(a) / R + 1 + math.cos(a)) / 2
    if not -1.0 <= cb <= 1.0 or x > R * math.tan(a / 2):
        return  # a fillet
    beta = math.acos(cb)
    b = PathBuilder(np.array([-x, 0.0]), 0.0)
    b.arc(a + beta, R)
    b.arc(-beta, R)
    pts = b.build(np.zeros(2)).sample(0.5)
    legs = np.array([[-20 * R, 0.0], [0.0, 0.0], [20 * R * math.cos(a), 20 * R * math.sin(a)]])
    assert float(turnplan._polyline_distance(pts, legs).max()) <= cap * R


def _tight_beta_x(turn_deg):
    """A tight turn's return arc and where it starts (its closed form, module docstring)."""
    d = turnplan.PASS_M - turnplan.PASS_FLIGHT_MARGIN_M
    x = math.sqrt(d * d + 2 * R_PLAN * d)
    a = math.radians(turn_deg)
    return math.acos((x * math.sin(a) / R_PLAN + 1 + math.cos(a)) / 2), x


#: The stand-in star (benchmarks/stand_in_missions.py): a takeoff, the climb-out to its top
#: point, then round its five points (856 m legs); the first corner turns 162 degrees, the
#: others 144.
STAR = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t-35.3632620\t149.1652370\t584.0\t1
1\t0\t3\t22\t15\t0\t0\t0\t0\t0\t50\t1
2\t0\t3\t16\t0\t0\t0\t0\t-35.3565247\t149.1652370\t100.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t-35.3638374\t149.1681506\t100.0\t1
4\t0\t3\t16\t0\t0\t0\t0\t-35.3593179\t149.1605226\t100.0\t1
5\t0\t3\t16\t0\t0\t0\t0\t-35.3593179\t149.1699514\t100.0\t1
6\t0\t3\t16\t0\t0\t0\t0\t-35.3638374\t149.1623234\t100.0\t1
7\t0\t3\t16\t0\t0\t0\t0\t-35.3565247\t149.1652370\t100.0\t1
8\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


def test_a_stars_bulbs_share_its_legs_between_them(tmp_path, monkeypatch):
    # every corner of the star is sharp enough for a bulb. The first, after the climb-out,
    # cannot take much of the leg before it, so it takes 1.6 turn radii of the one after;
    # chosen corner by corner without counting what the corner at a leg's other end takes, the
    # next bulb takes 2.6 radii of that leg too: 43 % flown (31 % with an earlier tie-break)
    from uavspline import Limits, read_mission, smooth_mission
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.fidelity import mission_fidelity

    path = tmp_path / "star.waypoints"
    path.write_text(STAR)
    limits = Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME)

    def fly():
        m = read_mission(str(path))
        r = smooth_mission(m, limits, max_items=0)
        return mission_fidelity(m, r.mission, r.frame), r.report["limits"]["turn_radius_m"]

    f, R = fly()
    assert f.excursion_m <= turnplan.BULB_EXCURSION_TURN_RADII * R + 5.0  # placement: a few metres
    assert f.worst_leg.share >= turnplan._BULB_SHARE
    monkeypatch.setattr(turnplan, "_BULB_SHARE_COST", 0.0)
    assert fly()[0].worst_leg.share < turnplan._BULB_SHARE


@SETTINGS
@given(st.floats(20.0, 179.5), st.floats(0.0, 14.0), st.sampled_from([-1.0, 1.0]))
def test_the_tight_turn_closed_form_lands_on_the_outgoing_leg(turn_deg, d_m, sign):
    # independent of the closed form: fly its two arcs with the PathBuilder from x before the
    # corner and check the end pose lies on the outgoing leg, along it, and that the closest
    # approach to the corner (dense sampling) is d
    R = 100.0
    a = math.radians(turn_deg)
    x = math.sqrt(d_m * d_m + 2 * R * d_m)
    cb = (x * math.sin(a) / R + 1 + math.cos(a)) / 2
    if not -1.0 <= cb <= 1.0 or x > R * math.tan(a / 2):
        return  # a fillet passes closer than d: no tight turn
    beta = math.acos(cb)
    b = PathBuilder(np.array([-x - 50.0, 0.0]), 0.0)
    b.straight(50.0)
    b.arc(sign * (a + beta), R)
    b.arc(-sign * beta, R)
    out = np.array([math.cos(a), sign * math.sin(a)])
    assert abs(out[0] * b.p[1] - out[1] * b.p[0]) < 1e-6 * R
    assert math.cos(b.h - sign * a) == pytest.approx(1.0, abs=1e-9)
    rejoin = R * (2 * math.sin(beta) + math.sin(a)) - x * math.cos(a)
    assert float(b.p @ out) == pytest.approx(rejoin, abs=1e-6 * R)
    pts = b.build(np.zeros(2)).sample(0.05)
    assert float(np.min(np.hypot(*pts.T))) == pytest.approx(d_m, abs=0.03)


# ------------------------------------------------------------------ circuits and lanes

@SETTINGS
@given(st.floats(1.4, 2.0), st.floats(6.0, 12.0))
def test_a_narrow_circuit_is_flown_as_a_racetrack_close_to_its_legs(width, length):
    W, L = width * R_TURN, length * R_TURN
    P = np.array([[-L / 2, 0.0], [L / 2, 0.0], [L / 2, W], [-L / 2, W], [-L / 2, 0.0], [0.0, 0.0]])
    path, C = planned(P)
    check_bound(path)
    f = fidelity(P, C, path.length_m)
    # the racetrack passes its corners with the flight margin, as a single corner does
    assert f.worst_waypoint.distance_m <= FLOWN_PASS_PLAN_M
    assert f.excursion_m <= 2.1 * R_TURN
    assert min(g.share for g in f.legs) >= 0.4


def planned_lanes(order, S, L, rot):
    """Lanes L long across +y, S apart, flown in ``order`` (lane indices) up and down, turned
    by ``rot`` (rad) and planned: points, path, samples, fidelity (bound checked)."""
    pts = []
    for m, k in enumerate(order):
        ends = [(0.0, k * S), (L, k * S)]
        pts += ends if m % 2 == 0 else ends[::-1]
    c, s = math.cos(rot), math.sin(rot)
    P = np.array(pts) @ np.array([[c, s], [-s, c]])
    path, C = planned(P)
    check_bound(path)
    return P, path, C, fidelity(P, C, path.length_m)


@SETTINGS
@given(st.integers(3, 6), st.floats(0.8, 4.0), st.floats(6.0, 12.0), st.floats(0.0, 6.3))
def test_survey_lanes_are_flown_end_to_end_with_the_turns_outside(n_lanes, spacing, length, rot):
    # lanes: the connectors at most 0.7 of the lanes (turnplan.LANE_CONNECTOR_FRACTION)
    S, L = min(spacing, 0.7 * length) * R_TURN, length * R_TURN
    P, path, C, f = planned_lanes(range(n_lanes), S, L, rot)
    c, s = math.cos(rot), math.sin(rot)
    assert f.worst_waypoint.distance_m <= 2.0
    lanes = [g for g in f.legs if g.length_m >= 0.99 * L]
    assert len(lanes) == n_lanes and min(g.share for g in lanes) >= 0.9
    # the turns outside the area: nothing of the path between two lanes' ends inside it
    # but the lanes themselves
    local = (C - P[0]) @ np.array([[c, -s], [s, c]])
    inside = (local[:, 0] > 1.0) & (local[:, 0] < L - 1.0)
    assert np.all(np.min(np.abs(local[inside, 1][:, None] - S * np.arange(n_lanes)[None, :]), axis=1) <= 1.0)


@SETTINGS
@given(st.integers(4, 8), st.floats(0.4, 1.0), st.floats(4.5, 8.0), st.floats(0.0, 6.3))
@example(n_lanes=24, spacing=0.3, length=6.0, rot=0.4)  # a jump of 12 lanes, 15 m apart (review)
def test_lanes_flown_interleaved_are_lanes_too(n_lanes, spacing, length, rot):
    # a survey flown in a racetrack order (what --lane-order shortest gives lanes closer than a
    # turn: 0, h, 1, h + 1, ...): consecutive U-turns point opposite ways like a circuit's, but
    # onto new lines. Taken for a circuit, survey60's lanes were joined late: 79-81 % planned
    # (the connectors, up to h spacings, at most 0.7 of the lanes: turnplan.LANE_CONNECTOR_FRACTION)
    h = (n_lanes + 1) // 2
    S, L = min(spacing, 0.7 * length / h) * R_TURN, length * R_TURN
    order = [k for pair in zip(range(h), range(h, n_lanes)) for k in pair] + ([h - 1] if n_lanes % 2 else [])
    P, path, C, f = planned_lanes(order, S, L, rot)
    lanes = [g for g in f.legs if abs(g.length_m - L) < 1e-6 * L]
    assert len(lanes) == n_lanes and min(g.share for g in lanes) >= 0.9, [round(g.share, 2) for g in lanes]


def test_a_circuit_is_not_taken_for_lanes():
    # out along one line and back along the other, twice round: its U-turns point opposite ways
    # back onto the lines already flown (racetracks, not lane ends)
    L, W = 8.0 * R_TURN, 0.8 * R_TURN
    P = np.array([(0.0, 0.0), (L, 0.0), (L, W), (0.0, W), (0.0, 0.0), (L, 0.0), (L, W), (0.0, W)])
    tau = turnplan.corner_kinds(P, R_PLAN, np.full(len(P), turnplan.PASS_M))[0]
    assert turnplan._lanes(P, tau, R_PLAN) == []


def _two_lane_blocks(n_a: int, n_b: int, S: float, L: float) -> np.ndarray:
    """n_a lanes L long, S apart, across +y, then a transfer along the lanes' ends back past the
    first lane, and n_b lanes from there across -y."""
    pts = []
    for i in range(n_a):
        ends = [(0.0, i * S), (L, i * S)]
        pts += ends if i % 2 == 0 else ends[::-1]
    x_end = pts[-1][0]
    for k in range(n_b):
        ends = [(x_end, -(k + 1) * S), (L - x_end, -(k + 1) * S)]
        pts += ends if k % 2 == 0 else ends[::-1]
    return np.array(pts)


@SETTINGS
@given(st.integers(3, 4), st.integers(3, 4), st.floats(1.2, 2.5), st.floats(4.5, 6.0), st.floats(0.0, 6.3))
def test_a_lane_after_a_long_transfer_is_entered_along_its_line_too(n_a, n_b, spacing, length, rot):
    # CMAC-grid's pattern: a block of lanes, then a transfer along the lanes' ends, longer than
    # a connector, back past the first lane, and a second block from there the other way (three
    # lanes at least: a geometric set needs them, turnplan._lanes)
    S, L = spacing * R_TURN, length * R_TURN
    c, s = math.cos(rot), math.sin(rot)
    P = _two_lane_blocks(n_a, n_b, S, L) @ np.array([[c, s], [-s, c]])
    path, C = planned(P)
    check_bound(path)
    f = fidelity(P, C, path.length_m)
    assert f.worst_waypoint.distance_m <= FLOWN_PASS_PLAN_M  # the lane ends: corners, not lane joins
    # (the transfer, leg 2 n_a - 1, is as long as a lane where it spans three spacings)
    lanes = [g for g in f.legs if abs(g.length_m - L) < 1e-6 * L and g.from_seq != 2 * n_a - 1]
    assert len(lanes) == n_a + n_b and min(g.share for g in lanes) >= 0.9, [round(g.share, 2) for g in lanes]


def test_a_lane_after_a_transfer_too_short_for_both_turns_has_its_whole_lead_in():
    # the transfer (210 m) cannot hold the turn off the last lane and the one onto the next
    # (2.7 R each): one grouped turn, ending on the lane's line a whole lead-in before it
    S, L, n = 70.0, 4.5 * R_TURN, 3
    P = _two_lane_blocks(n, n, S, L)
    path, C = planned(P)
    start, u = P[2 * n], (P[2 * n + 1] - P[2 * n]) / L
    behind = start[None, :] - np.linspace(0.0, turnplan.LEAD_IN_TURN_RADII * R_PLAN * 0.95, 20)[:, None] * u
    from uavspline.mission.fidelity import distance_to_polyline

    d = distance_to_polyline(behind, C)
    assert d.max() <= 1.0, d.round(1)


@pytest.mark.parametrize("turn_deg", [80.0, 120.0])
def test_the_first_turn_after_a_takeoff_is_planned_for_the_takeoffs_speed(turn_deg):
    # the climb-out (estimated 9 R) ends just before the first corner: its turn at the radius
    # of TAKEOFF_SPEED_RATIO times the speed; a first corner far beyond the climb-out keeps R
    t = math.radians(turn_deg)
    wide = R_PLAN * turnplan.TAKEOFF_SPEED_RATIO ** 2
    for leg_r, climb_r, radius in ((8.0, 9.0, wide), (20.0, 3.0, R_PLAN)):
        a = leg_r * R_TURN
        P = [(0.0, 0.0), (a, 0.0), (a + 12 * R_TURN * math.cos(t), 12 * R_TURN * math.sin(t))]
        path, _ = planned(P, start_straight_m=climb_r * R_TURN)
        k = max_curvature_scipy(path.horizontal.spline)
        assert 1.0 / radius * 0.97 <= k <= 1.0 / radius * 1.06, (leg_r, 1.0 / k, radius)


def test_a_first_turn_too_wide_for_its_legs_leaves_the_plan_as_the_cruise_radius_makes_it(monkeypatch):
    # at the takeoff's radius the first corner needs more of the 148 m second leg than it has:
    # the corners are grouped and the grouped turn flies at the cruise radius, so the plan is
    # exactly the cruise radius's (it was grouped and longer: review, 1050 vs 1039 m)
    P = np.array([[0.0, 0.0], [395.2, 0.0], [395.2, 148.2], [-32.6, 395.2]])
    wide = turnplan.plan_run(P, K, start_straight_m=9 * R_TURN)
    monkeypatch.setattr(turnplan, "TAKEOFF_SPEED_RATIO", 1.0)
    cruise = turnplan.plan_run(P, K, start_straight_m=9 * R_TURN)
    np.testing.assert_array_equal(wide.pieces, cruise.pieces)


def test_a_tight_out_and_back_is_flown_as_a_loop_through_both_waypoints():
    P = np.array([[0.0, 0.0], [0.0, 15.0], [0.0, 0.0]])
    path, C = planned(P)
    check_bound(path)
    # the plan goes through the far waypoint (at the heading the grouped turn's search picks);
    # the spline laid on the plan keeps within a couple of metres of it there
    assert np.min(np.hypot(*(C - P[1]).T)) <= 1.5


def _landing_pattern(base_r, final_r, turn1_deg, turn2_deg):
    """Downwind, a base leg of ``base_r`` turn radii and a final of ``final_r`` (a circuit's
    landing pattern), the corners turning ``turn1_deg`` and ``turn2_deg`` the same way."""
    t1, t2 = math.radians(turn1_deg), math.radians(turn1_deg + turn2_deg)
    a = np.array([0.0, 0.0])
    b = a + 8.0 * R_PLAN * np.array([1.0, 0.0])
    c = b + base_r * R_PLAN * np.array([math.cos(t1), math.sin(t1)])
    d = c + final_r * R_PLAN * np.array([math.cos(t2), math.sin(t2)])
    return np.array([a, b, c, d])


def _cost(f, length_m):
    """The grouped turn's cost, measured on a planned path: its length in planning radii plus 4
    per radius it leaves the drawn legs beyond two."""
    return length_m / R_PLAN + 4.0 * max(0.0, f.excursion_m / R_PLAN - 2.0)


@SETTINGS
@given(st.floats(0.8, 1.9), st.floats(1.2, 2.5), st.floats(70.0, 100.0), st.floats(70.0, 100.0))
def test_a_short_base_and_final_are_turned_through_their_waypoints_no_worse_than_before(base_r, final_r, t1, t2):
    # a base leg too short for two beyond turns and a final too short to rejoin: one grouped
    # turn through both corners, onto the final before the run's end. The search's candidates
    # include the old construction's (through each waypoint along its outgoing leg), so by
    # the cost it minimises (length, excursion beyond two radii; less the lead-in's bonus of at
    # most half a radius) it never does worse
    P = _landing_pattern(base_r, final_r, t1, t2)
    path, C = planned(P)
    check_bound(path)
    f = fidelity(P, C, path.length_m)
    assert f.worst_waypoint.distance_m <= turnplan.PASS_M + 1.0
    assert np.hypot(*(C[-1] - P[-1])) <= 1.0
    turnplan.GROUP_SEARCH = False
    try:
        path_old, C_old = planned(P)
    finally:
        turnplan.GROUP_SEARCH = True
    old = fidelity(P, C_old, path_old.length_m)
    assert _cost(f, path.length_m) <= _cost(old, path_old.length_m) + 0.6


def test_the_landing_pattern_of_flaps_keeps_closer_with_the_search(monkeypatch):
    # the base leg of ArduPilot's flaps circuit, scaled to the planning radius: the old
    # construction (through each waypoint along its outgoing leg) loops out 2.3 radii
    P = _landing_pattern(1.0, 1.5, 85.0, 80.0)
    path, C = planned(P)
    new = fidelity(P, C, path.length_m)
    monkeypatch.setattr(turnplan, "GROUP_SEARCH", False)
    path_old, C_old = planned(P)
    old = fidelity(P, C_old, path_old.length_m)
    assert old.excursion_m > 2.06 * R_PLAN
    assert new.excursion_m <= 2.06 * R_PLAN
    assert new.length_ratio < old.length_ratio
    assert new.worst_waypoint.distance_m <= FLOWN_PASS_PLAN_M


# ------------------------------------------------------------------ run ends

def test_a_run_ends_along_its_end_direction_and_starts_along_its_start_direction():
    P = np.array([[0.0, 0.0], [800.0, 0.0], [800.0, 800.0]])
    t0, t1 = np.array([0.0, 1.0]), np.array([-1.0, 0.0])
    path, C = planned(P, start_tangent=t0, end_tangent=t1)
    check_bound(path)
    sp = path.horizontal.spline
    d0, d1 = sp(0.0, 1), sp(1.0, 1)
    assert np.dot(d0 / np.hypot(*d0), t0) > 1 - 1e-9 and np.dot(d1 / np.hypot(*d1), t1) > 1 - 1e-9
    np.testing.assert_allclose(C[0], P[0], atol=1e-6)
    np.testing.assert_allclose(C[-1], P[-1], atol=1e-6)
    assert np.min(np.hypot(*(C - P[1]).T)) <= turnplan.PASS_M


def test_the_vectorised_plan_is_the_corner_by_corner_plan():
    rng = np.random.default_rng(7)
    for _ in range(100):
        n = int(rng.integers(3, 12))
        h = np.cumsum(rng.uniform(-np.radians(175), np.radians(175), n))
        L = rng.uniform(250, 800, n)
        P = np.vstack([[0, 0], np.column_stack([np.cumsum(L * np.cos(h)), np.cumsum(L * np.sin(h))])])
        a = turnplan.plan_run(P, K)
        try:
            turnplan._VECTORISED = False
            b = turnplan.plan_run(P, K)
        finally:
            turnplan._VECTORISED = True
        s = np.linspace(0.0, b.length_m, 3000)
        assert np.hypot(*(a.at(s) - b.at(s)).T).max() < 1e-6
        np.testing.assert_allclose(a.node_s_m, b.node_s_m, atol=1e-6)


# ------------------------------------------------------------------ after a takeoff

@pytest.mark.parametrize("overrun", [0.05, 0.3])
def test_a_climb_out_a_little_past_the_fillet_keeps_the_first_leg_flown_from_its_start(overrun):
    # the takeoff leg (climb-out straight from the origin) ends at the first waypoint, a 37 deg
    # corner whose fillet starts R tan(tau / 2) before it; the estimated climb-out runs past that
    # start by ``overrun`` times the distance to it. ArduPlane climbs out in ~0.55 of the estimate (SITL), so the
    # fillet is kept and the straight cut: the first leg is flown along its line from the
    # fillet's end (it was flown through along the climb-out, then an S-turn in the first leg)
    P = np.array([[0.0, 0.0], [-150.0, 200.0], [-150.0, 1200.0]])
    u0 = P[1] / np.hypot(*P[1])
    tau = math.acos(float(u0 @ np.array([0.0, 1.0])))
    start = np.hypot(*P[1]) - R_PLAN * math.tan(tau / 2)
    path, C = planned(P, start_tangent=u0, start_straight_m=start * (1.0 + overrun))
    check_bound(path)
    on_leg = C[:, 1] >= P[1, 1] + R_PLAN * math.tan(tau / 2) + 2.0
    assert np.max(np.abs(C[on_leg, 0] - P[1, 0])) <= 1.0
    assert float(np.min(np.hypot(*(C - P[1]).T))) <= turnplan.PASS_M


def test_a_climb_out_far_past_the_first_corner_still_flies_through_it():
    # an estimate 2.5 x past the fillet's start: the aircraft is still climbing at the corner,
    # the corner is flown through along the climb-out and turned beyond it
    P = np.array([[0.0, 0.0], [-150.0, 200.0], [-150.0, 1200.0]])
    u0 = P[1] / np.hypot(*P[1])
    path, C = planned(P, start_tangent=u0, start_straight_m=2.5 * np.hypot(*P[1]))
    check_bound(path)
    assert float(np.min(np.hypot(*(C - P[1]).T))) <= 1.0
    assert np.max(C[:, 0]) > P[1, 0] + 5.0 or np.min(C[:, 0]) < P[1, 0] - 5.0  # the turn beyond it


#: ArduPilot's quadplane-gyro-mission.txt (Tools/autotest/ArduPlane_Tests), verbatim.
QUADPLANE_GYRO = """QGC WPL 110
0\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-27.274439\t151.29006\t343.000000\t1
1\t0\t3\t84\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t10.000000\t1
2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-27.274801\t151.291724\t50.000000\t1
3\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-27.273847\t151.292076\t50.000000\t1
4\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-27.27305\t151.288882\t30.000000\t1
5\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-27.273975\t151.288543\t20.000000\t1
6\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-27.274185\t151.288958\t10.000000\t1
7\t0\t3\t85\t0.000000\t0.000000\t0.000000\t0.000000\t-27.274468\t151.290233\t10.000000\t1
"""


def test_a_cluster_of_short_legs_passes_every_waypoint_within_the_pass_distance(tmp_path):
    # quadplane-gyro at the product's 107 m: legs of 47-330 m before a VTOL landing, one grouped
    # turn through the last corners. A stray 5 m taken off the group end's pass distance left it
    # no candidate, and the fallback missed waypoint 6 by 47 m
    import uavspline
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.limits import Limits

    f = tmp_path / "quadplane-gyro.txt"
    f.write_text(QUADPLANE_GYRO)
    res = uavspline.smooth_mission(uavspline.read_mission(f), Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME))
    worst = max(res.fidelity.waypoints, key=lambda w: w.distance_m)
    assert worst.distance_m <= turnplan.PASS_M + res.report["tolerance_m"], worst


# ------------------------------------------------------------------ long legs inside grouped turns

def _follow_cost(f, length_m):
    """The search's cost with what it earns back for long legs flown along their line
    (turnplan._FOLLOW_GAIN per planning radius followed), measured on a planned path."""
    followed = sum(g.share * g.length_m for g in f.legs)
    return _cost(f, length_m) - turnplan._FOLLOW_GAIN * followed / R_PLAN


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from([0.7, 1.2, 4.2, 5.0, 7.0]), st.floats(60.0, 175.0),
                          st.sampled_from([-1.0, 1.0])), min_size=2, max_size=5),
       st.one_of(st.none(), st.floats(-math.pi, math.pi)))
def test_long_legs_inside_grouped_turns_never_cost_more_with_the_line_poses(legs, end_deg):
    # chains of short legs (shorter than a turn: grouped) and long ones (searched for a pose on
    # their line), the run ending along its last leg or along another direction (a jump target
    # or the first leg after a takeoff: the end turn groups the legs before it); the plan with
    # the legs' poses is kept only where, measured as the fidelity measure measures it, it costs
    # no more than the search without them
    h = 0.0
    P = [np.array([0.0, 0.0]), np.array([6.0 * R_PLAN, 0.0])]
    for L, turn_deg, sign in legs:
        h += sign * math.radians(turn_deg)
        P.append(P[-1] + L * R_PLAN * np.array([math.cos(h), math.sin(h)]))
    P = np.array(P)
    kw = {} if end_deg is None else {"end_tangent": np.array([math.cos(end_deg), math.sin(end_deg)])}
    path, C = planned(P, **kw)
    check_bound(path)
    f = fidelity(P, C, path.length_m)
    assert f.worst_waypoint.distance_m <= turnplan.PASS_M + 1.0
    min_m = turnplan._FOLLOW_MIN_M
    turnplan._FOLLOW_MIN_M = math.inf
    try:
        path_old, C_old = planned(P, **kw)
    finally:
        turnplan._FOLLOW_MIN_M = min_m
    old = fidelity(P, C_old, path_old.length_m)
    assert _follow_cost(f, path.length_m) <= _follow_cost(old, path_old.length_m) + 0.6


def test_a_loop_that_the_measure_would_not_count_is_not_flown(monkeypatch):
    # a run ending along a jump target's direction: the search, summing each edge's pieces
    # along the 305 m leg, credited itself three radii of leg for a loop (671 -> 797 m) that
    # the measure counts as one and a half; counted bin by bin the plan without it is kept
    P = np.array([[0.0, 0.0], [305.292, 0.0], [335.4461897437274, 27.34356802356419],
                  [143.8611570192547, -41.35011450956779]])
    end = np.array([-0.9800501276387035, -0.1987504649437606])
    path, C = planned(P, end_tangent=end)
    f = fidelity(P, C, path.length_m)
    monkeypatch.setattr(turnplan, "_FOLLOW_MIN_M", math.inf)
    path_old, C_old = planned(P, end_tangent=end)
    old = fidelity(P, C_old, path_old.length_m)
    assert path.length_m <= path_old.length_m + 1.0
    assert _follow_cost(f, path.length_m) <= _follow_cost(old, path_old.length_m) + 0.6


def test_a_grouped_waypoint_is_placed_where_its_own_edge_passes_it():
    # group 2..4 ending along a jump target's direction: leg 3 (400 m), flown along its line,
    # passes P[2] 2.7 m off after P[3]; P[2]'s closest point was looked for over the whole
    # group, landed after P[3]'s, and the ordering dragged P[3]'s onto it (49.5 m from P[3])
    R = 107.1
    P = np.array([[0.0, 0.0], [600.0, 0.0], [425.12577010845484, -677.8045468421107],
                  [448.4077804572652, -722.0532529714189], [243.48479705342783, -378.53240808297465]])
    end = np.array([-0.06903537519949149, -0.9976142124945221])
    plan = turnplan.plan_run(P, 1.0 / R, radius_m=R, end_tangent=end)
    d = np.hypot(*(plan.at(plan.node_s_m) - P).T)
    assert d.max() <= turnplan.PASS_M, d
    # and the altitude drawn at P[3] is flown where the path passes P[3]
    alt = np.array([100.0, 100.0, 100.0, 140.0, 140.0])
    path = build_run_path(np.column_stack([P, alt]), PEAK_FACTOR / R, 0.01, turns="fidelity", end_tangent=end)
    S = path.samples
    k = int(np.argmin(np.hypot(S.east_m - P[3, 0], S.north_m - P[3, 1])))
    assert abs(S.s_m[k] - path.s_vertex_m[3]) <= 20.0
    assert abs(S.alt_m[k] - 140.0) <= 1.0


def test_circuit_sharps_leg_after_its_jump_source_is_flown_along_its_line(monkeypatch):
    # circuit-sharp's 12 -> 14 (390 m): a grouped turn from its hairpin at 11-12 onto the
    # approach; without a pose on its line the search flew 7 % of it along the line
    from pathlib import Path

    from uavspline import read_mission, smooth_mission
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.fidelity import mission_fidelity
    from uavspline.mission.limits import Limits

    m = read_mission(Path(__file__).resolve().parents[1] / "missions" / "circuit-sharp.waypoints")
    limits = Limits(airspeed_m_s=22.0, navl1_period_s=15.0).with_airframe(DEFAULT_AIRFRAME)

    def shares():
        f = mission_fidelity(m, smooth_mission(m, limits).mission)
        return {(g.from_seq, g.to_seq): g.share for g in f.legs}, f

    now, f_now = shares()
    monkeypatch.setattr(turnplan, "_FOLLOW_MIN_M", math.inf)
    before, f_before = shares()
    assert before[(12, 14)] < 0.2
    assert now[(12, 14)] >= 0.9
    assert f_now.length_ratio <= f_before.length_ratio + 0.01
    assert f_now.excursion_m <= f_before.excursion_m + 1.0


@SETTINGS
@given(st.floats(60.0, 175.0), st.sampled_from([-1.0, 1.0]), st.floats(0.0, 0.7), st.floats(4.0, 9.0))
def test_the_searchs_followed_length_is_the_fidelity_measures(turn_deg, sign, f_join, L_r):
    # a turn from a leg's start onto its line part of the way along it: what the search counts
    # as flown along the line (turnplan._followed_m, on the edge's samples 0.1 R apart) agrees
    # with fidelity.leg_shares (5 m bins, the path split 2.5 m) within two bins and 5 %
    from uavspline.geometry.turns import dubins_points, dubins_shortest
    from uavspline.mission.fidelity import BIN_M, leg_shares

    L = L_r * R_PLAN
    a, u = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    h0 = sign * math.radians(turn_deg)
    q = a + f_join * L * u
    _, segs = dubins_shortest((a[0], a[1], h0), (q[0], q[1], 0.0), R_PLAN)
    pts = np.vstack([dubins_points((a[0], a[1], h0), segs, R_PLAN, 0.1 * R_PLAN), a + L * u])
    got = turnplan._followed_m(pts, a, u, L)
    _, bins, followed = leg_shares(pts, np.array([a, a + L * u]))
    want = float(followed[0]) * BIN_M
    assert abs(got - want) <= 2 * BIN_M + 0.05 * L, (got, want, bins)


@pytest.mark.parametrize("width_r, was_far", [(0.44, True), (0.8, True), (1.2, False)])
def test_a_u_turn_rolls_out_close_to_its_second_corner(width_r, was_far, monkeypatch):
    # ArduPlane overshoots a U-turn's roll-out by about 9 m (SITL, survey-short-lanes' lane
    # starts: planned 5-6 m, flown 14-15 m), so the racetrack passes its second corner within
    # the pass distance less RACETRACK_EXIT_MARGIN_M; its first keeps the corners' margin
    L, W = 8.0 * R_PLAN, width_r * R_PLAN
    P = np.array([[-L, 0.0], [0.0, 0.0], [0.0, W], [-L, W]])
    path, C = planned(P)
    check_bound(path)
    miss = [float(np.min(np.hypot(*(C - P[k]).T))) for k in (1, 2)]
    assert miss[1] <= turnplan.PASS_M - turnplan.RACETRACK_EXIT_MARGIN_M + 0.5, miss
    assert miss[0] <= FLOWN_PASS_PLAN_M, miss
    # without the exit's own bound the narrow ones rolled out as far as the first corner's margin
    monkeypatch.setattr(turnplan, "_RACETRACK_EXIT_COST", 0.0)
    _, C_old = planned(P)
    assert (float(np.min(np.hypot(*(C_old - P[2]).T))) > miss[1] + 1.0) == was_far
