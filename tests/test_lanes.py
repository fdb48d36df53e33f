"""uavspline.mission.lanes: survey lanes recognised in generated lane patterns, real missions and a QGC
survey; lane orders checked on the missions they produce (every lane once, with its camera
items, DO_JUMPs renumbered, valid), ``shortest`` against every order tried by brute force,
the U-turn lengths the orders are compared with against their closed form; the planned path of a reordered
mission scored with the fidelity measures."""
from __future__ import annotations

import json
import math
from itertools import permutations, product
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from project_data import real_mission
from uavspline.mission.geo import LocalFrame
from uavspline.mission.lanes import _ends, _entry_exit, lane_ends, order_lanes, order_length_m, recognise_lanes
from uavspline.mission.model import Mission, MissionItem
from uavspline.mission.validate import validate_mission

ROOT = Path(__file__).resolve().parents[1]
R = 50.0
LAT0, LON0 = -35.363262, 149.165237
FRAME = LocalFrame(LAT0, LON0)
TRIGG, DIGICAM, JUMP, RTL = 206, 203, 177, 20


# --------------------------------------------------------------------------- generated lane patterns


def _item(command, e=None, n=None, alt=100.0, p1=0.0):
    if e is None:
        return MissionItem(0, command, 3, param1=p1)
    lat, lon, _ = FRAME.enu_to_geodetic(np.array([e]), np.array([n]), np.array([0.0]))
    return MissionItem(0, command, 3, param1=p1, lat_deg=float(lat[0]), lon_deg=float(lon[0]), alt_m=alt)


@st.composite
def lane_patterns(draw, max_lanes=7, min_lanes=3):
    n = draw(st.integers(min_lanes, max_lanes))
    spacing = draw(st.floats(20.0, 250.0))
    length = draw(st.floats(5.2 * R, 900.0))
    axis = draw(st.floats(0.0, 2 * math.pi))
    # lanes drawn by hand wander a little, never into the next lane
    jitter_deg = draw(st.floats(0.0, min(1.5, math.degrees(math.asin(0.2 * spacing / length)))))
    jitter_m = draw(st.floats(0.0, 1.0))
    camera = draw(st.sampled_from(["none", "per-lane", "whole", "digicam"]))
    connector = draw(st.booleans())
    mid = draw(st.booleans())
    turnaround = draw(st.floats(10.0, 60.0)) if camera == "per-lane" and draw(st.booleans()) else 0.0
    jump = draw(st.booleans())
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 31)))
    u = np.array([math.cos(axis), math.sin(axis)])
    v = np.array([-u[1], u[0]])
    c0 = np.array([draw(st.floats(-500, 500)), draw(st.floats(-500, 500))])
    items = [MissionItem(0, 16, 0, lat_deg=LAT0, lon_deg=LON0, alt_m=584.0), _item(22, 0.0, 0.0, alt=50.0, p1=15.0)]
    lanes = []  # (first item index, last item index, [waypoint positions])
    ends = []
    for k in range(n):
        sign = 1.0 if k % 2 == 0 else -1.0
        d = math.radians(rng.uniform(-jitter_deg, jitter_deg))
        w = sign * (u * math.cos(d) + v * math.sin(d))
        centre = c0 + k * spacing * v
        ends.append((centre - 0.5 * length * w, centre + 0.5 * length * w, w))
    a0, _, w0 = ends[0]
    items.append(_item(16, *(a0 - 150.0 * v)))  # the approach, across the lanes' axis
    for k, (a, b, w) in enumerate(ends):
        jit = lambda p: p + rng.uniform(-jitter_m, jitter_m, 2)
        pts = [jit(a)] + ([jit(0.5 * (a + b))] if mid else []) + [jit(b)]
        if turnaround:
            items.append(_item(16, *(pts[0] - turnaround * w)))
        first = len(items)
        for j, p in enumerate(pts):
            last = len(items)
            items.append(_item(16, *p))
            if camera == "digicam":
                items.append(MissionItem(0, DIGICAM, 3))
            if j == 0 and (camera == "per-lane" or (camera == "whole" and k == 0)):
                items.append(MissionItem(0, TRIGG, 3, param1=20.0, param3=1.0))
        if camera == "per-lane" or (camera == "whole" and k == n - 1):
            items.append(MissionItem(0, TRIGG, 3))
        if turnaround:
            items.append(_item(16, *(pts[-1] + turnaround * w)))
        lanes.append((first, last, pts))
        if connector and k + 1 < n:
            b_end, next_start = b, ends[k + 1][0]
            out = draw(st.floats(5.0, 0.4 * spacing))
            items.append(_item(16, *(0.5 * (b_end + next_start) + out * w)))
    if jump:
        items.append(MissionItem(0, JUMP, 3, param1=float(lanes[0][0]), param2=1.0))
    items.append(MissionItem(0, RTL, 3))
    mission = Mission.from_items(items)
    validate_mission(mission)
    return dict(mission=mission, n=n, spacing=spacing, camera=camera, lanes=lanes, turnaround=turnaround,
                mid=mid, connector=connector, jump=jump)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lane_patterns())
