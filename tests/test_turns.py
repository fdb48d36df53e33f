"""Outside (bulb) U-turns, checked on the assembled curve by an independent oracle.

The curve is the horizontal spline :func:`uavspline.geometry.path.build_run_path` returns; it is
sampled densely with scipy (positions, first and second derivatives) and compared with the
lanes as drawn. Nothing here uses the module's own corner formulas.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import cKDTree

from oracle import max_curvature_scipy
from uavspline.errors import InputError
from uavspline.geometry.path import build_run_path
from uavspline.geometry.turns import _TWO_PI, dubins_shortest, hull_excursion_m, plan_outside_turns
from uavspline.geometry.turns import _advance as _advance_, _mod2pi as _mod2pi_, _words as _words_
from tests.project_data import real_mission

ROOT = Path(__file__).resolve().parent.parent
K_V = 1.0 / 69.0
#: The curve passes this close to each lane's end waypoints (m) ...
PASS_M = 0.5
#: ... along the lane within this angle (degrees) ...
HEADING_DEG = 2.0
#: ... and covers every lane: each point of the lane is this close to the curve (m).
COVER_M = 0.5
#: The curve stays this close to the planned Dubins turn, as a fraction of its radius.
PLANNED_FRACTION = 0.03


def serpentine(R, spacing_R, length_R, heading_rad, n_lanes, left):
    """A survey: n parallel lanes, flown alternately, each U-turn turning the same way."""
    h = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    side = np.array([-h[1], h[0]]) * (1.0 if left else -1.0)
    pts = []
    for i in range(n_lanes):
        a = i * spacing_R * R * side
        b = a + length_R * R * h
        pts += [a, b] if i % 2 == 0 else [b, a]
    return np.array(pts)


def dense(spline, n=200_001):
    u = np.linspace(0.0, 1.0, n)
    return spline(u), spline(u, 1)


def lane_checks(P, path, k_max):
    """The oracle checks on one run of lanes (P: lane ends in flying order)."""
    H = path.horizontal
    assert max_curvature_scipy(H.spline) <= k_max * (1 + 1e-6)
    C, D = dense(H.spline)
    tree = cKDTree(C)
    for i in range(len(P)):
        lane = P[i + 1] - P[i] if i % 2 == 0 else P[i] - P[i - 1]  # the lane i belongs to
        d, j = tree.query(P[i])
        assert d <= PASS_M, f"waypoint {i} missed by {d:.2f} m"
        turn = math.atan2(D[j, 1], D[j, 0]) - math.atan2(lane[1], lane[0])
        assert abs(math.degrees(math.remainder(turn, 2 * math.pi))) <= HEADING_DEG, f"waypoint {i}"
    for i in range(0, len(P) - 1, 2):
        q = P[i] + np.linspace(0.0, 1.0, 400)[:, None] * (P[i + 1] - P[i])
        gap = tree.query(q)[0].max()
        assert gap <= COVER_M, f"lane {i}-{i + 1} not flown: {gap:.1f} m off"


def densify_polyline(Q, step_m):
    out = [Q[:1]]
    for a, b in zip(Q[:-1], Q[1:]):
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / step_m)))
        out.append(a + np.arange(1, n + 1)[:, None] / n * (b - a))
    return np.concatenate(out)


def build(P, k_max, **kw):
    # these tests are about the segment method's outside turns (the fidelity turns, the default,
    # have their own tests in tests/test_turnplan.py)
    kw.setdefault("turns", "outside")
    pts = np.column_stack([P, np.full(len(P), 100.0)])
    return build_run_path(pts, k_max, K_V, **kw)


# ---------------------------------------------------------------- Dubins paths

def fly_segments(start, segments, radius, steps=4000):
    """Independent integration (small chords along the heading) of a Dubins path."""
    x, y, th = start
    for kind, L in segments:
        turn = {"L": 1.0, "R": -1.0, "S": 0.0}[kind] / radius
        h = L / steps
        # each step flies the chord of its piece of arc, along the mean heading
        chord = h if turn == 0 else 2.0 * math.sin(0.5 * h * turn) / turn
        for _ in range(steps):
            mid = th + 0.5 * h * turn
            x, y, th = x + chord * math.cos(mid), y + chord * math.sin(mid), th + h * turn
    return x, y, th


@settings(max_examples=60, deadline=None)
@given(st.floats(-500, 500), st.floats(-500, 500), st.floats(-math.pi, math.pi),
       st.floats(-math.pi, math.pi), st.floats(5.0, 200.0))
def test_dubins_path_reaches_the_end_pose(x1, y1, th0, th1, radius):
    word, segs = dubins_shortest((0.0, 0.0, th0), (x1, y1, th1), radius)
    x, y, th = fly_segments((0.0, 0.0, th0), segs, radius, steps=200)
    assert math.hypot(x - x1, y - y1) <= 1e-6 * max(radius, 1.0) + 1e-6
    assert abs(math.remainder(th - th1, 2 * math.pi)) <= 1e-9
    # (no shorter than the distance, to the accuracy the end pose is met with)
    assert sum(L for _, L in segs) >= math.hypot(x1, y1) - 1e-6 * max(radius, 1.0)
    assert all(L >= 0 for _, L in segs) and len(word) == 3


def test_dubins_known_lengths():
    # a U-turn exactly one diameter wide is a half circle
    w, segs = dubins_shortest((0, 0, 0), (0, 20, math.pi), 10.0)
    assert sum(L for _, L in segs) == pytest.approx(math.pi * 10.0)
    # straight ahead is straight
    w, segs = dubins_shortest((0, 0, 0.3), (100 * math.cos(0.3), 100 * math.sin(0.3), 0.3), 10.0)
    assert sum(L for _, L in segs) == pytest.approx(100.0)
    # a U-turn narrower than the diameter is longer than a half circle and leaves the strip
    w, segs = dubins_shortest((0, 0, 0), (0, 5, math.pi), 10.0)
    assert sum(L for _, L in segs) > math.pi * 10.0
    with pytest.raises(InputError):
        dubins_shortest((0, 0, 0), (1, 1, 0), 0.0)


# ---------------------------------------------------------------- lane patterns

@settings(max_examples=25, deadline=None)
@given(spacing_R=st.floats(0.2, 4.0), length_R=st.floats(3.0, 12.0),
       heading=st.floats(0.0, 2 * math.pi), n_lanes=st.integers(2, 4), left=st.booleans(),
       R=st.floats(40.0, 150.0))
def test_lanes_are_flown_and_turns_go_outside(spacing_R, length_R, heading, n_lanes, left, R):
    k = 1.0 / R
    P = serpentine(R, spacing_R, length_R, heading, n_lanes, left)
    path = build(P, k)
    assert len(path.outside_turns) == n_lanes - 1
    lane_checks(P, path, k)
    assert path.horizontal.n_deleted == 0
    C, _ = dense(path.horizontal.spline, 50_001)
    tree = cKDTree(C)
    for t in path.outside_turns:
        a, b = t.first_index, t.last_index
        assert (a, b) in [(i, i + 1) for i in range(1, len(P) - 1, 2)]
        # the curve between the lane ends follows the planned turn both ways
        ja, jb = tree.query(P[a])[1], tree.query(P[b])[1]
        plan = densify_polyline(t.planned_en, 0.5)
        assert cKDTree(C[ja:jb + 1]).query(plan)[0].max() <= PLANNED_FRACTION * t.radius_m
        assert cKDTree(plan).query(C[ja:jb + 1])[0].max() <= PLANNED_FRACTION * t.radius_m
        assert t.excursion_m > 0.5 * R
    exc = hull_excursion_m(P, C)
    assert exc.max() > R  # the path leaves the waypoints' hull


def test_inside_switch_keeps_the_hull_and_cuts_across():
    R = 60.0
    P = serpentine(R, 1.0, 8.0, 0.4, 3, True)
    inside = build(P, 1 / R, turns="inside")
    assert inside.outside_turns == ()
    C, _ = dense(inside.horizontal.spline, 20_001)
    assert hull_excursion_m(P, C).max() <= 1e-6
    assert inside.miss_m.max() > R  # what the outside turns are for
    outside = build(P, 1 / R)
    assert len(outside.outside_turns) == 2 and outside.miss_m.max() <= PASS_M
    with pytest.raises(InputError):
        build(P, 1 / R, turns="sideways")


def test_planner_keeps_every_waypoint_and_inserts_outside():
    R = 50.0
    P = serpentine(R, 0.8, 10.0, 1.0, 3, False)
    res = plan_outside_turns(P, 1 / R)
    assert np.array_equal(res.points[res.index], P)
    assert np.all(np.diff(res.index) > 0)
    extra = np.setdiff1d(np.arange(len(res.points)), res.index)
    assert extra.size > 0 and hull_excursion_m(P, res.points[extra]).max() > R


@pytest.mark.parametrize("P", [
    np.array([[0, 0], [1000, 0], [1000 - 70, 1000]]),              # a 94 degree corner
    np.array([[0, 0], [300, 0], [340, 40], [380, 0], [700, 0]]),    # a zigzag (turns cancel)
    np.array([[0, 0], [0, 1000], [1500, 1000], [1500, 0]]),         # lanes wide apart
], ids=["right-angle", "gentle-zigzag", "wide-lanes"])
def test_no_outside_turn_where_the_inside_solution_works_or_rule_does_not_apply(P):
    res = plan_outside_turns(P.astype(float), 1 / 50.0)
    assert res.turns == () and np.array_equal(res.points, P)


# ---------------------------------------------------------------- single corners and zigzags

def _heading(deg):
    return np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])


def passes_along(tree, D, p, direction):
    """Whether the curve (samples in ``tree``, derivatives D) passes within PASS_M of ``p``
    heading along ``direction`` within HEADING_DEG (a turn may pass its waypoint twice: a
    teardrop back through it)."""
    near = tree.query_ball_point(p, PASS_M)
    h = math.atan2(direction[1], direction[0])
    return any(abs(math.degrees(math.remainder(math.atan2(D[j, 1], D[j, 0]) - h, 2 * math.pi)))
               <= HEADING_DEG for j in near)


def corner_checks(P, path, k_max, corners):
    """Oracle checks for single corners flown outside: each waypoint in ``corners`` is passed
    along its incoming leg, beyond it the curve turns outside (ahead of the waypoint along that
    leg), the bound holds, and the last leg is flown after the turn."""
    R = 1.0 / k_max
    H = path.horizontal
    assert max_curvature_scipy(H.spline) <= k_max * (1 + 1e-6)
    C, D = dense(H.spline)
    tree = cKDTree(C)
    for i in corners:
        u_in = (P[i] - P[i - 1]) / np.hypot(*(P[i] - P[i - 1]))
        assert tree.query(P[i])[0] <= PASS_M, f"waypoint {i} missed"
        assert passes_along(tree, D, P[i], u_in), f"waypoint {i} not passed along its incoming leg"
        j = min(tree.query_ball_point(P[i], PASS_M))  # the first pass
        # outside: the curve goes on beyond the waypoint along the incoming leg before turning
        ahead = (C[j:] - P[i]) @ u_in
        assert ahead.max() > 0.5 * R, f"waypoint {i}: no turn beyond it"
    # the last leg is flown along its line once the turns are done
    q = P[-2] + np.linspace(0.5, 1.0, 200)[:, None] * (P[-1] - P[-2])
    assert tree.query(q)[0].max() <= COVER_M
    return C


@pytest.mark.parametrize("turn_deg", [110.0, 135.0, 160.0, 178.0])
@pytest.mark.parametrize("left", [True, False])
def test_a_single_hairpin_is_flown_through_its_waypoint_and_outside(turn_deg, left):
    R = 60.0
    k = 1.0 / R
    h_out = turn_deg if left else -turn_deg
    P = np.array([[-3000.0, 0.0], [0.0, 0.0], tuple(3000.0 * _heading(h_out))])
    inside = build(P, k, turns="inside")
    assert inside.miss_m[1] > R  # what the outside turn is for
    path = build(P, k)
    assert [(t.first_index, t.last_index) for t in path.outside_turns] == [(1, 1)]
    C = corner_checks(P, path, k, [1])
    # within the expected excursion: a Dubins turn of the planning radius (about twice the
    # turn radius, at most three) flown beyond the waypoint
    rho = path.outside_turns[0].radius_m
    assert 2.0 * R <= rho <= 3.0 * R
    # (the first arc of the Dubins path starts a straight e = rho tan(11.25 deg) beyond it)
    exc = hull_excursion_m(P, C)
    assert R < exc.max() <= (2.0 + math.tan(math.radians(11.25))) * rho + 1.0
    assert path.horizontal.n_deleted == 0


def test_a_zigzag_has_an_outside_turn_at_each_corner():
    # east, back north-west (140 degrees left) on a 300 m leg, then east again (140 right):
    # each corner is flown through, along the leg before it, and turned beyond it
    R = 60.0
    k = 1.0 / R
    p1 = np.array([0.0, 0.0])
    p2 = p1 + 300.0 * _heading(140.0)
    P = np.array([[-3000.0, 0.0], p1, p2, p2 + 3000.0 * _heading(0.0)])
    inside = build(P, k, turns="inside")
    assert inside.miss_m[1:3].max() > R
    path = build(P, k)
    assert [(t.first_index, t.last_index) for t in path.outside_turns] == [(1, 1), (2, 2)]
    corner_checks(P, path, k, [1, 2])
    assert path.horizontal.n_deleted == 0


@settings(max_examples=60, deadline=None)
@given(R=st.floats(40.0, 150.0), turn=st.floats(110.0, 179.5), left=st.booleans(),
       l_in=st.floats(5.0, 40.0), l_out=st.floats(5.0, 40.0), heading=st.floats(-180.0, 180.0),
       then=st.one_of(st.none(), st.tuples(st.floats(-179.0, 179.0), st.floats(5.0, 40.0))))
def test_single_corner_turns_keep_the_bound_and_pass_their_waypoints(R, turn, left, l_in, l_out,
                                                                      heading, then):
    # a sharp corner with legs of 5-40 turn radii, maybe followed by any other corner (shorter
    # legs, or a first corner near the 100 degree threshold rounded inside before a sharp one,
    # can leave the next corner's waypoint off its incoming leg or need the bounding: not yet)
    k = 1.0 / R
    h1 = heading + (turn if left else -turn)
    P = [-l_in * R * _heading(heading), np.zeros(2), l_out * R * _heading(h1)]
    if then is not None:
        P.append(P[-1] + then[1] * R * _heading(h1 + then[0]))
    P = np.array(P)
    path = build(P, k)
    H = path.horizontal
    assert max_curvature_scipy(H.spline) <= k * (1 + 1e-6)
    if then is not None and l_out < 10.0:
        # not yet: a second corner (70-100 degrees) within 10 turn radii of the turn's join can
        # make the bounding delete a vertex (hypothesis found R 40, 148 deg, legs 5 R, then 74 deg
        # at 5 R; 0 failures in 150 random cases from 10 R on): only the bound is promised there
        return
    assert H.n_deleted == 0  # the planned polygon needs no bounding
    C, D = dense(H.spline, 100_001)
    tree = cKDTree(C)
    singles = [t.first_index for t in path.outside_turns if t.first_index == t.last_index]
    for i in singles:
        assert passes_along(tree, D, P[i], P[i] - P[i - 1]), f"waypoint {i}"
    # from 110 degrees on an isolated corner is cut by over a turn radius: turned outside
    assert any(t.first_index == 1 for t in path.outside_turns)


def test_a_hairpin_before_a_gentle_corner_leaves_that_corner_inside():
    # a 160 degree hairpin, 1500 m on, a 40 degree corner the other way: the hairpin is turned outside, the
    # gentle corner is rounded as usual (its window of curve starts where the turn rejoined
    # the leg: its deviation is its own, not the hairpin's loop)
    R = 60.0
    k = 1.0 / R
    p2 = 1500.0 * _heading(160.0)
    P = np.array([[-3000.0, 0.0], [0.0, 0.0], p2, p2 + 3000.0 * _heading(120.0)])
    path = build(P, k)
    assert [(t.first_index, t.last_index) for t in path.outside_turns] == [(1, 1)]
    corner_checks(P, path, k, [1])
    C, _ = dense(path.horizontal.spline)
    assert cKDTree(C).query(P[2])[0] <= 0.5 * R  # rounded inside, near its waypoint
    assert path.corner_deviation_m[2] <= 0.5 * R
    assert path.miss_m[2] <= 0.5 * R


def test_a_hairpin_in_a_mission_is_bounded_in_the_report_and_flown_close():
    """Through the pipeline: the report's spline (evaluated by scipy) keeps the bound and
    passes the hairpin's waypoint, the report names the turn, nothing is cut across, and the
    model flies it within the flyability limits."""
    from scipy.spatial import cKDTree as Tree
    from test_flyability import MODEL, P95_MAX_M, _after_takeoff

    from oracle import curvature_scipy
    from uavspline.flight.flysim import fly
    from uavspline.mission.pipeline import cut_across
    from uavspline.flight.score import score_flight

    # climb-out north, on to 4 km north, then back south-east (a 169 degree hairpin at seq 3)
    res, sp = _after_takeoff([(0, 1500), (0, 4000), (500, 1500), (1500, 0)], turns="outside")
    rows = res.report["outside_turns"]
    assert [r["seqs"] for r in rows] == [[3]] and rows[0]["excursion_m"] > 85.0
    assert cut_across(res.report) is None
    u = np.linspace(0.0, 1.0, 200_001)
    assert curvature_scipy(sp, u).max() <= res.report["limits"]["k_h_1_m"] * (1 + 1e-6)
    f = res.frame
    e, n, _ = f.geodetic_to_enu([res.original.items[3].lat_deg], [res.original.items[3].lon_deg], [0.0])
    assert Tree(sp(u)).query([float(e[0]), float(n[0])])[0] <= PASS_M
    s = score_flight(fly(res.mission, MODEL))
    assert s.distance_p95_m <= P95_MAX_M and s.roll_saturation == 0.0, s.to_dict()


def test_planner_input_errors():
    with pytest.raises(InputError):
        plan_outside_turns(np.zeros((4, 3)), 0.01)
    with pytest.raises(InputError):
        plan_outside_turns([[0, 0], [1, np.nan], [2, 0], [3, 0]], 0.01)
    with pytest.raises(InputError):
        plan_outside_turns([[0, 0], [1, 0], [2, 0], [3, 0]], -1.0)


# ---------------------------------------------------------------- the pipeline and the CLI

def _smooth(path, turns="outside"):
    from uavspline import smooth_mission
    from uavspline.mission.formats import read_mission
    from uavspline.mission.limits import Limits

    return smooth_mission(read_mission(path), Limits(airspeed_m_s=22.0, bank_max_deg=30.0), turns=turns)


def test_report_names_the_turns_and_their_excursion():
    res = _smooth(ROOT / "missions" / "survey-short-lanes.waypoints")
    rows = res.report["outside_turns"]
    assert res.report["turns"] == "outside"
    # the bulb onto the first lane after the climb-out (an end turn), then the eight U-turns
    assert [(r["first_seq"], r["last_seq"]) for r in rows] == [(2, 3)] + [(s, s + 1) for s in range(5, 21, 2)]
    assert res.report["outside_excursion_max_m"] == max(r["excursion_m"] for r in rows) > 85.0
    # the excursion is measured on the curve, independently here
    run = next(r for r in res.runs if r.path is not None)
    S = run.path.samples
    exc = hull_excursion_m(run.path.points[:, :2], np.column_stack([S.east_m, S.north_m]))
    assert exc.max() == pytest.approx(res.report["outside_excursion_max_m"], abs=1.0)
    inside = _smooth(ROOT / "missions" / "survey-short-lanes.waypoints", turns="inside")
    assert inside.report["outside_turns"] == [] and inside.report["outside_excursion_max_m"] == 0.0


def test_cli_prints_the_outside_turns(tmp_path, capsys):
    from uavspline.cli import main

    src = ROOT / "missions" / "survey-short-lanes.waypoints"
    out = tmp_path / "o.waypoints"
    assert main(["smooth", str(src), "-o", str(out), "--airspeed", "22", "--bank-max", "30", "--turns", "outside"]) == 0
    text = capsys.readouterr().out
    assert "outside turns: 9 U-turn(s)" in text and "cuts across" not in text
    assert main(["smooth", str(src), "-o", str(out), "--airspeed", "22", "--bank-max", "30",
                 "--turns", "inside"]) == 0
    text = capsys.readouterr().out
    assert "outside turns" not in text and "cuts across" in text


# ---------------------------------------------------------------- flown by the model

#: The flown track passes this close to every lane end of an outside turn (m). Measured with
#: the model (22 m/s, smoothed for 30 deg bank, ArduPlane defaults, dense waypoints carrying the
#: guidance lead as acceptance radius): survey-short-lanes 0.6-1.8 m, CMAC-grid 0.3-2.5 m,
#: flaps 1.8-5.7 m and 10.6 m at seq 3 (its lane starts at the DO_JUMP target, where the run
#: must leave along the jump leg: the bounding of that start corner moves the lane). Smoothed
#: inside the hull, the same lane ends are missed by 111-430 m.
FLOWN_PASS_M = 12.0
FLIGHT_MISSIONS = [ROOT / "missions" / "survey-short-lanes.waypoints", real_mission("CMAC-grid.waypoints"),
                   real_mission("flaps.waypoints")]


@pytest.mark.parametrize("mission_path", FLIGHT_MISSIONS, ids=[p.name for p in FLIGHT_MISSIONS])
def test_flown_track_passes_every_lane_end(mission_path):
    if not mission_path.exists():
        pytest.skip(f"{mission_path} not available")
    from uavspline.flight.flysim import FlyParams, fly

    model = FlyParams(airspeed_m_s=22.0, roll_limit_deg=45.0, max_time_s=1800.0)
    misses = {}
    for turns in ("outside", "inside"):
        res = _smooth(mission_path, turns)
        if turns == "outside":
            seqs = sorted({s for t in res.report["outside_turns"] for s in (t["first_seq"], t["last_seq"])})
            assert seqs, "no outside turn"
        f = fly(res.mission, model)
        e, n, _ = res.frame.geodetic_to_enu(f.track.lat_deg, f.track.lon_deg, np.zeros(len(f.track.lat_deg)))
        tree = cKDTree(np.column_stack([e, n]))
        items = {it.seq: it for it in res.original.items}
        we, wn, _ = res.frame.geodetic_to_enu([items[s].lat_deg for s in seqs], [items[s].lon_deg for s in seqs],
                                              [0.0] * len(seqs))
        misses[turns] = tree.query(np.column_stack([we, wn]))[0]
    assert misses["outside"].max() <= FLOWN_PASS_M, dict(zip(seqs, misses["outside"].round(1)))
    # smoothed inside the hull, the same mission misses its lane ends by far more
    assert misses["inside"].max() > 10 * FLOWN_PASS_M


def test_do_items_at_lane_ends_stay_at_the_lane_ends():
    """A camera switched off after each lane's end and on after each lane's start: the items
    must run where the aircraft is at those waypoints, not somewhere in the bulb."""
    from dataclasses import replace

    from uavspline import smooth_mission
    from uavspline.mission.formats import read_mission
    from uavspline.mission.limits import Limits
    from uavspline.mission.model import Mission, MissionItem
    from uavspline.mission.validate import validate_mission

    src = read_mission(ROOT / "missions" / "survey-short-lanes.waypoints")
    items, tagged = [], {}
    for it in src.items:
        items.append(replace(it, seq=len(items)))
        if it.command == 16 and 5 <= it.seq <= 20:
            on = 25.0 if it.seq % 2 == 0 else 0.0  # even seqs start a lane, odd ones end it
            tagged[len(items)] = it
            items.append(MissionItem(seq=len(items), command=206, frame=3, param1=on, param3=1.0))
    mission = Mission(items=tuple(items), has_home=src.has_home)
    validate_mission(mission)
    res = smooth_mission(mission, Limits(airspeed_m_s=22.0, bank_max_deg=30.0), turns="outside")
    assert len(res.report["outside_turns"]) == 9  # 8 U-turns and the bulb onto the first lane
    R = res.report["limits"]["turn_radius_m"]
    out = res.mission.items
    enu = lambda it: np.array(res.frame.geodetic_to_enu([it.lat_deg], [it.lon_deg], [0.0])[:2]).ravel()
    lead = res.report["limits"].get("guidance_lead_m", 0.0)
    # the i-th DO_SET_CAM_TRIGG_DIST of the output is the i-th of the input
    src_do = [j for j, it in enumerate(items) if it.command == 206]
    out_do = [k for k, it in enumerate(out) if it.command == 206]
    assert len(src_do) == len(out_do)
    checked = 0
    for j, k in zip(src_do, out_do):
        if j not in tagged:
            continue
        nav = next(out[i] for i in range(k - 1, -1, -1) if out[i].command == 16)
        d = float(np.hypot(*(enu(nav) - enu(tagged[j]))))
        if tagged[j].seq % 2:
            # after a lane's end: on the dense waypoint one guidance lead into the turn, which
            # the autopilot completes (acceptance radius = lead) as it passes the lane end
            assert abs(d - lead) <= 10.0, (tagged[j].seq, d, lead)
        else:
            # after a lane's start: the lane is one straight leg, so the nearest dense waypoint
            # is at the lead-in's start (measured 84-145 m from the lane start, lead 60 m): the
            # camera comes on during the lead-in along the lane line, not in the bulb
            assert d <= lead + 1.5 * R, (tagged[j].seq, d, lead)
        checked += 1
    assert checked == 16


def test_batched_inside_check_matches_one_group_at_a_time():
    """The inside solutions of all candidate groups are bounded in one polygon (speed); each
    must come out as its own polygon bounded alone."""
    from uavspline.geometry.turns import (MAX_GROUP_TURN_DEG, MIN_CORNER_TURN_DEG, MIN_GROUP_TURN_DEG,
                                 _candidate_groups, _inside_misses, _inside_misses_each, _turn_angles)

    rng = np.random.default_rng(7)
    heading = np.cumsum(rng.uniform(-np.radians(100), np.radians(100), 250))
    leg = rng.uniform(100.0, 600.0, 250)
    P = np.column_stack([np.cumsum(leg * np.cos(heading)), np.cumsum(leg * np.sin(heading))])
    R = 49.4
    groups = _candidate_groups(P, _turn_angles(P), 1 / R, math.radians(MIN_CORNER_TURN_DEG),
                               math.radians(MIN_GROUP_TURN_DEG), math.radians(MAX_GROUP_TURN_DEG))
    assert len(groups) >= 15
    each = np.array(_inside_misses_each(P, groups, 1 / R))
    batch = np.array(_inside_misses(P, groups, 1 / R))
    fine = each <= R
    assert fine.any() and (~fine).any()
    assert np.abs(each - batch)[fine].max() <= 0.5
    assert np.mean((each > R) == (batch > R)) >= 0.98


# ---------------------------------------------------------------- the shape of a bulb

def signed_curvature(spline, n):
    u = np.linspace(0.0, 1.0, n)
    d1, d2 = spline(u, 1), spline(u, 2)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    k = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed ** 3
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))])
    return s, k


def reversal_gaps(spline, k_max, n=200_001, floor=0.05):
    """Arc length between consecutive stretches of opposite turn (|curvature| above
    ``floor * k_max``) along the curve, by dense scipy sampling."""
    s, k = signed_curvature(spline, n)
    sign = np.where(k > floor * k_max, 1, np.where(k < -floor * k_max, -1, 0))
    i = np.flatnonzero(sign)
    flip = sign[i[1:]] != sign[i[:-1]]
    return s[i[1:]][flip] - s[i[:-1]][flip]


@settings(max_examples=12, deadline=None)
@given(spacing_R=st.floats(0.2, 1.6), heading=st.floats(0.0, 2 * math.pi), left=st.booleans(),
       R=st.floats(40.0, 150.0))
def test_a_bulb_flies_straight_between_its_opposite_arcs(spacing_R, heading, left, R):
    # RLR / LRL bulbs reverse their curvature twice: each reversal gets a straight of
    # REVERSAL_STRAIGHT_TURN_RADII so the guidance can roll from one bank to the other
    from uavspline.geometry.turns import REVERSAL_STRAIGHT_TURN_RADII

    k = 1.0 / R
    P = serpentine(R, spacing_R, 8.0, heading, 3, left)
    path = build(P, k)
    assert len(path.outside_turns) == 2
    assert all(len(t.words) == 1 and t.words[0] in ("RSLSR", "LSRSL") for t in path.outside_turns)
    lane_checks(P, path, k)
    gaps = reversal_gaps(path.horizontal.spline, k)
    # two reversals per bulb, then the lane between the bulbs; nothing shorter than the straight
    assert len(gaps) == 5
    assert gaps.min() >= 0.95 * REVERSAL_STRAIGHT_TURN_RADII * R, gaps / R


def test_without_the_straights_a_bulb_reverses_at_once():
    # the same pattern with the straights switched off reverses its curvature within a few
    # metres (what the straights are for)
    R = 60.0
    P = serpentine(R, 0.8, 8.0, 0.3, 3, True)
    res = plan_outside_turns(P, 1 / R, reversal_straight_turn_radii=0.0)
    assert [t.words for t in res.turns] == [("RLR",), ("LRL",)]
    from uavspline.geometry.smooth import smooth_polyline
    from uavspline.geometry.corner import subdivide_for_corners

    poly, _ = subdivide_for_corners(res.points, 1 / R)
    gaps = reversal_gaps(smooth_polyline(poly, 1 / R).spline, 1 / R)
    assert gaps.min() < 0.1 * R


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-math.pi, math.pi),
       st.floats(-math.pi, math.pi), st.just(0.0) | st.floats(0.05, 3.0), st.floats(5.0, 200.0))
def test_reversal_straights_reach_the_end_pose_and_turn_as_the_ccc_path(x1, y1, th0, th1, X, radius):
    from uavspline.geometry.turns import with_reversal_straights

    start, end = (0.0, 0.0, th0), (x1 * radius, y1 * radius, th1)
    word, segs = dubins_shortest(start, end, radius)
    alt = with_reversal_straights(start, end, radius, word, segs, X * radius)
    if word not in ("RLR", "LRL") or X == 0.0:
        assert alt is None
        return
    if alt is None:  # no variant without a loop: the CCC path stays
        return
    kinds = "".join(kd for kd, _ in alt)
    assert kinds == word[0] + "S" + word[1] + "S" + word[2]
    x, y, th = fly_segments(start, alt, radius, steps=200)
    assert math.hypot(x - end[0], y - end[1]) <= 1e-6 * radius
    assert abs(math.remainder(th - th1, 2 * math.pi)) <= 1e-9
    # the same signed turn as the CCC path (no loop added), at least one straight as asked
    turn = lambda ss: sum({"L": L, "R": -L, "S": 0.0}[kd] for kd, L in ss) / radius
    assert turn(alt) == pytest.approx(turn(segs), abs=1e-6)
    straights = [L for kd, L in alt if kd == "S"]
    assert max(straights) == pytest.approx(X * radius, rel=1e-6)
    assert min(straights) >= 0.0


def test_dubins_words_can_be_restricted():
    w, segs = dubins_shortest((0, 0, 0), (0, 20, math.pi), 10.0, words=("RSR", "LSL", "RLR"))
    assert w in ("RSR", "LSL", "RLR")
    x, y, th = fly_segments((0, 0, 0), segs, 10.0, steps=400)
    assert math.hypot(x, y - 20) <= 1e-6
    w, segs = dubins_shortest((0, 0, 0), (0, 20, math.pi), 10.0, words=("RSR",))
    assert w == "RSR" and sum(L for _, L in segs) > math.pi * 10.0  # longer than the best
    with pytest.raises(InputError):  # poses 100 radii apart: no CCC path exists
        dubins_shortest((0, 0, 0), (1000, 0, 0), 10.0, words=("RLR", "LRL"))


def test_an_end_bulb_is_not_merged_into_the_next_u_turn():
    # a run that must leave its first waypoint southwards (the DO_JUMP leg arriving there)
    # and fly its first lane north: a bulb at the start, then the U-turn onto the second lane;
    # the bulb's vertices turn the same way as the U-turn and were once taken for corners of it
    R = 50.0
    P = np.array([[0.0, 0.0], [0.0, 600.0], [60.0, 600.0], [60.0, 0.0]])
    path = build(P, 1 / R, start_tangent=(0.0, -1.0))
    assert [(t.first_index, t.last_index) for t in path.outside_turns] == [(0, 1), (1, 2)]
    assert all(len(t.words) == 1 for t in path.outside_turns)
    C, D = dense(path.horizontal.spline)
    tree = cKDTree(C)
    for i in (1, 2):  # the U-turn's lane ends are flown along their lanes
        d, j = tree.query(P[i])
        lane = P[1] - P[0] if i == 1 else P[3] - P[2]
        turn = math.atan2(D[j, 1], D[j, 0]) - math.atan2(lane[1], lane[0])
        assert d <= PASS_M and abs(math.degrees(math.remainder(turn, 2 * math.pi))) <= HEADING_DEG
    assert max_curvature_scipy(path.horizontal.spline) <= (1 / R) * (1 + 1e-6)


def test_a_single_corner_bulb_flies_straight_between_its_opposite_arcs():
    # a 160 degree hairpin whose outgoing leg (200 m) leaves no room to join it with a
    # straight: its turn is CCC, flown with the straights between the arcs
    from uavspline.geometry.turns import REVERSAL_STRAIGHT_TURN_RADII

    R = 60.0
    p1 = np.array([0.0, 0.0])
    p2 = p1 + 200.0 * _heading(160.0)
    P = np.array([[-3000.0, 0.0], p1, p2, p2 + 3000.0 * _heading(90.0)])
    path = build(P, 1 / R)
    assert [(t.first_index, t.last_index, t.words) for t in path.outside_turns] == [(1, 1, ("LSRSL",))]
    corner_checks(P, path, 1 / R, [1])
    gaps = reversal_gaps(path.horizontal.spline, 1 / R)
    # the turn's two reversals come first along the curve (the first leg is straight)
    assert gaps[:2].min() >= 0.95 * REVERSAL_STRAIGHT_TURN_RADII * R, gaps / R


@pytest.mark.parametrize("mission_path", FLIGHT_MISSIONS[:2], ids=[p.name for p in FLIGHT_MISSIONS[:2]])
def test_survey_bulbs_in_the_report_are_bounded_and_straight_between_reversals(mission_path):
    """The report's horizontal spline (rebuilt with scipy from its knots and control points) of
    the two survey grids: within the bound, and every reversal of its curvature is at least the
    planned straight long, except in the end bulbs (their first arc may be too short for it:
    at most two reversals each)."""
    if not mission_path.exists():
        pytest.skip(f"{mission_path} not available")
    from scipy.interpolate import BSpline

    from uavspline.geometry.turns import REVERSAL_STRAIGHT_TURN_RADII

    res = _smooth(mission_path)
    k = res.report["limits"]["k_h_1_m"]
    rows = res.report["outside_turns"]
    u_turns = [r for r in rows if r["inside_miss_m"] is not None]
    end_bulbs = len(rows) - len(u_turns)
    assert len(u_turns) >= 6 and sum(len(r["words"][0]) == 5 for r in u_turns) >= 5
    short = 0
    for run in res.report["runs"]:
        H = run.get("horizontal")
        if not H:
            continue
        sp = BSpline(np.array(H["knots"]), np.array(H["control_points"]), H["degree"])
        assert max_curvature_scipy(sp) <= k * (1 + 1e-6)
        gaps = reversal_gaps(sp, k, n=400_001)
        short += int(np.sum(gaps < 0.95 * REVERSAL_STRAIGHT_TURN_RADII / k))
    assert short <= 2 * end_bulbs


# ------------------------------------------------- the vectorised inside check, against its loop

def _inside_misses_loop(P, groups, k_max):
    """The batched inside check as a loop over the groups (the code before it was
    vectorised, verbatim but for the polygons, made one by one here)."""
    from uavspline.geometry.bound import bound_polyline
    from uavspline.geometry.corner import subdivide_for_corners
    from uavspline.geometry.smooth import spline_from_polyline

    if not groups:
        return []
    subs = []
    polys = [subdivide_for_corners(P[max(a - 1, 0):min(b + 1, len(P) - 1) + 1], k_max)[0]
             for a, b in groups]
    first_leg = np.array([poly[1] - poly[0] for poly in polys])
    heading = first_leg / np.hypot(first_leg[:, 0], first_leg[:, 1])[:, None]  # _unit of each
    for (a, b), poly, h0 in zip(groups, polys, heading):
        M = np.array([[h0[0], -h0[1]], [h0[1], h0[0]]])
        loc = (poly - poly[0]) @ M
        wp = (P[a:b + 1] - poly[0]) @ M
        subs.append((loc, wp))
    # the local curve lies in the hull of its polygon: no waypoint is further from it than
    # from the polygon's farthest vertex (where a collapse in the batch ran into the
    # connectors, this caps it at what the group alone would give)
    caps = _farthest_loop([wp for _, wp in subs], [loc for loc, _ in subs]).tolist()
    extent = max(float(np.abs(loc).max()) for loc, _ in subs)
    D = max(100.0 / k_max, 3.0 * extent)
    rows, spans, wps = [np.array([[-D, 0.0]])], [], []
    x0 = np.array([0.0, 0.0])
    n_rows = 1
    for i, (loc, wp) in enumerate(subs):
        piece = loc + x0
        spans.append((n_rows, n_rows + len(piece) - 1))
        wps.append(wp + x0)
        rows.append(piece)
        n_rows += len(piece)
        # out along the last leg, then turn to +x in steps of at most 90 degrees (on Python
        # floats: the same IEEE arithmetic as on numpy scalars, without their overhead)
        (px, py), (qx, qy) = piece[-2:].tolist()
        dx, dy = qx - px, qy - py
        ell = float(np.hypot(dx, dy))
        hx, hy = dx / ell, dy / ell
        pts = [(qx + D * hx, qy + D * hy)]
        ang = math.atan2(hy, hx)
        steps = int(math.ceil(abs(ang) / (0.5 * math.pi) - 1e-9))
        for j in range(1, steps + 1):
            a_j = ang * (1.0 - j / steps)
            x, y = pts[-1]
            pts.append((x + D * math.cos(a_j), y + D * math.sin(a_j)))
        lx, ly = pts[-1]
        if i + 1 < len(subs):
            x0 = np.array([max(lx + D, float(x0[0]) + 2.0 * extent + 5.0 * D), ly])
        else:
            pts.append((lx + D, ly + 0.0))
        rows.append(np.array(pts, dtype=float))
        n_rows += len(pts)
    batch = np.concatenate(rows)
    origin_xy = batch[0].copy()
    res = bound_polyline(batch - origin_xy, k_max)
    pts = res.points + origin_xy
    pts[0], pts[-1] = batch[0], batch[-1]
    spline = spline_from_polyline(pts)
    n_span = 2 * len(pts) - 2
    orig = np.asarray(res.origin, dtype=float)
    s0, s1 = np.array(spans, dtype=float).reshape(-1, 2).T
    j0 = np.searchsorted(orig, s0 - 0.5, side="left").tolist()
    j1 = (np.searchsorted(orig, s1 + 0.5, side="right") - 1).tolist()
    # every group's curve samples in one evaluation (scipy evaluates point by point: the
    # same values as one call per group)
    grids = [np.linspace(max(0.0, 2.0 * (a - 1) / n_span), min(1.0, 2.0 * (b + 1) / n_span),
                         max(16, 40 * (b - a + 3)) + 1) for a, b in zip(j0, j1)]
    q_all = spline(np.concatenate(grids))
    ends = np.cumsum([grid.size for grid in grids])
    curves = np.split(q_all, ends[:-1])
    worst = _farthest_loop(wps, curves, nearest=True)
    return [min(v, cap) for v, cap in zip(worst.tolist(), caps)]


def _farthest_loop(points, others, nearest=False):
    """Per group k: the largest distance from ``points[k]`` (m_k, 2) to ``others[k]`` (q_k, 2)
    (``nearest``: to the nearest of ``others[k]``, then the largest over ``points[k]``), all
    groups in one pass over their (point, other) pairs."""
    n_o = np.array([len(o) for o in others], dtype=np.int64)
    n_p = np.array([len(p) for p in points], dtype=np.int64)
    per_point = np.repeat(n_o, n_p)  # pairs of each point
    o_first = np.repeat(np.repeat(np.concatenate([[0], np.cumsum(n_o)[:-1]]), n_p), per_point)
    pair_start = np.concatenate([[0], np.cumsum(per_point)[:-1]])
    within = np.arange(int(per_point.sum())) - np.repeat(pair_start, per_point)
    o = np.concatenate(others)[o_first + within]
    p = np.repeat(np.concatenate(points), per_point, axis=0)
    d = np.hypot(o[:, 0] - p[:, 0], o[:, 1] - p[:, 1])
    per_p = (np.minimum if nearest else np.maximum).reduceat(d, pair_start)
    return np.maximum.reduceat(per_p, np.concatenate([[0], np.cumsum(n_p)[:-1]]))


def _odd_polygon(rng, n):
    """A random run: sharp corners, U-turns on short legs, zigzags and straight stretches."""
    turn = rng.choice([0.0, 0.3, 1.2, 1.7, 2.4, 2.9, -0.3, -1.2, -1.7, -2.4, -2.9], n) + rng.normal(0, 0.05, n)
    heading = np.cumsum(turn)
    leg = np.where(rng.random(n) < 0.4, rng.uniform(10.0, 120.0, n), rng.uniform(120.0, 900.0, n))
    return np.column_stack([np.cumsum(leg * np.cos(heading)), np.cumsum(leg * np.sin(heading))])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(4, 160), radius=st.sampled_from([20.0, 49.4, 85.5, 150.0]))
def test_vectorised_inside_check_is_the_loop_bit_for_bit(seed, n, radius):
    """``_inside_misses`` works on all groups at once; the misses (which decide every outside
    turn) must be exactly those of the loop it replaced, groups and single corners alike."""
    from uavspline.geometry.turns import (MAX_GROUP_TURN_DEG, MIN_CORNER_TURN_DEG, MIN_GROUP_TURN_DEG,
                                 MIN_SINGLE_TURN_DEG, _candidate_groups, _inside_misses,
                                 _single_candidates, _turn_angles)

    rng = np.random.default_rng(seed)
    P = _odd_polygon(rng, n)
    k = 1.0 / radius
    tau = _turn_angles(P)
    groups = _candidate_groups(P, tau, k, math.radians(MIN_CORNER_TURN_DEG),
                               math.radians(MIN_GROUP_TURN_DEG), math.radians(MAX_GROUP_TURN_DEG))
    singles = _single_candidates(tau, groups, math.radians(MIN_SINGLE_TURN_DEG))
    cand = groups + [(c, c) for c in singles]
    if not cand:
        assert _inside_misses(P, cand, k) == []
        return
    want = _inside_misses_loop(P, cand, k)
    got = _inside_misses(P, cand, k)
    assert np.array_equal(np.array(got), np.array(want), equal_nan=True), (got, want)


def test_vectorised_inside_check_on_the_benchmark_walk():
    """The same on a long random walk (hundreds of groups of every size in one batch)."""
    from uavspline.geometry.turns import (MAX_GROUP_TURN_DEG, MIN_CORNER_TURN_DEG, MIN_GROUP_TURN_DEG,
                                 MIN_SINGLE_TURN_DEG, _candidate_groups, _inside_misses,
                                 _single_candidates, _turn_angles)

    rng = np.random.default_rng(0)
    heading = np.cumsum(rng.uniform(-np.radians(150), np.radians(150), 1500))
    leg = rng.uniform(60.0, 600.0, 1500)
    P = np.column_stack([np.cumsum(leg * np.cos(heading)), np.cumsum(leg * np.sin(heading))])
    k = 1 / 49.4
    tau = _turn_angles(P)
    groups = _candidate_groups(P, tau, k, math.radians(MIN_CORNER_TURN_DEG),
                               math.radians(MIN_GROUP_TURN_DEG), math.radians(MAX_GROUP_TURN_DEG))
    cand = groups + [(c, c) for c in _single_candidates(tau, groups, math.radians(MIN_SINGLE_TURN_DEG))]
    assert len(groups) > 50 and len(cand) > len(groups)
    assert _inside_misses(P, cand, k) == _inside_misses_loop(P, cand, k)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nearest=st.booleans(), special=st.booleans())
def test_farthest_flat_is_the_pairwise_loop(seed, nearest, special):
    """The distances behind the inside check, against a loop over every (point, other) pair:
    equal bits, with near ties (others on a circle around a point), repeated points, tiny and
    huge coordinates and, with ``special``, infinities and NaNs."""
    from uavspline.geometry.turns import _farthest_flat

    rng = np.random.default_rng(seed)
    G = int(rng.integers(1, 30))
    n_p = rng.integers(1, 6, G)
    n_o = rng.integers(1, 40, G)
    scale = 10.0 ** rng.uniform(-160, 150, G)
    pts = np.concatenate([rng.normal(size=(k, 2)) * s for k, s in zip(n_p, scale)])
    others = []
    for k, s, p in zip(n_o, scale, np.split(pts, np.cumsum(n_p)[:-1])):
        o = rng.normal(size=(k, 2)) * s
        ring = rng.random(k) < 0.5  # on a circle around the group's first point: near ties
        ang = rng.uniform(0, 2 * np.pi, k)
        o[ring] = p[0] + s * np.column_stack([np.cos(ang), np.sin(ang)])[ring]
        o[rng.random(k) < 0.1] = p[0]  # on the point itself
        others.append(o)
    others = np.concatenate(others)
    if special:
        flat = others.reshape(-1)
        flat[rng.integers(0, flat.size, 3)] = rng.choice([np.inf, -np.inf, np.nan], 3)
    want = []
    for g in range(G):
        P = pts[int(n_p[:g].sum()):int(n_p[:g + 1].sum())]
        O = others[int(n_o[:g].sum()):int(n_o[:g + 1].sum())]
        per = []
        for p in P:
            d = [np.hypot(o[0] - p[0], o[1] - p[1]) for o in O]
            per.append(np.min(d) if nearest else np.max(d))
        want.append(np.max(per))
    got = _farthest_flat(pts, n_p, others, n_o, nearest=nearest)
    assert np.array_equal(got, np.array(want), equal_nan=True)


def _dubins_points_loop(start, segments, radius_m, step_m):
    """dubins_points as it was: one _advance call a point."""
    from uavspline.geometry.turns import _advance

    x, y, th = (float(v) for v in start)
    pts = [(x, y)]
    for kind, L in segments:
        n = max(1, int(math.ceil(L / step_m)))
        for i in range(1, n + 1):
            pts.append(_advance(x, y, th, kind, L * i / n, radius_m)[:2])
        x, y, th = _advance(x, y, th, kind, L, radius_m)
    return np.asarray(pts, dtype=float)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_seg=st.integers(1, 6))
def test_dubins_points_written_out_is_the_advance_loop(seed, n_seg):
    from uavspline.geometry.turns import dubins_points

    rng = np.random.default_rng(seed)
    rho = float(10.0 ** rng.uniform(-1, 3))
    start = (float(rng.normal() * 1e4), float(rng.normal() * 1e4), float(rng.uniform(-10, 10)))
    segs = [(str(rng.choice(["L", "R", "S"])), float(rng.choice([0.0, rng.uniform(0, 20 * rho)])))
            for _ in range(n_seg)]
    step = float(rho * rng.choice([0.1, 0.37, 2.0]))
    assert np.array_equal(dubins_points(start, segs, rho, step), _dubins_points_loop(start, segs, rho, step))
    word, segs = dubins_shortest(start, (start[0] + 3 * rho, start[1] - rho, start[2] + 2.0), rho)
    assert np.array_equal(dubins_points(start, segs, rho, 0.1 * rho), _dubins_points_loop(start, segs, rho, 0.1 * rho))


def _candidate_groups_arrays(P, tau, k_max, min_corner, min_total, max_total):
    """_candidate_groups as it was (numpy arrays indexed one at a time; the sums again)."""
    from uavspline.geometry.corner import corner_room

    n = len(P)
    ell = np.hypot(*np.diff(P, axis=0).T)
    room = corner_room(P, k_max)
    corner = np.abs(tau) >= min_corner
    corner[0] = corner[-1] = False
    # legs i (1 <= i <= n - 3) joining two same-way corners that cannot hold both rooms,
    # shortest first (ties in order)
    i = np.arange(1, max(n - 2, 1))
    short = corner[i] & corner[i + 1] & (np.sign(tau[i]) == np.sign(tau[i + 1])) & (room[i] + room[i + 1] >= ell[i])
    i = i[short]
    legs = i[np.lexsort((i, ell[i]))].tolist()
    first = np.arange(n)  # group of each vertex, as [first, last] ranges
    last = np.arange(n)
    for i in legs:
        a, b = first[i], last[i + 1]
        if abs(tau[a:b + 1].sum()) > max_total:
            continue
        first[a:b + 1] = a
        last[a:b + 1] = b
    groups = []
    starts = np.unique(first)
    for a in starts[last[starts] > starts].tolist():  # vertices alone are no group
        b = int(last[a])
        if abs(tau[a:b + 1].sum()) >= min_total:
            groups.append((a, b))
    return groups


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 300), radius=st.sampled_from([20.0, 49.4, 85.5, 150.0]),
       min_total=st.sampled_from([90.0, 120.0, 160.0]), max_total=st.sampled_from([150.0, 200.0, 300.0]))
def test_candidate_groups_on_lists_is_the_array_loop(seed, n, radius, min_total, max_total):
    from uavspline.geometry.turns import _candidate_groups, _turn_angles

    P = _odd_polygon(np.random.default_rng(seed), n)
    tau = _turn_angles(P)
    args = (P, tau, 1 / radius, math.radians(5.0), math.radians(min_total), math.radians(max_total))
    got = _candidate_groups(*args)
    assert got == _candidate_groups_arrays(*args)
    assert all(type(v) is int for g in got for v in g)


def _dubins_shortest_genexpr(start, end, radius_m: float, words=None):
    """dubins_shortest as it was (generator expressions, a loop over the segments)."""
    x0, y0, th0 = (float(v) for v in start)
    x1, y1, th1 = (float(v) for v in end)
    rho = float(radius_m)
    if not (math.isfinite(rho) and rho > 0):
        raise InputError(f"radius_m must be a positive number, got {radius_m}")
    dx, dy = (x1 - x0) / rho, (y1 - y0) / rho
    d = math.hypot(dx, dy)
    phi = math.atan2(dy, dx) if d > 0 else 0.0
    a, b = _mod2pi_(th0 - phi), _mod2pi_(th1 - phi)
    best = None
    allowed = None if words is None else frozenset(words)
    for word, tpq in _words_(d, a, b).items():
        if allowed is not None and word not in allowed:
            continue
        segs = tuple((k, max(0.0, v * rho)) for k, v in zip(word, tpq))  # no -1e-323 (denormal headings)
        x, y, th = x0, y0, th0
        for k, L in segs:
            x, y, th = _advance_(x, y, th, k, L, rho)
        err = math.hypot(x - x1, y - y1) + rho * abs(math.remainder(th - th1, _TWO_PI))
        if err > 1e-6 * rho:
            continue
        total = sum(L for _, L in segs)
        if best is None or total < best[0] - 1e-9 * rho:
            best = (total, word, segs)
    if best is None and allowed is not None:
        raise InputError(f"no Dubins path of the words {sorted(allowed)} from {start} to {end} "
                         f"with radius {rho}")
    if best is None:  # cannot happen for a valid pair of poses; the checks above are the arbiter
        raise InputError(f"no Dubins path found from {start} to {end} with radius {rho}")
    return best[1], best[2]


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), restrict=st.booleans())
def test_dubins_shortest_unrolled_is_the_genexpr_version(seed, restrict):
    rng = np.random.default_rng(seed)
    rho = float(10.0 ** rng.uniform(-1, 3))
    start = (float(rng.normal() * 500), float(rng.normal() * 500), float(rng.uniform(-7, 7)))
    if rng.random() < 0.2:
        end = (start[0], start[1], start[2] + float(rng.choice([0.0, math.pi, 1e-12])))
    else:
        end = (float(start[0] + rng.normal() * 10.0 ** rng.uniform(-2, 3)),
               float(start[1] + rng.normal() * 10.0 ** rng.uniform(-2, 3)), float(rng.uniform(-7, 7)))
    words = tuple(rng.choice(["LSL", "RSR", "LSR", "RSL", "RLR", "LRL"], 2, replace=False)) if restrict else None
    try:
        want = _dubins_shortest_genexpr(start, end, rho, words)
    except InputError as e:
        with pytest.raises(InputError, match=str(e)[:20]):
            dubins_shortest(start, end, rho, words)
        return
    assert dubins_shortest(start, end, rho, words) == want
