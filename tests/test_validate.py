"""validate_mission on missions built in code (no file, so no path or line)."""
import math

import pytest

from uavspline import Mission, MissionFormatError, MissionItem, validate_mission


def _m(*items, has_home=True):
    return Mission.from_items(items, has_home=has_home)


HOME = MissionItem(seq=0, command=16, frame=0, lat_deg=-35.36, lon_deg=149.16, alt_m=584)
WP = MissionItem(seq=0, command=16, lat_deg=-35.37, lon_deg=149.17, alt_m=100)


def test_valid_mission_returned_unchanged():
    m = _m(HOME, WP, MissionItem(seq=0, command=177, param1=1, param2=-1))
    assert validate_mission(m) is m


def test_empty_mission():
    with pytest.raises(MissionFormatError, match="no items"):
        validate_mission(Mission(items=()))


def test_jump_rules_depend_on_home():
    jump0 = MissionItem(seq=0, command=177, param1=0, param2=1)
    with pytest.raises(MissionFormatError, match="home"):
        validate_mission(_m(HOME, WP, jump0))
    validate_mission(_m(WP, WP, jump0, has_home=False))  # PX4: item 0 is a real item
    with pytest.raises(MissionFormatError, match="targets itself"):
        validate_mission(_m(HOME, WP, MissionItem(seq=0, command=177, param1=2, param2=1)))
    with pytest.raises(MissionFormatError, match="repeat count"):
        validate_mission(_m(HOME, WP, MissionItem(seq=0, command=177, param1=1, param2=-2)))


def test_positions_only_checked_where_used():
    # RTL and DO_CHANGE_SPEED carry no position; a takeoff at 0/0 means "here"
    validate_mission(_m(HOME, MissionItem(seq=0, command=22, alt_m=30),
                        MissionItem(seq=0, command=178, lat_deg=math.nan, lon_deg=500.0),
                        MissionItem(seq=0, command=20, lat_deg=math.nan, lon_deg=math.nan)))
    with pytest.raises(MissionFormatError, match=r"^item 1: altitude is nan"):
        validate_mission(_m(HOME, MissionItem(seq=0, command=21, lat_deg=-35, lon_deg=149, alt_m=math.nan)))
    with pytest.raises(MissionFormatError, match="latitude -91.0 out of range"):
        validate_mission(_m(HOME, MissionItem(seq=0, command=189, lat_deg=-91.0, lon_deg=149)))
    with pytest.raises(MissionFormatError, match="longitude 190.0"):
        validate_mission(_m(HOME, MissionItem(seq=0, command=201, lat_deg=-35, lon_deg=190.0)))


def test_lines_and_path_in_message():
    m = Mission(items=(HOME, WP.with_seq(2)))
    with pytest.raises(MissionFormatError) as ei:
        validate_mission(m, path="x.waypoints", lines=[2, 7])
    assert str(ei.value) == "x.waypoints:7: item 1: sequence gap: expected seq 1, got 2"


def test_field_widths():
    with pytest.raises(MissionFormatError, match=r"item 1: command 70000 out of range \[0, 65535\]"):
        validate_mission(_m(HOME, MissionItem(seq=0, command=70000)))
    with pytest.raises(MissionFormatError, match=r"item 1: frame 300 out of range \[0, 255\]"):
        validate_mission(_m(HOME, MissionItem(seq=0, command=16, frame=300, lat_deg=-35, lon_deg=149)))
    with pytest.raises(MissionFormatError, match="autocontinue -1"):
        validate_mission(_m(HOME, MissionItem(seq=0, command=178, autocontinue=-1)))


def _outcome(mission):
    try:
        validate_mission(mission)
        return "ok"
    except MissionFormatError as exc:
        return str(exc)
    except (TypeError, ValueError) as exc:
        return type(exc).__name__


_FIELD_VALUES = {
    "command": [16, 16, 16, 20, 21, 22, 177, 178, 189, 201, 93, 95, 70000, -1, 20.5],
    "frame": [0, 3, 3, 2, 6, 300],
    "current": [0, 0, 1, 256],
    "autocontinue": [1, 1, 0, -3],
    "lat_deg": [-35.37, 0.0, 91.0, float("nan"), -90.0, float("inf")],
    "lon_deg": [149.17, 0.0, -181.0, float("nan"), 180.0],
    "alt_m": [100.0, float("nan"), -5.0],
    "param1": [0.0, 1.0, 2.0, 2.5, 0.0, 7.0],
    "param2": [0.0, -1.0, 3.0, -2.0, 1.5],
}


def test_vectorised_checks_agree_with_the_item_loop(monkeypatch):
    """The array fast path must accept exactly what the item-by-item checks accept, and on a
    problem the first one is reported, as the loop does."""
    import random

    import uavspline.mission.validate as V

    rng = random.Random(7)
    for trial in range(300):
        n = rng.randint(1, 8)
        items = [HOME]
        for _ in range(n):
            fields = {name: rng.choice(vals) if rng.random() < 0.25 else vals[0]
                      for name, vals in _FIELD_VALUES.items()}
            items.append(MissionItem(seq=0, **fields))
        m = _m(*items, has_home=rng.random() < 0.8)
        if rng.random() < 0.1:  # a sequence gap
            bad = list(m.items)
            k = rng.randrange(len(bad))
            bad[k] = MissionItem(**{**bad[k].__dict__, "seq": bad[k].seq + 1})
            m = Mission(items=tuple(bad), has_home=m.has_home)
        fast = _outcome(m)
        with monkeypatch.context() as mp:
            mp.setattr(V, "_jumps_if_rest_valid", lambda items: None)
            slow = _outcome(m)
        assert fast == slow, (trial, m)