def test_generated_lanes_are_recognised_exactly(pat):
    sets = recognise_lanes(pat["mission"], R, FRAME)
    assert len(sets) == 1
    s = sets[0]
    assert [(ln.first, ln.last) for ln in s.lanes] == [(a, b) for a, b, _ in pat["lanes"]]
    assert s.source == ("geometry" if pat["camera"] == "none" else "camera")
    assert abs(s.spacing_m - pat["spacing"]) < 2.5
    assert s.per_lane_camera == (pat["camera"] in ("per-lane", "digicam"))
    ends = lane_ends(sets)
    assert ends == {**{a: "start" for a, _, _ in pat["lanes"]}, **{b: "end" for _, b, _ in pat["lanes"]}}
    for ln, (_, _, pts) in zip(s.lanes, pat["lanes"]):
        assert math.isclose(ln.length_m, math.hypot(*(pts[-1] - pts[0])), rel_tol=1e-6)
        # the turnaround waypoints collinear with a lane between lanes move with it
        inner = ln is not s.lanes[0] and ln is not s.lanes[-1]
        assert len(ln.nodes) == len(pts) + (2 if pat["turnaround"] and inner else 0) \
            or not inner


def _position(it):
    return (round(it.lat_deg, 7), round(it.lon_deg, 7))


def _trigger_states(mission):
    """Camera trigger state in force on the leg that leaves each item (walking the items)."""
    state, out = False, []
    for it in mission.items:
        if it.command == TRIGG:
            state = it.param1 > 0
        out.append(state)
    return out


def _check_reordered(pat, mission):
    """Every lane flown once, along its line, with its camera items; the mission valid."""
    validate_mission(mission)
    items = mission.items
    nav = [j for j, it in enumerate(items) if it.is_nav and it.command == 16]
    where = {}
    for j in nav:
        where.setdefault(_position(items[j]), []).append(j)
    on = _trigger_states(mission)
    orig = pat["mission"].items
    for a, b, pts in pat["lanes"]:
        pa, pb = _position(orig[a]), _position(orig[b])
        assert len(where[pa]) == 1 and len(where[pb]) == 1, "each lane end flown once"
        ja, jb = where[pa][0], where[pb][0]
        lo, hi = min(ja, jb), max(ja, jb)
        between = [j for j in nav if lo < j < hi]
        assert len(between) == len(pts) - 2, "the lane's own waypoints between its ends, nothing else"
        start = ja if ja < jb else jb  # the end flown first
        if pat["camera"] == "per-lane":
            assert items[start + 1].command == TRIGG and items[start + 1].param1 > 0
            assert items[hi + 1].command == TRIGG and items[hi + 1].param1 == 0
        if pat["camera"] in ("per-lane", "whole"):
            # the state on the leg leaving each of the lane's waypoints but its last: after the
            # DO items that follow it
            leaving = [min(k for k in nav + [len(items)] if k > j) - 1 for j in [lo] + between]
            assert all(on[k] for k in leaving), "the camera triggers along every lane"
        if pat["camera"] == "digicam":
            assert all(items[j + 1].command == DIGICAM for j in [lo] + between + [hi])
    for cmd in (TRIGG, DIGICAM):
        assert sum(it.command == cmd for it in items) == sum(it.command == cmd for it in orig)
    if pat["camera"] == "whole":
        assert not on[-1]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lane_patterns(max_lanes=6), st.sampled_from(["alternate", "shortest"]), st.floats(0.6, 2.5))
