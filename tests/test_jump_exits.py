"""Legs flown across a DO_JUMP (the exit after its last repeat) and across a DO_LAND_START are
smoothed like any other, and the items that make them keep their meaning.

Checked by walking the written items, independently of the pipeline's own records:

- every DO_JUMP with an exit directly follows the item it followed as drawn (no dense waypoint
  between its source and it: that one would be flown on every lap, the last one too) and targets
  the item it targeted;
- a DO_JUMP that repeats forever is preceded by its source, the DO items after it, then the
  dense waypoints of the curve that closes the loop (flown on every lap, and only there): from
  the source along the leg that reaches it to the target along the leg that leaves it, without
  a corner at either;
- every DO and CONDITION item is kept, in order, with its fields (a DO_LAND_START at its position);
- the nav items after a DO_LAND_START pass every drawn waypoint of the landing that follows it,
  so an RTL/autoland jump to it flies the approach;
- no corner across the exit and the landing: every vertex of the written polyline from the jump's
  source to the landing turns by less than a curve within the bound can (below);
- a DO_JUMP that repeats forever has no exit: what follows it is kept as drawn.

The corner bound. With ``place=False`` the dense waypoints lie on the planned curve, whose
curvature is at most k, and each written leg keeps within the tolerance ``tol`` of the curve
between its ends. A curve with curvature at most k leaving a waypoint at an angle b to the leg
towards the next must stray at least (1 - cos b) / k from that leg's line before it can come
back to it, so b <= acos(1 - tol k) on each side, and the written polyline turns by at most
2 acos(1 - tol k) at a waypoint the curve passes through tangent-continuously (15.7 deg at
tol = 1 m and a 107 m radius). A raw corner (the 34-60 deg corners the exit of circuit-sharp
had, flown by ArduPlane at 42-50 deg of roll in SITL) breaks it.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import uavspline
from uavspline.mission.limits import Limits
from uavspline.mission.model import (DO_CHANGE_SPEED, DO_JUMP, DO_LAND_START, NAV_LAND, NAV_TAKEOFF,
                                     NAV_WAYPOINT, Mission, MissionItem)
from tests.project_data import real_mission

ROOT = Path(__file__).resolve().parents[1]


def _product_limits():
    """The limits ``smooth --airspeed 22`` plans with: the default airframe (107 m radius)."""
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    return Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME)


LIM = _product_limits()
#: ... and the ideal airframe of the formula (a 49 m radius: tighter turns, other plans)
LIMITS = {"airframe-default": LIM, "ideal": Limits(airspeed_m_s=22.0)}


def _read(path):
    if not path.exists():
        pytest.skip(f"{path} absent")
    return uavspline.read_mission(path)


def _is_nav(it):
    return it.command < 95  # MAV_CMD_NAV_LAST


def _positioned(it):
    return _is_nav(it) and (it.lat_deg, it.lon_deg) != (0.0, 0.0) and math.isfinite(it.lat_deg)


def _fields(it):
    """What an item is, but its seq (and a DO_JUMP's target, renumbered)."""
    p1 = None if it.command == DO_JUMP else it.param1
    return (it.command, it.frame, p1, it.param2, it.param3, it.param4, it.lat_deg, it.lon_deg, it.alt_m,
            it.autocontinue)


def _source_of(items, j, skip=0):
    """The nav item a DO_JUMP at ``j`` follows, and the DO items between them (walking back),
    after ``skip`` nav items right before the jump (a forever jump's connector)."""
    between = []
    k = j - 1 - skip
    while k >= 0 and not _is_nav(items[k]):
        between.append(_fields(items[k]))
        k -= 1
    return k, between


def _connector_length(items, jo):
    """How many dense waypoints right before the forever DO_JUMP at ``jo`` (written) close its
    loop: the plain waypoints between it and the last DO item or drawn node before it."""
    k = jo - 1
    while k >= 0 and items[k].command == NAV_WAYPOINT and items[k].param1 == 0.0 and _positioned(items[k]):
        k -= 1
    return jo - 1 - k


def _check_items(m_in, m_out):
    """The structural constraints (module docstring), on the written items."""
    a, b = m_in.items, m_out.items
    # every DO/CONDITION item kept, in order, with its fields
    assert [_fields(it) for it in a if not _is_nav(it)] == [_fields(it) for it in b if not _is_nav(it)]
    jumps_in = [j for j, it in enumerate(a) if it.command == DO_JUMP]
    jumps_out = [j for j, it in enumerate(b) if it.command == DO_JUMP]
    for ji, jo in zip(jumps_in, jumps_out):
        si, between_in = _source_of(a, ji)
        skip = 0
        if a[ji].param2 == -1:
            # the connector: dense waypoints right before the jump, after the source and its DO
            # items (all of one run: as many as make the written source match the drawn one)
            skip = next(k for k in range(_connector_length(b, jo) + 1)
                        if _fields(b[_source_of(b, jo, k)[0]]) == _fields(a[si])
                        and _source_of(b, jo, k)[1] == between_in)
        so, between_out = _source_of(b, jo, skip)
        # right after its source (the same item, no dense waypoint between) ...
        assert between_in == between_out
        assert si >= 0 and so >= 0 and _fields(a[si]) == _fields(b[so]), (ji, jo)
        # ... and to the same item
        assert _fields(b[int(b[jo].param1)]) == _fields(a[int(a[ji].param1)])
        assert b[jo].param2 == a[ji].param2
    uavspline.validate_mission(m_out)


def _en(frame, items):
    e, n, _ = frame.geodetic_to_enu([it.lat_deg for it in items], [it.lon_deg for it in items],
                                    [0.0] * len(items))
    return np.column_stack([e, n])


def _turns_deg(P):
    """Heading change at each interior vertex of the polyline ``P`` (degrees)."""
    d = np.diff(P, axis=0)
    d = d[np.hypot(*d.T) > 1e-6]
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.degrees(np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi))


