"""ArduPilot-style (home at seq 0) <-> PX4-style missions, and the WPL writer's home rule."""
import pytest

from uavspline import InputError, Mission, MissionItem
from uavspline.mission.formats.wpl import format_wpl, parse_wpl
from uavspline.mission.home import with_home, without_home

TAKEOFF = MissionItem(seq=0, command=22, alt_m=30.0)
WP1 = MissionItem(seq=0, command=16, lat_deg=-35.36, lon_deg=149.16, alt_m=100.0)
WP2 = MissionItem(seq=0, command=16, lat_deg=-35.37, lon_deg=149.17, alt_m=100.0)


def test_with_and_without_home_shift_jumps():
    px4 = Mission.from_items([TAKEOFF, WP1, WP2, MissionItem(seq=0, command=177, param1=1, param2=2)],
                             has_home=False)
    ap = with_home(px4)
    assert ap.has_home and len(ap) == 5
    assert (ap.items[0].command, ap.items[0].frame, ap.items[0].lat_deg, ap.items[0].lon_deg) == (16, 0, -35.36, 149.16)
    assert ap.items[4].param1 == 2.0 and ap.items[int(ap.items[4].param1)].lat_deg == -35.36
    assert without_home(ap) == px4
    assert with_home(ap) is ap and without_home(px4) is px4
    assert with_home(px4, -35.0, 149.0, 584.0).items[0].alt_m == 584.0


def test_without_home_refuses_jump_to_home():
    m = Mission.from_items([WP1, WP2, MissionItem(seq=0, command=177, param1=0, param2=1)], has_home=True)
    with pytest.raises(InputError, match="DO_JUMP to item 0"):
        without_home(m)


def test_wpl_writer_keeps_a_px4_first_waypoint_from_becoming_home():
    first = MissionItem(seq=0, command=16, frame=0, lat_deg=-35.36, lon_deg=149.16, alt_m=700.0)
    px4 = Mission.from_items([first, WP2, MissionItem(seq=0, command=177, param1=0, param2=1)], has_home=False)
    back = parse_wpl(format_wpl(px4))
    assert back.has_home and len(back) == 4
    assert without_home(back) == px4  # every item kept, with its meaning
    # a PX4 mission starting with a takeoff is written as it is
    plain = Mission.from_items([TAKEOFF, WP1], has_home=False)
    assert parse_wpl(format_wpl(plain)) == plain and not parse_wpl(format_wpl(plain)).has_home