def test_reordered_missions_fly_every_lane_once_with_its_camera_items(pat, order, radius_over_spacing):
    # the turn radius relative to the spacing decides whether 'alternate' applies
    radius = max(R / 2, radius_over_spacing * pat["spacing"])
    radius = min(radius, R)  # lanes must stay >= 4 radii long (they are >= 5.2 R)
    res = order_lanes(pat["mission"], radius, order, FRAME)
    assert len(res.sets) == 1
    lens = res.lengths_m[0]
    assert lens["shortest"] <= lens["as-drawn"] + 1e-6 and lens["shortest"] <= lens["alternate"] + 1e-6
    flown = res.flown[0]
    assert sorted(i for i, _ in flown) == list(range(pat["n"]))
    if res.orders[0] == "as-drawn":
        assert res.mission is pat["mission"]
        if order == "alternate":
            assert res.sets[0].spacing_m >= 2 * radius
        return
    assert res.orders[0] == order
    _check_reordered(pat, res.mission)
    if pat["jump"]:
        jump = next(it for it in res.mission.items if it.command == JUMP)
        target = res.mission.items[int(jump.param1)]
        # the survey is repeated from the lane flown first, from its lead-in when it has one
        first_lane, rev = flown[0]
        nodes = res.sets[0].lanes[first_lane].nodes
        assert _position(target) == _position(pat["mission"].items[nodes[-1] if rev else nodes[0]])
        a, b, _ = pat["lanes"][first_lane]
        assert set(nodes) >= {a, b}
    # the lengths reported are those of the orders flown
    s = res.sets[0]
    ends = _ends_of(pat["mission"], s)
    entry, exit_point = _entry_exit(pat["mission"], s, FRAME)
    states = [2 * i + int(r) for i, r in flown]
    assert math.isclose(order_length_m(states, ends, radius, entry, exit_point), lens[order], rel_tol=1e-9)


def _ends_of(mission, s):
    P = []
    for ln in s.lanes:
        idx = list(ln.nodes)
        lat = np.array([mission.items[j].lat_deg for j in idx])
        lon = np.array([mission.items[j].lon_deg for j in idx])
        e, n, _ = FRAME.geodetic_to_enu(lat, lon, np.zeros(len(idx)))
        P.append(np.column_stack([e, n]))
    return _ends(s, P)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lane_patterns(max_lanes=5), st.floats(20.0, 50.0))
def test_shortest_is_the_least_of_every_order_and_direction(pat, radius):
    res = order_lanes(pat["mission"], radius, "shortest", FRAME)
    s = res.sets[0]
    assert res.exact[0]
    ends = _ends_of(pat["mission"], s)
    entry, exit_point = _entry_exit(pat["mission"], s, FRAME)
    n = len(s.lanes)
    # every order and direction, each lane-to-lane turn's Dubins length computed once
    turn = {(a, b): order_length_m([a, b], ends, radius) - ends[a][3] - ends[b][3]
            for a in range(2 * n) for b in range(2 * n) if a // 2 != b // 2}
    first = {b: order_length_m([b], ends, radius, entry) for b in range(2 * n)}
    last = {a: order_length_m([a], ends, radius, None, exit_point) - ends[a][3] for a in range(2 * n)}

    def length(states):
        return first[states[0]] + sum(turn[a, b] + ends[b][3] for a, b in zip(states, states[1:])) + last[states[-1]]

    best = min(length([2 * p + d for p, d in zip(perm, dirs)])
               for perm in permutations(range(n)) for dirs in product((0, 1), repeat=n))
    got = res.lengths_m[0]["shortest"]
    assert got <= best + 1e-6 * best
    assert got >= best - 1e-6 * best


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lane_patterns(max_lanes=16, min_lanes=11), st.floats(20.0, 50.0))
def test_many_lanes_take_the_best_of_the_heuristic_orders(pat, radius):
    res = order_lanes(pat["mission"], radius, "shortest", FRAME)
    assert not res.exact[0]
    lens = res.lengths_m[0]
    assert lens["shortest"] <= min(lens["as-drawn"], lens["alternate"]) + 1e-6
    if res.orders[0] == "shortest":
        _check_reordered(pat, res.mission)
        s = res.sets[0]
        states = [2 * i + int(r) for i, r in res.flown[0]]
        entry, exit_point = _entry_exit(pat["mission"], s, FRAME)
        assert math.isclose(order_length_m(states, _ends_of(pat["mission"], s), radius, entry, exit_point),
                            lens["shortest"], rel_tol=1e-9)