def _corner_bound_deg(res):
    tol, k = res.report["tolerance_m"], res.report["limits"]["k_h_1_m"]
    return math.degrees(2.0 * math.acos(1.0 - tol * k))


def _exit_polyline(m_in, res, jump_in):
    """The written nav polyline flown from a DO_JUMP's source on, after its last repeat: the
    lap's last written waypoint before the source, the source, then every positioned nav
    item after the DO_JUMP up to the first nav item that is not a plain waypoint."""
    b = res.mission.items
    jo = [j for j, it in enumerate(b) if it.command == DO_JUMP][
        [j for j, it in enumerate(m_in.items) if it.command == DO_JUMP].index(jump_in)]
    so, _ = _source_of(b, jo)
    chain = [b[so - 1], b[so]]
    for it in b[jo + 1:]:
        if not _is_nav(it):
            continue
        chain.append(it)
        if it.command != NAV_WAYPOINT:
            break
    return _en(res.frame, chain), jo


MISSIONS = [(ROOT / "missions" / "circuit-sharp.waypoints", 13), (real_mission("flaps.waypoints"), 6),
            (real_mission("Dalby-OBC2016.waypoints"), 14)]


@pytest.mark.parametrize("limits", sorted(LIMITS))
@pytest.mark.parametrize("path,jump", MISSIONS, ids=[p.stem for p, _ in MISSIONS])
def test_the_exit_is_flown_without_a_corner_and_the_items_keep_their_meaning(path, jump, limits):
    m = _read(path)
    res = uavspline.smooth_mission(m, LIMITS[limits], max_items=0, place=False)
    _check_items(m, res.mission)
    P, _ = _exit_polyline(m, res, jump)
    assert len(P) > 6  # the exit has dense waypoints (it had none: a straight leg to the next node)
    bound = _corner_bound_deg(res)
    turns = _turns_deg(P)
    assert turns.max() <= bound * (1 + 1e-6), (turns.max(), bound)
    # the lap: the last pass arrives at the source along the jump leg, as every repeat leaves it
    src = P[1]
    tgt = _en(res.frame, [res.mission.items[int(next(it for it in res.mission.items
                                                     if it.command == DO_JUMP).param1)]])[0]
    back = np.vstack([P[0], src, tgt])
    assert _turns_deg(back)[0] <= bound / 2 * (1 + 1e-6)
    # the curve of the exit run starts at the source along the jump leg (the run's own record)
    run = next(r for r in res.runs if r.first_seq == m.items[jump - 1].seq)
    d = np.asarray(run.path.horizontal.spline(0.0, 1), dtype=float)
    leg = tgt - src
    assert np.dot(d, leg) / (np.hypot(*d) * np.hypot(*leg)) > 1 - 1e-6
    assert run.path.horizontal.max_curvature <= res.report["limits"]["k_h_1_m"] * (1 + 1e-6)


