"""Runs and reassembly: real missions (expected runs worked out by hand from the rules) and
hypothesis properties (every non-waypoint item survives in order, DO_JUMPs keep their target)."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavspline.errors import InputError
from uavspline.mission.model import (DO_CHANGE_SPEED, DO_JUMP, DO_LAND_START, NAV_LAND, NAV_LOITER_TURNS,
                               NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_VTOL_TAKEOFF, NAV_WAYPOINT, Mission,
                               MissionItem)
from uavspline.mission.runs import (DenseRun, Run, RunSplit, _is_positioned, jump_legs, jump_targets, reassemble,
                            split_runs, with_leg_runs)
from uavspline.mission.validate import validate_mission
from tests.project_data import real_mission

CONDITION_DELAY = 112


def _read(name):
    from uavspline import read_mission
    p = real_mission(name)
    if not p.exists():
        pytest.skip(f"{p} absent")
    return read_mission(p)


def _runs(m, pins=()):
    split = split_runs(m, pins)
    return [(m.items[r.nodes[0]].seq, m.items[r.nodes[-1]].seq) for r in split.runs], split


def test_cmac_grid_runs_end_at_the_jump_and_start_at_its_target():
    m = _read("CMAC-grid.waypoints")
    runs, split = _runs(m)
    # takeoff at 0/0 is not a point; WP2 is the DO_JUMP target; WP15 precedes the DO_JUMP,
    # which repeats forever: WP17 after it is never flown, no leg crosses it
    assert runs == [(2, 15)]
    assert split.anchors[2] == "jump-target" and split.anchors[15] == "jump-source"
    assert (15, 17) not in split.legs


def test_dalby_runs_vtol_jump_and_speed_change():
    m = _read("Dalby-OBC2016.waypoints")
    runs, split = _runs(m)
    # the first waypoint after each VTOL takeoff (1, 20) starts a run: it is flown to direct
    # from wherever the climb ends, the takeoff's own lat/lon is ignored
    # the exit after the jump's last repeat (13, DO_JUMP 14, 15) starts a run at the jump's source
    assert runs == [(2, 9), (9, 13), (13, 19), (22, 34)]
    assert split.anchors[2] == split.anchors[22] == "after-takeoff"
    assert split.anchors[13] == "jump-source" and split.anchors[9] == "jump-target"
    # DO_CHANGE_SPEED 31 follows interior waypoint 30: it is carried with the run
    assert split.trailing[30] == (31,)
    # DO_CHANGE_SPEED 16 follows waypoint 15, now interior to the exit's run: carried with it
    assert split.trailing[15] == (16,)


def test_flaps_exit_crosses_the_jump_and_the_land_start():
    # 5, DO_JUMP 6 (to 2, three times), DO_LAND_START 7, 8: after the last lap ArduPlane flies
    # from 5 straight on to 8 (a DO_LAND_START is no nav target): that exit is a leg, the curve
    # of the landing approach starts at the jump's source
    m = _read("flaps.waypoints")
    runs, split = _runs(m)
    assert runs == [(2, 5), (5, 11)]
    assert split.anchors[5] == "jump-source"
    assert (5, 8) in split.legs
    assert 5 not in split.trailing  # the DO_JUMP stays right after its source


def test_circuit_sharp_exit_and_land_start_are_one_run():
    # 12, DO_JUMP 13 (to 3, once), 14, DO_LAND_START 15 (with a position), 16 .. LAND 19
    from tests.project_data import ROOT
    from uavspline import read_mission
    m = read_mission(ROOT / "missions" / "circuit-sharp.waypoints")
    runs, split = _runs(m)
    assert runs == [(3, 12), (12, 19)]
    assert split.runs[1].nodes == (12, 14, 16, 17, 18, 19)
    assert split.anchors[12] == "jump-source" and split.anchors[3] == "after-takeoff"  # and jump target
    assert {(12, 14), (14, 16)} <= set(split.legs)
    assert split.trailing[14] == (15,)  # the DO_LAND_START goes with the corner at 14


def test_ap_terrain_frame_change_and_takeoff_here():
    m = _read("ap-terrain.waypoints")
    runs, split = _runs(m)
    # 2,3 (terrain frame) have no interior waypoint; 5 (relative frame) starts 5-6-LAND 7
    assert runs == [(5, 7)]
    assert 1 not in split.anchors  # takeoff at 0/0 is never a point


def _wp(lat, lon, alt=100.0, frame=3, **kw):
    return MissionItem(seq=0, command=NAV_WAYPOINT, frame=frame, lat_deg=lat, lon_deg=lon, alt_m=alt, **kw)


def _simple():
    items = [_wp(-35.0, 149.0, 0.0, frame=0)]  # home
    items += [_wp(-35.0 + 0.001 * i, 149.0 + 0.001 * (i % 2)) for i in range(1, 7)]
    return Mission.from_items(items)


def test_pin_splits_a_run_and_bad_pins_are_refused():
    m = _simple()
    assert _runs(m)[0] == [(1, 6)]
    assert _runs(m, pins=[3])[0] == [(1, 3), (3, 6)]
    with pytest.raises(InputError, match="--pin 99"):
        split_runs(m, pins=[99])
    with pytest.raises(InputError, match="--pin 0"):
        split_runs(m, pins=[0])  # home


def test_hold_time_and_no_autocontinue_are_anchors():
    m = _simple()
    items = list(m.items)
    items[3] = _wp(items[3].lat_deg, items[3].lon_deg, param1=5.0)
    items[5] = _wp(items[5].lat_deg, items[5].lon_deg, autocontinue=0)
    runs, split = _runs(Mission.from_items(items))
    assert runs == [(1, 3), (3, 5)]
    assert split.anchors[3] == "hold-time" and split.anchors[5] == "no-autocontinue"


def test_reassemble_places_do_items_after_the_chosen_dense_waypoint_and_remaps_jumps():
    items = [_wp(-35.0, 149.0, 0.0, frame=0),
             MissionItem(seq=0, command=NAV_TAKEOFF, alt_m=30.0),
             _wp(-35.000, 149.000), _wp(-35.001, 149.000),
             MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=18.0),
             _wp(-35.001, 149.001), _wp(-35.002, 149.001),
             MissionItem(seq=0, command=DO_JUMP, param1=2.0, param2=-1.0)]
    m = Mission.from_items(items)
    split = split_runs(m)
    assert [(r.nodes[0], r.nodes[-1]) for r in split.runs] == [(2, 6)]
    dense = [_wp(-35.0, 149.0005 + 1e-5 * k) for k in range(4)]
    # interior nodes 3 and 5; the DO item of node 3 goes after dense waypoint 1
    new, origin = reassemble(m, split, [DenseRun(items=dense, attach=[1, 2])])
    cmds = [it.command for it in new.items]
    assert cmds == [16, 22, 16, 16, 16, DO_CHANGE_SPEED, 16, 16, 16, DO_JUMP]
    assert new.items[-1].param1 == 2.0 and origin[2] == 2
    validate_mission(new)


def test_a_leg_run_inserts_its_dense_waypoints_before_its_last_node():
    # home, takeoff at 0/0, A, DO_CHANGE_SPEED, B (pinned), C, D, DO_JUMP -> B: the leg from the
    # takeoff to A and the leg A -> B become runs of two nodes; their dense waypoints go right
    # before A and B, after the DO items of the node before (which still run when it is left)
    items = [_wp(-35.0, 149.0, 0.0, frame=0),
             MissionItem(seq=0, command=NAV_TAKEOFF, alt_m=30.0),
             _wp(-35.000, 149.000),
             MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=18.0),
             _wp(-35.001, 149.000), _wp(-35.001, 149.001), _wp(-35.002, 149.001),
             MissionItem(seq=0, command=DO_JUMP, param1=4.0, param2=-1.0)]
    m = Mission.from_items(items)
    split = split_runs(m, pins=[4])
    assert [r.nodes for r in split.runs] == [(4, 5, 6)]
    with pytest.raises(InputError, match="not a leg"):
        with_leg_runs(split, [(4, 5)], m)  # inside a run
    with pytest.raises(InputError, match="not a leg"):
        with_leg_runs(split, [(2, 5)], m)  # not consecutive
    both = with_leg_runs(split, [(2, 4), (1, 2)], m)
    assert [r.nodes for r in both.runs] == [(1, 2), (2, 4), (4, 5, 6)]
    a = [_wp(-35.0, 149.0005 + 1e-5 * k) for k in range(2)]
    b = [_wp(-35.0005, 149.0 + 1e-5 * k) for k in range(3)]
    c = [_wp(-35.0015, 149.001)]
    new, origin = reassemble(m, both, [DenseRun(items=a), DenseRun(items=b), DenseRun(items=c, attach=[0])])
    cmds = [it.command for it in new.items]
    assert cmds == [16, 22, 16, 16, 16, DO_CHANGE_SPEED, 16, 16, 16, 16, 16, 16, DO_JUMP]
    assert origin.tolist() == [0, 1, -1, -1, 2, 3, -1, -1, -1, 4, -1, 6, 7]
    assert new.items[-1].param1 == 9.0  # the jump still targets B
    validate_mission(new)


def test_reassemble_from_columns_numbers_dense_items_around_the_do_items_like_from_items():
    # the columns form (template + arrays) must give the mission the items form gives, DO
    # items between dense waypoints, before the first and after the last included
    items = [_wp(-35.0, 149.0, 0.0, frame=0), _wp(-35.000, 149.000), _wp(-35.001, 149.000),
             MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=18.0),
             MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=19.0),
             _wp(-35.001, 149.001), MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=20.0),
             _wp(-35.002, 149.001), MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=21.0),
             _wp(-35.002, 149.002), _wp(-35.003, 149.002)]
    m = Mission.from_items(items)
    split = split_runs(m)
    assert [len(r.interior) for r in split.runs] == [4]
    lat = -35.0005 - 1e-5 * np.arange(6)
    lon = 149.0005 + 1e-5 * np.arange(6)
    tmpl = MissionItem(seq=0, command=NAV_WAYPOINT, frame=3)
    listed = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=3, lat_deg=a, lon_deg=b, param2=3.0)
              for a, b in zip(lat, lon)]
    for attach in ([-1, 2, 2, 5], [0, 0, 3, 4], [-1, -1, -1, -1], [5, 5, 5, 5]):
        a, oa = reassemble(m, split, [DenseRun(items=listed, attach=attach)])
        cols = {"lat_deg": lat, "lon_deg": lon, "param2": np.full(6, 3.0)}
        b, ob = reassemble(m, split, [DenseRun(attach=attach, template=tmpl, columns=cols)])
        assert a == b and oa.tolist() == ob.tolist()
        assert [it.seq for it in b.items] == list(range(len(b)))
        validate_mission(b)


# ------------------------------------------------------------------------------ properties
KINDS = ["wp", "wp", "wp", "wp", "wp10", "hold", "takeoff_here", "takeoff", "land", "loiter", "rtl",
         "speed", "delay", "jump", "land_start"]


@st.composite
def missions(draw):
    n = draw(st.integers(min_value=1, max_value=28))
    kinds = draw(st.lists(st.sampled_from(KINDS), min_size=n, max_size=n))
    has_home = draw(st.booleans())
    items = [_wp(-35.0, 149.0, 0.0, frame=0)] if has_home else []
    for i, k in enumerate(kinds):
        lat, lon = -35.0 + 0.0007 * i, 149.0 + 0.0005 * ((i * 7) % 5)
        if k == "wp":
            items.append(_wp(lat, lon))
        elif k == "wp10":
            items.append(_wp(lat, lon, frame=10))
        elif k == "hold":
            items.append(_wp(lat, lon, param1=3.0))
        elif k == "takeoff_here":
            items.append(MissionItem(seq=0, command=NAV_TAKEOFF, alt_m=40.0))
        elif k == "takeoff":
            items.append(MissionItem(seq=0, command=NAV_TAKEOFF, lat_deg=lat, lon_deg=lon, alt_m=40.0))
        elif k == "land":
            items.append(MissionItem(seq=0, command=NAV_LAND, lat_deg=lat, lon_deg=lon))
        elif k == "loiter":
            items.append(MissionItem(seq=0, command=NAV_LOITER_TURNS, param1=2, lat_deg=lat, lon_deg=lon, alt_m=80))
        elif k == "rtl":
            items.append(MissionItem(seq=0, command=NAV_RETURN_TO_LAUNCH))
        elif k == "speed":
            items.append(MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=float(i)))
        elif k == "delay":
            items.append(MissionItem(seq=0, command=CONDITION_DELAY, param1=float(i)))
        elif k == "land_start":
            items.append(MissionItem(seq=0, command=DO_LAND_START, lat_deg=lat, lon_deg=lon))
        else:
            items.append(MissionItem(seq=0, command=DO_JUMP, param1=-1.0, param2=2.0))
    first = 1 if has_home else 0
    # DO_JUMP targets: any other non-home item
    fixed = []
    for i, it in enumerate(items):
        if it.command == DO_JUMP:
            choices = [j for j in range(first, len(items)) if j != i]
            if not choices:
                it = MissionItem(seq=0, command=DO_CHANGE_SPEED, param2=1.0)
            else:
                it = MissionItem(seq=0, command=DO_JUMP, param1=float(draw(st.sampled_from(choices))),
                                 param2=draw(st.sampled_from([2.0, 2.0, -1.0, 0.0])))
        fixed.append(it)
    pins = []
    m = Mission.from_items(fixed, has_home=has_home)
    candidates = [i for i, it in enumerate(m.items) if it.command == NAV_WAYPOINT and i >= first]
    if candidates:
        pins = draw(st.lists(st.sampled_from(candidates), max_size=2, unique=True))
    return m, pins


@st.composite
def missions_and_dense(draw):
    m, pins = draw(missions())
    split = split_runs(m, pins)
    dense = []
    for r, run in enumerate(split.runs):
        k = draw(st.integers(min_value=0, max_value=5))
        its = [_wp(-36.0 - 0.0001 * j, 148.0 - 0.0001 * r, frame=run.frame) for j in range(k)]
        att = sorted(draw(st.lists(st.integers(min_value=-1, max_value=max(k - 1, -1)),
                                   min_size=len(run.interior), max_size=len(run.interior))))
        dense.append(DenseRun(items=its, attach=att))
    return m, pins, split, dense


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(missions_and_dense())
def test_property_items_survive_in_order_and_jumps_keep_their_target(case):
    m, pins, split, dense = case
    validate_mission(m)
    new, origin = reassemble(m, split, dense)
    replaced_nodes = {i for run in split.runs for i in run.interior}
    # every item that is not a replaced waypoint survives, once, in the same order
    kept = [i for i in range(len(m.items)) if i not in replaced_nodes]
    assert [int(o) for o in origin if o >= 0] == kept
    for out_i, o in enumerate(origin):
        if o < 0:
            assert new.items[out_i].command == NAV_WAYPOINT
            continue
        a, b = m.items[o], new.items[out_i]
        if a.command == DO_JUMP:
            # the jump still points at the same logical item
            assert origin[int(b.param1)] == int(a.param1)
            assert b.param2 == a.param2
        else:
            assert (a.command, a.param1, a.lat_deg, a.lon_deg, a.alt_m) == (b.command, b.param1, b.lat_deg,
                                                                          b.lon_deg, b.alt_m)
    assert len(new.items) == len(m.items) - len(replaced_nodes) + sum(len(d.items) for d in dense)
    assert new.has_home == m.has_home
    validate_mission(new)


def _breaks_between(m, a, b, targets):
    """Independent restatement of what must not lie inside a run between nodes a and b: a nav
    item, a jump target, a DO_JUMP that repeats forever, or two DO_JUMPs (a DO_LAND_START and a
    DO_JUMP with an exit are crossed)."""
    jumps = 0
    for j in range(a + 1, b):
        it = m.items[j]
        if it.is_nav or j in targets:
            return True
        if it.command == DO_JUMP:
            jumps += 1
            if it.param2 == -1 or jumps > 1:
                return True
    return False


def _is_jump_source(m, i):
    """Whether a DO_JUMP follows item i with only DO/CONDITION items between."""
    j = i + 1
    while j < len(m.items) and not m.items[j].is_nav:
        if m.items[j].command == DO_JUMP:
            return True
        j += 1
    return False


@settings(max_examples=150, deadline=None)
@given(missions())
def test_property_runs_are_plain_waypoints_between_anchors(case):
    m, pins = case
    split = split_runs(m, pins)
    targets = {int(it.param1) for it in m.items if it.command == DO_JUMP}
    interior_all = set()
    for run in split.runs:
        assert len(run.nodes) >= 3
        for a, b in zip(run.nodes[:-1], run.nodes[1:]):
            assert not _breaks_between(m, a, b, targets)
            assert m.items[a].frame == m.items[b].frame == run.frame
        for i in run.interior:
            it = m.items[i]
            assert it.command == NAV_WAYPOINT and it.param1 == 0 and it.has_position
            assert i not in targets and i not in pins and i not in split.anchors
            assert not _is_jump_source(m, i)  # a DO_JUMP follows its source, never a dense waypoint
            interior_all.add(i)
        for end in (run.nodes[0], run.nodes[-1]):
            assert end in split.anchors
    # maximality: a plain waypoint between two nodes it is joined to without a break is interior
    first = 1 if m.has_home else 0
    nodes = [i for i in range(first, len(m.items)) if m.items[i].is_nav and m.items[i].has_position]
    for p, i, q in zip(nodes, nodes[1:], nodes[2:]):
        it = m.items[i]
        eligible = (it.command == NAV_WAYPOINT and it.param1 == 0 and i not in targets and i not in pins
                    and not _is_jump_source(m, i) and m.items[p].frame == it.frame == m.items[q].frame
                    and m.items[p].command not in (22, 84))  # the first waypoint after a takeoff ends runs
        joined = not _breaks_between(m, p, i, targets) and not _breaks_between(m, i, q, targets) \
            and i not in targets
        if eligible and joined:
            assert i in interior_all, (i, split)
    assert np.all(np.diff([r.nodes[0] for r in split.runs]) > 0) if len(split.runs) > 1 else True


# ------------------------------------------------------ the vectorised split, against its loop

def _jump_targets_loop(mission: Mission) -> set[int]:
    """:func:`jump_targets` before it read the command column (verbatim)."""
    n = len(mission.items)
    out = set()
    for it in mission.items:
        if it.command == DO_JUMP and math.isfinite(it.param1):
            t = int(round(it.param1))
            if 0 <= t < n:
                out.add(t)
    return out


def _split_runs_loop(mission, pins=()):
    """The run split as a loop over the items (the code before it was vectorised, with the
    DO_JUMP exits and DO_LAND_START crossings since added)."""
    items = mission.items
    n = len(items)
    pins = {int(p) for p in pins}
    for p in sorted(pins):
        if not 0 <= p < n:
            raise InputError(f"--pin {p}: the mission has no item with that seq (0..{n - 1})")
        if not _is_positioned(items[p]) or (mission.has_home and p == 0):
            raise InputError(f"--pin {p}: item {p} (command {items[p].command}) is not a positioned "
                             f"navigation item")
    targets = _jump_targets_loop(mission)
    first = 1 if mission.has_home else 0

    # Walk the items: nodes are positioned NAV items; "gap" marks that no curve may join the
    # previous node to the next one.
    nodes: list[int] = []
    gap_before: list[bool] = []
    gap = True
    anchors: dict[int, str] = {}
    jumps = 0  # DO_JUMPs since the last node
    last_nav_is_node = False
    for i in range(first, n):
        it = items[i]
        if i in targets and not _is_positioned(it):
            gap = True  # a jump arrives between two nodes
        if it.is_nav:
            if not _is_positioned(it):
                gap = True
                last_nav_is_node = False
                continue
            if nodes and items[nodes[-1]].frame != it.frame:
                gap = True
            if jumps > 1:
                gap = True
            nodes.append(i)
            gap_before.append(gap)
            gap = False
            jumps = 0
            last_nav_is_node = True
            if it.command != NAV_WAYPOINT:
                anchors[i] = "nav-command"
            elif len(nodes) >= 2 and items[nodes[-2]].command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF):
                # flown direct from wherever the climb-out ends (ArduPlane ignores the
                # takeoff's lat/lon): the curve starts here, along the climb-out
                anchors[i] = "after-takeoff"
            elif math.isfinite(it.param1) and it.param1 > 0:
                anchors[i] = "hold-time"
            elif not it.autocontinue:
                anchors[i] = "no-autocontinue"
            elif i in targets:
                anchors[i] = "jump-target"
            elif i in pins:
                anchors[i] = "pinned"
        elif it.command == DO_JUMP:
            # (the loop before the exits were smoothed broke at every DO_JUMP and DO_LAND_START)
            jumps += 1
            if not (math.isfinite(it.param1) and math.isfinite(it.param2)) or math.trunc(it.param2) == -1:
                gap = True  # repeats forever: the leg after it is never flown
            if last_nav_is_node and anchors.get(nodes[-1]) in (None, "pinned"):
                anchors[nodes[-1]] = "jump-source"

    # Segments: consecutive nodes without a gap; their ends are fixed.
    runs: list[Run] = []
    legs = tuple((nodes[k - 1], nodes[k]) for k in range(1, len(nodes)) if not gap_before[k])
    trailing: dict[int, tuple[int, ...]] = {}
    seg_start = 0
    for k in range(len(nodes) + 1):
        if k == len(nodes) or (k > 0 and gap_before[k]):
            seg = nodes[seg_start:k]
            if seg:
                anchors.setdefault(seg[0], "run-end")
                anchors.setdefault(seg[-1], "run-end")
                # split the segment at its anchors
                cur = [seg[0]]
                for idx in seg[1:]:
                    cur.append(idx)
                    if idx in anchors:
                        if len(cur) >= 3:
                            runs.append(Run(nodes=tuple(cur), frame=items[cur[0]].frame))
                        cur = [idx]
            seg_start = k
    for run in runs:
        for a, b in zip(run.nodes[1:-1], run.nodes[2:]):  # interior nodes and their successors
            trailing[a] = tuple(range(a + 1, b))
    return RunSplit(runs=tuple(runs), anchors=anchors, trailing=trailing, legs=legs)


@st.composite
def odd_missions(draw):
    """:func:`missions` with odd items mixed in: waypoints at lat = lon = 0 ("here"), in other
    frames (AMSL, relative int, MISSION), without autocontinue, with NaN in param1 (PX4's
    unused), VTOL takeoffs, NAV_DELAY (a NAV item without a position)."""
    m, pins = draw(missions())
    items = list(m.items)
    first = 1 if m.has_home else 0
    for i in range(first, len(items)):
        it = items[i]
        if it.command != NAV_WAYPOINT or i in pins:
            continue
        change = draw(st.sampled_from(["none", "none", "none", "zero", "frame0", "frame6", "frame2",
                                       "noauto", "nan", "vtol", "delay"]))
        if change == "zero":
            it = MissionItem(seq=i, command=NAV_WAYPOINT, alt_m=50.0)
        elif change in ("frame0", "frame6", "frame2"):
            it = MissionItem(seq=i, command=NAV_WAYPOINT, frame=int(change[5:]), lat_deg=it.lat_deg,
                             lon_deg=it.lon_deg, alt_m=it.alt_m)
        elif change == "noauto":
            it = MissionItem(seq=i, command=NAV_WAYPOINT, lat_deg=it.lat_deg, lon_deg=it.lon_deg,
                             alt_m=it.alt_m, autocontinue=0)
        elif change == "nan":
            it = MissionItem(seq=i, command=NAV_WAYPOINT, param1=float("nan"), lat_deg=it.lat_deg,
                             lon_deg=it.lon_deg, alt_m=it.alt_m)
        elif change == "vtol":
            it = MissionItem(seq=i, command=84, lat_deg=it.lat_deg, lon_deg=it.lon_deg, alt_m=it.alt_m)
        elif change == "delay":
            it = MissionItem(seq=i, command=93, param1=5.0)
        items[i] = it
    return Mission(items=tuple(items), has_home=m.has_home), pins


@settings(max_examples=300, deadline=None)
@given(odd_missions())
def test_vectorised_split_is_the_loop(case):
    """split_runs reads item columns instead of looping over the items: the same runs, anchors
    (reasons and their order), trailing items and legs as the loop it replaced."""
    m, pins = case
    want = _split_runs_loop(m, pins)
    got = split_runs(m, pins)
    assert got == want
    assert list(got.anchors.items()) == list(want.anchors.items())
    assert list(got.trailing.items()) == list(want.trailing.items())
    assert all(type(r.frame) is type(w.frame) for r, w in zip(got.runs, want.runs))
    assert all(type(i) is int for r in got.runs for i in r.nodes)
    assert all(type(i) is int for leg in got.legs for i in leg)
    assert jump_targets(m) == _jump_targets_loop(m)


def test_vectorised_split_on_real_missions():
    for name in ("CMAC-grid.waypoints", "Dalby-OBC2016.waypoints", "flaps.waypoints", "ap-terrain.waypoints"):
        m = _read(name)
        want, got = _split_runs_loop(m), split_runs(m)
        assert got == want and list(got.anchors.items()) == list(want.anchors.items())


def _jump_legs_loop(mission, nodes):
    """:func:`jump_legs` before it read the command column (verbatim)."""
    items = mission.items
    node_set = set(nodes)
    out = []
    for j, it in enumerate(items):
        if it.command != DO_JUMP or not math.isfinite(it.param1):
            continue
        k = j - 1
        while k >= 0 and not items[k].is_nav:
            k -= 1
        t = int(round(it.param1))
        while 0 <= t < len(items) and not items[t].is_nav:
            t += 1
        if k in node_set and t in node_set and t != k and (k, t) not in out:
            out.append((k, t))
    return out


@settings(max_examples=200, deadline=None)
@given(odd_missions())
def test_jump_legs_is_the_loop(case):
    m, pins = case
    split = split_runs(m, pins)
    nodes = {i for leg in split.legs for i in leg} | {i for r in split.runs for i in r.nodes}
    assert jump_legs(m, nodes) == _jump_legs_loop(m, nodes)
    everything = range(len(m.items))
    assert jump_legs(m, everything) == _jump_legs_loop(m, everything)
