import pytest

from uavspline.errors import MissionFormatError, UavsplineError
from uavspline.mission.model import (NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, DO_JUMP, Mission, MissionItem,
                               is_nav_command)


def test_nav_commands():
    assert is_nav_command(NAV_WAYPOINT) and is_nav_command(NAV_LAND) and is_nav_command(NAV_TAKEOFF)
    assert not is_nav_command(DO_JUMP)


def test_position_zero_means_here():
    assert not MissionItem(seq=1, command=NAV_TAKEOFF, alt_m=30).has_position
    assert MissionItem(seq=1, command=NAV_WAYPOINT, lat_deg=-35.0, lon_deg=149.0).has_position
    assert not MissionItem(seq=1, command=DO_JUMP, lat_deg=-35.0, lon_deg=149.0).has_position


def test_from_items_renumbers_and_compares_without_meta():
    items = [MissionItem(seq=7, command=NAV_WAYPOINT, lat_deg=1.0, lon_deg=2.0) for _ in range(3)]
    a = Mission.from_items(items, meta={"comments": ["x"]})
    b = Mission.from_items(items)
    assert [it.seq for it in a] == [0, 1, 2]
    assert a == b and len(a) == 3 and a.home is a.items[0]


def test_format_error_message_names_path_and_line():
    err = MissionFormatError("bad column count 11, expected 12", path="m.waypoints", line=4)
    assert str(err) == "m.waypoints:4: bad column count 11, expected 12"
    assert isinstance(err, UavsplineError) and isinstance(err, ValueError)
    with pytest.raises(ValueError):
        raise err


def test_packaged_sim_mission_matches_the_sample():
    # the copy inside the package serves non-editable installs; it must not drift
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    assert (root / "uavspline" / "data" / "circuit-sharp.waypoints").read_bytes() == \
        (root / "missions" / "circuit-sharp.waypoints").read_bytes()