@pytest.mark.parametrize("path,jump", MISSIONS, ids=[p.stem for p, _ in MISSIONS])
def test_with_the_default_options_the_items_keep_their_meaning(path, jump):
    # the dense waypoints placed for ArduPlane's L1 (the default) change nothing of the above
    m = _read(path)
    res = uavspline.smooth_mission(m, LIM)
    _check_items(m, res.mission)
    P, jo = _exit_polyline(m, res, jump)
    assert len(P) > 6
    assert res.report["turns"] == "fidelity"


@pytest.mark.parametrize("path", [ROOT / "missions" / "circuit-sharp.waypoints", real_mission("flaps.waypoints")],
                         ids=["circuit-sharp", "flaps"])
def test_a_jump_to_the_land_start_flies_the_approach(path):
    m = _read(path)
    res = uavspline.smooth_mission(m, LIM, max_items=0, place=False)
    a, b = m.items, res.mission.items
    li = next(j for j, it in enumerate(a) if it.command == DO_LAND_START)
    lo = next(j for j, it in enumerate(b) if it.command == DO_LAND_START)
    assert (b[lo].lat_deg, b[lo].lon_deg, b[lo].alt_m) == (a[li].lat_deg, a[li].lon_deg, a[li].alt_m)
    after = [it for it in b[lo + 1:] if _positioned(it)]
    assert after[-1].command == NAV_LAND
    assert sum(it.command == NAV_WAYPOINT for it in after) > len(after) // 2  # the approach's dense waypoints
    P = _en(res.frame, after)
    # a jump to the DO_LAND_START flies from wherever the aircraft is to the first of them, then
    # on: that polyline passes every drawn waypoint of the landing within the pass distance
    # (plus the tolerance the written legs keep to the curve)
    from uavspline.geometry.turnplan import PASS_M
    for w in _en(res.frame, [it for it in a[li + 1:] if _positioned(it)]):
        d = P[1:] - P[:-1]
        t = np.clip(np.einsum("ij,ij->i", w - P[:-1], d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
        dist = np.hypot(*(P[:-1] + t[:, None] * d - w).T).min()
        assert dist <= PASS_M + res.report["tolerance_m"] + 1e-6, dist


def _loop_polyline(m, res):
    """The written polyline a forever DO_JUMP's lap is flown along across the jump: from the nav
    item before its source, through the source and the connector's dense waypoints, to the
    target and the nav item after it."""
    b = res.mission.items
    jo = next(j for j, it in enumerate(b) if it.command == DO_JUMP)
    nav = [j for j in range(jo) if _positioned(b[j])]
    ji = next(j for j, it in enumerate(m.items) if it.command == DO_JUMP)
    n_conn = next(k for k in range(_connector_length(b, jo) + 1)
                  if _fields(b[_source_of(b, jo, k)[0]]) == _fields(m.items[_source_of(m.items, ji)[0]]))
    so = _source_of(b, jo, n_conn)[0]
    t = int(b[jo].param1)
    after_t = next(j for j in range(t + 1, len(b)) if _positioned(b[j]))
    before_s = max(j for j in nav if j < so)
    seq = [before_s, so] + nav[len(nav) - n_conn:] + [t, after_t]
    return _en(res.frame, [b[j] for j in seq])


def test_a_forever_jump_closes_its_loop_with_a_curve_and_the_lanes_are_flown():
    # CMAC-grid: the last lane (14 -> 15, north) and the first (2 -> 3, north) are flown along
    # their lines to the jump and from it; the turns of the jump are made between them, by the
    # dense waypoints before the DO_JUMP (before this connector they were made in the lanes:
    # 14 -> 15 followed 0 %, 2 -> 3 38 %)
    from uavspline.mission.fidelity import mission_fidelity

    m = _read(real_mission("CMAC-grid.waypoints"))
    res = uavspline.smooth_mission(m, LIM, place=False)
    _check_items(m, res.mission)
    b = res.mission.items
    jo = next(j for j, it in enumerate(b) if it.command == DO_JUMP)
    assert _connector_length(b, jo) >= 3
    assert _turns_deg(_loop_polyline(m, res)).max() <= _corner_bound_deg(res) * (1 + 1e-6)
    fid = mission_fidelity(m, res.mission, turn_radius_m=LIM.turn_radius_m)
    share = {(leg.from_seq, leg.to_seq): leg.share for leg in fid.legs}
    assert share[(14, 15)] >= 0.9 and share[(2, 3)] >= 0.9, share


def test_a_jump_that_repeats_forever_has_no_exit():
    # CMAC-grid: DO_JUMP to 2 forever, then waypoint 17, never flown: kept as drawn, no dense
    # waypoint after the jump
    m = _read(real_mission("CMAC-grid.waypoints"))
    res = uavspline.smooth_mission(m, LIM)
    _check_items(m, res.mission)
    b = res.mission.items
    jo = next(j for j, it in enumerate(b) if it.command == DO_JUMP)
    assert [_fields(it) for it in b[jo + 1:]] == [_fields(it) for it in m.items[17:]]


# ------------------------------------------------------------------ any lap a user could draw

@st.composite
def laps(draw):
    """Home, a takeoff, a lap of 3-6 waypoints flown again by a DO_JUMP (repeat 1, 2 or forever),
    DO items after the jump, maybe a DO_LAND_START with a position, 1-3 waypoints and a landing;
    waypoints 250-900 m apart in random directions."""
    from uavspline import LocalFrame

    f0 = LocalFrame(-35.363262, 149.165237)
    rng_pts = []
    p = np.array([0.0, 400.0])
    n_lap = draw(st.integers(3, 6))
    n_after = draw(st.integers(1, 3))
    for _ in range(1 + n_lap + n_after):
        ang = draw(st.floats(0, 2 * math.pi))
        dist = draw(st.floats(250.0, 900.0))
        p = p + dist * np.array([math.cos(ang), math.sin(ang)])
        rng_pts.append(p.copy())

    def wp(e, n, cmd=NAV_WAYPOINT, alt=100.0):
        la, lo, _ = f0.enu_to_geodetic([e], [n], 0.0)
        return MissionItem(seq=0, command=cmd, frame=3, lat_deg=float(la[0]), lon_deg=float(lo[0]), alt_m=alt)

    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=-35.363262, lon_deg=149.165237,
                         alt_m=584.0),
             MissionItem(seq=0, command=NAV_TAKEOFF, frame=3, param1=15.0, alt_m=40.0)]
    items += [wp(*q) for q in rng_pts[:1 + n_lap]]
    target = 2 + draw(st.integers(1, n_lap - 1))  # a lap of at least two legs
    repeat = draw(st.sampled_from([1.0, 2.0, -1.0]))
    items.append(MissionItem(seq=0, command=DO_JUMP, frame=0, param1=float(target), param2=repeat))
    if draw(st.booleans()):
        items.append(MissionItem(seq=0, command=DO_CHANGE_SPEED, frame=0, param2=18.0))
    land_start = draw(st.booleans())
    at_land = draw(st.integers(0, n_after - 1)) if land_start else None
    for k, q in enumerate(rng_pts[1 + n_lap:]):
        if k == at_land:
            items.append(MissionItem(seq=0, command=DO_LAND_START, frame=3, lat_deg=items[-1].lat_deg or -35.36,
                                     lon_deg=items[-1].lon_deg or 149.16, alt_m=0.0))
        items.append(wp(*q))
    last = rng_pts[-1] + draw(st.floats(300.0, 800.0)) * np.array([1.0, 0.0])
    items.append(wp(*last, NAV_LAND, 0.0))
    return Mission.from_items(items), len(items) - len(rng_pts[1 + n_lap:]) - 1 - (1 if land_start else 0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(laps())
def test_property_every_exit_is_flown_without_a_corner(case):
    m, _ = case
    res = uavspline.smooth_mission(m, LIM, max_items=0, place=False)
    assume(not any("left as drawn" in w for w in res.warnings))
    _check_items(m, res.mission)
    jump = next(j for j, it in enumerate(m.items) if it.command == DO_JUMP)
    b = res.mission.items
    jo = next(j for j, it in enumerate(b) if it.command == DO_JUMP)
    if m.items[jump].param2 == -1:
        # forever: no curve crosses the jump, the nav item after it is the drawn one (what
        # follows it is never flown) ...
        first_in = next(it for it in m.items[jump + 1:] if _is_nav(it))
        first_out = next(it for it in b[jo + 1:] if _is_nav(it))
        assert _fields(first_out) == _fields(first_in)
        # ... and the loop is flown without a corner: the source, the connector, the target
        assert _turns_deg(_loop_polyline(m, res)).max() <= _corner_bound_deg(res) * (1 + 1e-6)
        return
    assert all(r.dense.tolerance_met for r in res.runs if r.dense is not None)
    P, _ = _exit_polyline(m, res, jump)
    bound = _corner_bound_deg(res)
    assert _turns_deg(P).max() <= bound * (1 + 1e-6)


def test_a_takeoff_leg_turning_onto_a_jump_targets_leg_turns_wider_while_it_climbs():
    # CMAC-grid: the takeoff's leg ends along the first lane (2 -> 3, the loop's target), a
    # turn of ~170 deg made while still climbing from 50 to 100 m: ArduPlane flies it faster
    # than level and rolled to 41.2 deg in SITL at the level radius. It is planned at
    # CLIMB_TURN_RADIUS_FACTOR times the radius; the level runs at the radius itself
    from oracle import max_curvature_scipy
    from uavspline.mission import pipeline

    m = _read(real_mission("CMAC-grid.waypoints"))
    res = uavspline.smooth_mission(m, LIM, place=False)
    k = res.report["limits"]["k_h_1_m"]
    peaks = {}
    for r in res.runs:
        if r.path is None:
            continue
        first = m.items[r.run.nodes[0]].command
        peaks.setdefault(first == NAV_TAKEOFF, []).append(max_curvature_scipy(r.path.horizontal.spline))
    (climb,) = peaks[True]
    assert climb <= k / pipeline.CLIMB_TURN_RADIUS_FACTOR * (1 + 1e-6)
    assert climb >= 0.9 * k / pipeline.CLIMB_TURN_RADIUS_FACTOR  # a turn at that radius, not straight
    assert max(peaks[False]) > k / pipeline.CLIMB_TURN_RADIUS_FACTOR


def test_a_forever_jump_to_a_do_item_after_a_takeoff_flies_no_takeoff_leg_on_every_lap():
    # the takeoff has no position (CMAC-grid's kind) and the jump lands on the DO item between it
    # and the first waypoint: the takeoff leg's dense waypoints came after that DO item, so every
    # lap flew them (a loop back towards home) before the first waypoint
    from uavspline import LocalFrame

    f0 = LocalFrame(-35.363262, 149.165237)

    def wp(e, n):
        la, lo, _ = f0.enu_to_geodetic([e], [n], 0.0)
        return MissionItem(0, NAV_WAYPOINT, 3, lat_deg=float(la[0]), lon_deg=float(lo[0]), alt_m=100.0)

    items = [MissionItem(0, NAV_WAYPOINT, 0, lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0),
             MissionItem(0, NAV_TAKEOFF, 3, param1=15.0, alt_m=50.0),
             MissionItem(0, DO_CHANGE_SPEED, 0, param1=1.0, param2=20.0),
             wp(400.0, 300.0), wp(800.0, 300.0), wp(800.0, 700.0), wp(400.0, 700.0),
             MissionItem(0, DO_JUMP, 0, param1=2.0, param2=-1.0)]
    m = Mission.from_items(items)
    res = uavspline.smooth_mission(m, LIM)
    _check_items(m, res.mission)
    b = res.mission.items
    jo = next(j for j, it in enumerate(b) if it.command == DO_JUMP)
    t = int(b[jo].param1)
    assert b[t].command == DO_CHANGE_SPEED
    # from where the jump lands, the next nav item is the drawn first waypoint
    assert _fields(b[t + 1]) == _fields(items[3])
