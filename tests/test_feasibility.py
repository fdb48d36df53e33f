"""`check`: corners and legs that cannot be flown as drawn, on missions built to known geometry."""
import math

import pytest

from uavspline.mission.feasibility import check_mission
from uavspline.mission.geo import LocalFrame
from uavspline.mission.limits import Limits
from uavspline.mission.model import NAV_TAKEOFF, NAV_VTOL_LAND, NAV_VTOL_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem

HOME = (-35.363262, 149.165237)


def _mission(enu, commands=None):
    f = LocalFrame(*HOME)
    e, n, u = zip(*enu)
    lat, lon, alt = f.enu_to_geodetic(e, n, u)
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=HOME[0], lon_deg=HOME[1], alt_m=584.0)]
    for i, (a, b, c) in enumerate(zip(lat, lon, alt)):
        cmd = (commands or {}).get(i, NAV_WAYPOINT)
        items.append(MissionItem(seq=0, command=cmd, lat_deg=float(a), lon_deg=float(b), alt_m=float(c)))
    return Mission.from_items(items)


def _square(side=100.0, alt=100.0):
    return [(0, 0, alt), (side, 0, alt), (side, side, alt), (0, side, alt), (0, 2 * side, alt)]


@pytest.mark.parametrize("radius,expected", [(40.0, []), (60.0, [2, 3, 4])])
def test_right_angle_turns_fit_when_the_radius_fits_half_the_leg(radius, expected):
    m = _mission(_square())
    found = check_mission(m, Limits(airspeed_m_s=20.0, min_turn_radius_m=radius))
    turns = [f for f in found if f.kind == "turn"]
    assert [f.seq for f in turns] == expected
    for f in turns:
        assert f.value == pytest.approx(radius * math.tan(math.radians(45.0)), rel=1e-3)
        assert f.limit == pytest.approx(50.0, rel=1e-3)


def test_climb_and_descent_per_leg():
    lim = Limits(airspeed_m_s=20.0)  # climb/sink 5 m/s -> asin(0.25) = 14.48°
    pts = [(0, 0, 100), (1000, 0, 100), (2000, 0, 300), (3000, 0, 100 + 200 - 1000 * math.tan(math.radians(14.0)))]
    found = check_mission(_mission(pts), lim)
    grades = [(f.seq, f.to_seq, f.kind) for f in found if f.to_seq is not None]
    # leg 2->3 climbs atan(0.2) = 11.3°: fine; leg 3->4 descends 14°: fine
    assert grades == []
    pts[2] = (2000, 0, 400)  # atan(0.3) = 16.7° climb, then a 20.5° descent
    found = check_mission(_mission(pts), lim)
    grades = [(f.seq, f.to_seq, f.kind, round(f.value, 1)) for f in found if f.to_seq is not None]
    assert grades == [(2, 3, "climb", round(math.degrees(math.atan(0.3)), 1)),
                      (3, 4, "descent", round(math.degrees(math.atan((400 - pts[3][2]) / 1000)), 1))]


def test_vtol_vertical_legs_are_not_grades():
    pts = [(0, 0, 0), (0, 0, 60), (2000, 0, 60), (2000, 0, 0), (2000, 0, 50), (4000, 0, 50)]
    m = _mission(pts, {0: NAV_TAKEOFF, 1: NAV_WAYPOINT, 3: NAV_VTOL_LAND, 4: NAV_VTOL_TAKEOFF})
    found = check_mission(m, Limits(airspeed_m_s=20.0))
    kinds = {(f.seq, f.kind) for f in found}
    assert (4, "descent") not in kinds and (5, "climb") not in kinds
    # the takeoff leg straight up is a real fixed-wing climb problem
    assert (1, "climb") in kinds


def test_check_cli_exit_codes(tmp_path, capsys):
    from uavspline.cli import main
    from uavspline.mission.formats import write_mission
    p = tmp_path / "sq.waypoints"
    write_mission(_mission(_square()), p)
    assert main(["check", str(p), "--airspeed", "20", "--min-turn-radius", "40", "-q"]) == 0
    assert main(["check", str(p), "--airspeed", "20", "--min-turn-radius", "60", "-q"]) == 1
    out = capsys.readouterr().out
    assert "seq 2: 90° turn needs 60.0 m" in out
    assert main(["check", str(tmp_path / "missing.waypoints"), "--airspeed", "20"]) != 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("uavspline: error:")
    assert main(["check", str(p)]) == 3  # no airspeed anywhere


def test_do_jump_legs_are_checked():
    from uavspline.mission.model import DO_JUMP
    m = _mission([(0, 0, 100), (1000, 0, 100), (1000, 100, 100)])
    items = list(m.items[:3]) + [MissionItem(seq=0, command=DO_JUMP, param1=1.0, param2=-1.0)] + list(m.items[3:])
    m = Mission.from_items(items)
    found = check_mission(m, Limits(airspeed_m_s=20.0, min_turn_radius_m=50.0))
    # the jump makes the aircraft reverse at seq 2 (from 1->2 back to 1): an impossible corner
    assert any(f.seq == 2 and f.kind == "turn" and f.value == float("inf") for f in found)