def test_sets_of_too_many_lanes_are_flown_as_drawn(monkeypatch):
    import uavspline.mission.lanes as lanes

    items = [MissionItem(0, 16, 0, lat_deg=LAT0, lon_deg=LON0, alt_m=584.0)]
    for k in range(5):
        a, b = (300.0, 800.0) if k % 2 == 0 else (800.0, 300.0)
        items += [_item(16, 30.0 * k, a), _item(16, 30.0 * k, b)]
    m = Mission.from_items(items + [MissionItem(0, RTL, 3)])
    assert order_lanes(m, 50.0, "alternate", FRAME).orders == ("alternate",)
    monkeypatch.setattr(lanes, "MAX_ORDERED_LANES", 4)
    res = order_lanes(m, 50.0, "alternate", FRAME)
    assert res.orders == ("as-drawn",) and "more than the 4 ordered" in res.notes[0] and res.mission is m


# --------------------------------------------------------------------------- real missions


def _read(path):
    from uavspline.mission.formats import read_mission

    # the project's own missions must be there (a missing one fails); shared ones may be absent
    if not Path(path).exists() and ROOT not in Path(path).resolve().parents:
        pytest.skip(f"{path} is not here")
    return read_mission(path)


def test_cmac_grid_lanes_are_found():
    m = _read(real_mission("CMAC-grid.waypoints"))
    (s,) = recognise_lanes(m, 49.35)
    assert s.source == "geometry"
    assert [(ln.first_seq, ln.last_seq) for ln in s.lanes] == [(2, 3), (4, 5), (6, 7), (8, 9), (10, 11), (12, 13),
                                                              (14, 15)]
    assert 98.0 < s.spacing_m < 102.0
    assert all(480.0 < ln.length_m < 510.0 for ln in s.lanes)
    # its DO_JUMP back to the first lane repeats the survey from the lane now flown first
    res = order_lanes(m, 80.0, "alternate")
    assert res.orders == ("alternate",)
    validate_mission(res.mission)
    jump = next(it for it in res.mission.items if it.command == JUMP)
    assert int(jump.param1) == 2
    first_lane, rev = res.flown[0][0]
    ln = s.lanes[first_lane]
    assert _position(res.mission.items[2]) == _position(m.items[ln.last if rev else ln.first])


def test_survey_short_lanes_are_found_from_the_camera_items():
    m = _read(ROOT / "missions" / "survey-short-lanes.waypoints")
    (s,) = recognise_lanes(m, 49.35)
    assert s.source == "camera" and len(s.lanes) == 9 and not s.per_lane_camera
    assert (s.lanes[0].first_seq, s.lanes[-1].last_seq) == (3, 21)
    assert 40.0 < s.spacing_m < 60.0


def test_missions_without_lanes_have_none():
    for name in ("circuit-sharp.waypoints", "climb-steps.waypoints"):
        assert recognise_lanes(_read(ROOT / "missions" / name), 49.35) == ()
    assert recognise_lanes(_read(real_mission("flaps.waypoints")), 49.35) == ()


def test_a_jump_onto_a_connector_keeps_the_drawn_order():
    items = [MissionItem(0, 16, 0, lat_deg=LAT0, lon_deg=LON0, alt_m=584.0)]
    for k in range(4):
        x = 60.0 * k
        a, b = (0.0, 500.0) if k % 2 == 0 else (500.0, 0.0)
        items += [_item(16, x, a), _item(16, x, b)]
        if k < 3:
            items.append(_item(16, x + 30.0, b + (20.0 if b > 0 else -20.0)))  # a connector waypoint
    target = 6  # the second connector waypoint
    assert items[target].command == 16
    items += [MissionItem(0, JUMP, 3, param1=float(target), param2=1.0), MissionItem(0, RTL, 3)]
    m = Mission.from_items(items)
    res = order_lanes(m, 50.0, "alternate", FRAME)
    assert len(res.sets[0].lanes) == 4
    assert res.orders == ("as-drawn",) and "DO_JUMP" in res.notes[0]
    assert res.mission is m


# --------------------------------------------------------------------------- a QGC survey


def _qgc_survey_plan(n=5, spacing=60.0, length=400.0, turnaround=40.0, axis_rad=math.pi / 2, x0=200.0):
    """A .plan as QGroundControl saves a survey: per transect a turnaround point, the entry,
    camera on, the exit, camera off, a turnaround point (TransectStyleComplexItem.Items)."""
    sub = []
    seq = 2

    def simple(cmd, params):
        nonlocal seq
        o = {"autoContinue": True, "command": cmd, "doJumpId": seq, "frame": 3, "params": params,
             "type": "SimpleItem"}
        seq += 1
        return o

    u = np.array([math.cos(axis_rad), math.sin(axis_rad)])
    v = np.array([-u[1], u[0]])

    def wp(x, y):  # x across the lanes, y along them
        e, n_ = -x * v + y * u
        lat, lon, _ = FRAME.enu_to_geodetic(np.array([e]), np.array([n_]), np.array([0.0]))
        return simple(16, [0, 0, 0, None, float(lat[0]), float(lon[0]), 100])

    for k in range(n):
        x = x0 + spacing * k
        y0, y1, t = (0.0, length, -turnaround) if k % 2 == 0 else (length, 0.0, turnaround)
        # (QGC adds no turnaround points for a turnaround distance of 0)
        sub += ([wp(x, y0 + t)] if turnaround else []) + [wp(x, y0), simple(206, [25, 0, 1, 0, 0, 0, 0]),
                                                          wp(x, y1), simple(206, [0, 0, 0, 0, 0, 0, 0])] \
            + ([wp(x, y1 - t)] if turnaround else [])
    takeoff = {"autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
               "params": [15, 0, 0, None, LAT0, LON0, 50], "type": "SimpleItem"}
    survey = {"type": "ComplexItem", "complexItemType": "survey", "version": 5, "angle": 0,
              "flyAlternateTransects": False,
              "TransectStyleComplexItem": {"Items": sub, "TurnAroundDistance": turnaround, "version": 2}}
    rtl = {"autoContinue": True, "command": 20, "doJumpId": seq, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0],
           "type": "SimpleItem"}
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
            "mission": {"cruiseSpeed": 22, "firmwareType": 3, "hoverSpeed": 5, "vehicleType": 1, "version": 2,
                        "plannedHomePosition": [LAT0, LON0, 584], "items": [takeoff, survey, rtl]}}


def test_qgc_survey_lanes_and_alternate_transects(tmp_path):
    from uavspline.mission.formats import read_mission, write_mission

    p = tmp_path / "survey.plan"
    p.write_text(json.dumps(_qgc_survey_plan()))
    m = read_mission(p)
    (s,) = recognise_lanes(m, R, FRAME)
    assert s.source == "plan" and len(s.lanes) == 5 and s.per_lane_camera
    # lanes from entry to exit; every turnaround point moves with its lane, the first and last
    # ones too (inside the survey item)
    assert [(ln.first, ln.last) for ln in s.lanes] == [(3 + 6 * k, 5 + 6 * k) for k in range(5)]
    assert [len(ln.nodes) for ln in s.lanes] == [4] * 5
    assert s.region == (2, 32)
    assert abs(s.spacing_m - 60.0) < 0.5
    res = order_lanes(m, R, "alternate", FRAME)
    assert res.orders == ("alternate",)
    assert [i for i, _ in res.flown[0]] in ([0, 2, 4, 3, 1], [4, 2, 0, 1, 3])
    pat = {"mission": m, "camera": "per-lane",
           "lanes": [(ln.first, ln.last, [0, 0]) for ln in s.lanes]}
    _check_reordered(pat, res.mission)
    out = tmp_path / "alternate.plan"
    write_mission(res.mission, out)
    back = read_mission(out)
    assert [(it.command, _position(it)) for it in back.items] == [(it.command, _position(it))
                                                                  for it in res.mission.items]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(2, 9), st.floats(15.0, 200.0), st.floats(5.2 * R, 1200.0),
       st.one_of(st.just(0.0), st.floats(1.0, 60.0)),
       st.floats(0.0, 2 * math.pi))
def test_generated_qgc_surveys_are_recognised_exactly(tmp_path_factory, n, spacing, length, turnaround, axis):
    from uavspline.mission.formats import read_mission

    p = tmp_path_factory.mktemp("plan") / "survey.plan"
    p.write_text(json.dumps(_qgc_survey_plan(n, spacing, length, turnaround, axis)))
    m = read_mission(p)
    (s,) = recognise_lanes(m, R, FRAME)
    assert s.source == "plan" and len(s.lanes) == n
    per = 6 if turnaround else 4
    first = 3 if turnaround else 2
    assert [(ln.first, ln.last) for ln in s.lanes] == [(first + per * k, first + 2 + per * k) for k in range(n)]
    # every turnaround waypoint moves with its lane
    assert s.region == (2, 2 + per * n)
    assert [len(ln.nodes) for ln in s.lanes] == [4 if turnaround else 2] * n
    assert abs(s.spacing_m - spacing) < 0.01 * spacing + 0.05
    for order in ("alternate", "shortest"):
        res = order_lanes(m, R, order, FRAME)
        if res.orders[0] == "as-drawn":
            continue
        _check_reordered({"mission": m, "camera": "per-lane", "lanes": [(ln.first, ln.last, [0, 0]) for ln in s.lanes]},
                         res.mission)


def test_bad_arguments_are_input_errors():
    from uavspline.errors import InputError
    from uavspline.mission.limits import Limits
    from uavspline.mission.pipeline import smooth_mission

    m = _read(ROOT / "missions" / "survey-short-lanes.waypoints")
    with pytest.raises(InputError, match="lane order must be one of"):
        order_lanes(m, R, "zigzag")
    with pytest.raises(InputError, match="turn_radius_m must be a positive"):
        recognise_lanes(m, 0.0)
    with pytest.raises(InputError, match="lane_order must be one of"):
        smooth_mission(m, Limits(airspeed_m_s=22.0), lane_order="random")


def test_two_lane_sets_are_reordered_each_with_the_jumps_renumbered():
    # two surveys, far apart, each repeated once by a DO_JUMP to its first lane
    items = [MissionItem(0, 16, 0, lat_deg=LAT0, lon_deg=LON0, alt_m=584.0), _item(22, 0.0, 0.0, alt=50.0, p1=15.0)]
    starts, lanes = [], []
    for x0 in (0.0, 2000.0):
        items.append(_item(16, x0 - 150.0, -100.0))
        starts.append(len(items))
        for k in range(5):
            a, b = (300.0, 800.0) if k % 2 == 0 else (800.0, 300.0)
            lanes.append((len(items), len(items) + 1, [np.array([x0 + 40.0 * k, a]), np.array([x0 + 40.0 * k, b])]))
            items += [_item(16, x0 + 40.0 * k, a), _item(16, x0 + 40.0 * k, b)]
        items.append(MissionItem(0, JUMP, 3, param1=float(starts[-1]), param2=1.0))
    items.append(MissionItem(0, RTL, 3))
    m = Mission.from_items(items)
    res = order_lanes(m, 50.0, "alternate", FRAME)
    assert res.orders == ("alternate", "alternate")
    _check_reordered({"mission": m, "camera": "none", "lanes": lanes}, res.mission)
    jumps = [it for it in res.mission.items if it.command == JUMP]
    for jump, s, flown in zip(jumps, res.sets, res.flown):
        lane_i, rev = flown[0]
        ln = s.lanes[lane_i]
        assert _position(res.mission.items[int(jump.param1)]) == _position(m.items[ln.last if rev else ln.first])


# --------------------------------------------------------------------------- smoothing a reordered mission


@pytest.mark.parametrize("order", ["alternate", "shortest"])
def test_smooth_mission_flies_the_lane_order_and_scores_its_lanes(order):
    from uavspline.commands.smooth import summary_lines
    from uavspline.mission.limits import Limits
    from uavspline.mission.pipeline import smooth_mission

    m = _read(ROOT / "missions" / "survey-short-lanes.waypoints")
    res = smooth_mission(m, Limits(airspeed_m_s=22.0), lane_order=order)
    validate_mission(res.mission)
    lo = res.report["lane_order"]
    assert lo["requested"] == order and lo["sets"][0]["order"] == order and lo["sets"][0]["lanes"] == 9
    assert lo["sets"][0]["length_m"][order] < lo["sets"][0]["length_m"]["as-drawn"]
    assert any(f"flown {order}" in line for line in summary_lines(res))
    # the planned path scored against the reordered mission: every lane is a long drawn leg
    sets = recognise_lanes(res.original, res.report["limits"]["turn_radius_m"])
    lanes = {(res.original.items[ln.first].seq, res.original.items[ln.last].seq) for s in sets for ln in s.lanes}
    assert len(lanes) == 9
    legs = {(g.from_seq, g.to_seq): g for g in res.fidelity.legs}
    assert lanes <= set(legs)
    shares = [legs[k].share for k in lanes]
    if order == "alternate":
        # its turns span two spacings, one way round each: the lanes stay flown along their line
        assert min(shares) >= 0.9


def test_smooth_as_drawn_looks_for_no_lanes():
    from uavspline.mission.limits import Limits
    from uavspline.mission.pipeline import smooth_mission

    m = _read(ROOT / "missions" / "survey-short-lanes.waypoints")
    res = smooth_mission(m, Limits(airspeed_m_s=22.0))
    assert res.report["lane_order"] == {"requested": "as-drawn", "sets": None}
    assert res.original is m


def test_cli_lane_order_report_and_bad_choice(tmp_path, capsys):
    from uavspline.cli import main

    out, rep = tmp_path / "out.waypoints", tmp_path / "rep.json"
    src = ROOT / "missions" / "survey-short-lanes.waypoints"
    assert main(["smooth", str(src), "-o", str(out), "--airspeed", "22", "--lane-order", "shortest",
                 "--report", str(rep)]) == 0
    text = capsys.readouterr().out
    assert "lanes: 9 (camera, seqs 3-21" in text and "flown shortest" in text
    got = json.loads(rep.read_text())["lane_order"]["sets"][0]
    assert got["order"] == "shortest" and got["shortest_exact"]
    with pytest.raises(SystemExit) as ei:
        main(["smooth", str(src), "-o", str(tmp_path / "x.waypoints"), "--lane-order", "zigzag"])
    assert ei.value.code == 2
    assert not (tmp_path / "x.waypoints").exists()


def test_the_alternate_order_names_its_stride_in_english(tmp_path, capsys):
    # CMAC-grid's lanes, 100 m apart at the default airframe's 107 m radius: every third lane
    # per pass (the line said "every 3th")
    from uavspline.cli import main

    src = real_mission("CMAC-grid.waypoints")  # the project ships it (sitl_logs/)
    assert main(["smooth", str(src), "-o", str(tmp_path / "out.waypoints"), "--airspeed", "22",
                 "--navl1-period", "15", "--lane-order", "alternate"]) == 0
    text = capsys.readouterr().out
    assert "flown alternate (every 3rd lane per pass)" in text


def test_process_flies_the_lane_order_on_the_vehicle(tmp_path, capsys):
    """``process --lane-order`` against the MAVSDK vehicle: the reordered, smoothed mission is what
    the vehicle holds, and the summary says which order was flown."""
    from uavspline.cli import main
    from uavspline.mission.formats import read_mission
    from uavspline.mavlink.link import connect
    from uavspline.mavlink.sim import SimVehicle
    from uavspline.mavlink.transfer import TransferConfig, compare_missions, download_mission

    original = _read(ROOT / "missions" / "survey-short-lanes.waypoints")
    out, backup = tmp_path / "smoothed.waypoints", tmp_path / "backup.waypoints"
    with SimVehicle(mission=original) as sim:
        rc = main(["process", "--connect", sim.client_url, "--lane-order", "alternate", "-o", str(out),
                   "--backup", str(backup)])
        with connect(sim.client_url) as d:
            on_vehicle = download_mission(d, TransferConfig.fast()).mission
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "lanes: 9 (camera" in text and "flown alternate" in text
    assert compare_missions(read_mission(out), on_vehicle) == []
    assert compare_missions(original, read_mission(backup)) == []
