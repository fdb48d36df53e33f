"""QGroundControl .plan reading/writing: golden files, what survives a rewrite, malformed input."""
import json
import math
import os
from dataclasses import replace
from pathlib import Path

import pytest

from uavspline import Mission, MissionFormatError, MissionItem, read_mission, write_mission
from uavspline.mission.formats.plan import format_plan, parse_plan
from uavspline.mission.formats.wpl import parse_wpl
from tests.project_data import real_missions

GOLDEN = Path(__file__).parent / "golden" / "formats"
REAL_FILES = real_missions()


def test_golden_plan_items():
    m = read_mission(GOLDEN / "hand.plan")
    assert m.has_home and len(m) == 9
    home = m.items[0]
    assert (home.command, home.frame, home.lat_deg, home.lon_deg, home.alt_m) == (16, 0, -35.363262, 149.165237, 584.0)
    assert [it.command for it in m] == [16, 22, 16, 178, 16, 206, 16, 177, 21]
    assert math.isnan(m.items[1].param4) and m.items[1].alt_m == 40.0
    assert (m.items[2].lat_deg, m.items[2].lon_deg) == (-35.3612345678, 149.1623456789)
    assert (m.items[7].param1, m.items[7].param2) == (2.0, 3.0)  # doJumpId 2 is seq 2
    assert all(it.current == 0 for it in m)


def test_golden_plan_to_waypoints_matches_hand_written(tmp_path):
    out = tmp_path / "h.waypoints"
    write_mission(read_mission(GOLDEN / "hand.plan"), out)
    assert out.read_bytes() == (GOLDEN / "hand.plan.expected.waypoints").read_bytes()
    assert read_mission(out) == read_mission(GOLDEN / "hand.plan")


def test_rewrite_keeps_everything_else_untouched(tmp_path):
    src = GOLDEN / "hand.plan"
    out = tmp_path / "same.plan"
    write_mission(read_mission(src), out)
    # geoFence, rallyPoints, unknown keys, cruiseSpeed/firmwareType/vehicleType, the survey's
    # ComplexItem and the SimpleItems' Altitude keys all come back exactly
    assert json.loads(out.read_text()) == json.loads(src.read_text())


def test_changed_survey_items_are_written_as_simple_items(tmp_path):
    m = read_mission(GOLDEN / "hand.plan")
    items = list(m.items)
    items[4] = replace(items[4], lat_deg=-35.3655)
    changed = Mission(items=tuple(items), has_home=True, meta=m.meta)
    out = tmp_path / "changed.plan"
    write_mission(changed, out)
    doc = json.loads(out.read_text())
    types = [it["type"] for it in doc["mission"]["items"]]
    assert types == ["SimpleItem"] * 8
    assert doc["mission"]["items"][3]["params"][4] == -35.3655
    assert [it["doJumpId"] for it in doc["mission"]["items"]] == list(range(1, 9))
    assert doc["geoFence"] == json.loads((GOLDEN / "hand.plan").read_text())["geoFence"]
    assert read_mission(out) == changed


def _plan(items, home=(-35.363262, 149.165237, 584), **extra):
    mission = {"cruiseSpeed": 22, "firmwareType": 3, "hoverSpeed": 5, "items": items,
               "plannedHomePosition": list(home), "vehicleType": 1, "version": 2}
    doc = {"fileType": "Plan", "groundStation": "QGroundControl", "mission": mission, "version": 1}
    doc.update(extra)
    return json.dumps(doc, indent=4)


def _si(cmd=16, lat=-35.36, lon=149.16, alt=100, jid=None, p1=0, p2=0, frame=3):
    d = {"autoContinue": True, "command": cmd, "frame": frame, "params": [p1, p2, 0, None, lat, lon, alt],
         "type": "SimpleItem"}
    if jid is not None:
        d["doJumpId"] = jid
    return d


def test_do_jump_targets_are_do_jump_ids():
    text = _plan([_si(jid=10), _si(jid=20, lat=-35.37), _si(cmd=177, p1=20, p2=-1, jid=30, frame=2)])
    m = parse_plan(text)
    assert m.items[3].param1 == 2.0  # doJumpId 20 is the second item, seq 2
    back = json.loads(format_plan(m))["mission"]["items"]
    assert [it["doJumpId"] for it in back] == [1, 2, 3] and back[2]["params"][0] == 2


def test_version1_items_with_coordinate():
    item = {"autoContinue": True, "command": 16, "coordinate": [-35.1, 149.2, 50], "doJumpId": 1,
            "frame": 3, "params": [0, 0, 0, 0], "type": "SimpleItem"}
    m = parse_plan(_plan([item]))
    assert (m.items[1].lat_deg, m.items[1].lon_deg, m.items[1].alt_m) == (-35.1, 149.2, 50.0)


@pytest.mark.skipif(not REAL_FILES, reason="no real missions")
@pytest.mark.parametrize("path", REAL_FILES, ids=lambda p: p.name)
def test_real_missions_through_plan(path, tmp_path):
    m = read_mission(path)
    write_mission(m, tmp_path / "m.plan")
    back = read_mission(tmp_path / "m.plan")
    # a .plan has no "current" flag; everything else is kept
    assert back == Mission.from_items([replace(it, current=0) for it in m.items])


def test_px4_style_mission_gets_a_home_and_shifted_jumps(tmp_path):
    wpl = ("QGC WPL 110\n"
           "0\t0\t3\t22\t0\t0\t0\t0\t-35.36\t149.16\t30\t1\n"
           "1\t0\t3\t16\t0\t0\t0\t0\t-35.37\t149.17\t100\t1\n"
           "2\t0\t2\t177\t1\t2\t0\t0\t0\t0\t0\t1\n")
    m = parse_wpl(wpl)
    assert not m.has_home
    write_mission(m, tmp_path / "px4.plan")
    back = read_mission(tmp_path / "px4.plan")
    assert back.has_home and len(back) == 4
    assert back.items[1:] == tuple(it.with_seq(it.seq + 1) if it.command != 177 else
                                   replace(it, seq=3, param1=2.0) for it in m.items)
    doc = json.loads((tmp_path / "px4.plan").read_text())
    assert doc["mission"]["plannedHomePosition"][:2] == [-35.36, 149.16]


# --- malformed input: each names the path and the line ----------------------------------------

def _err(tmp_path, text):
    p = tmp_path / "bad.plan"
    p.write_text(text)
    with pytest.raises(MissionFormatError) as ei:
        read_mission(p)
    assert ei.value.path == str(p)
    return ei.value


def _line_of(text, needle, nth=0):
    lines = [i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln]
    return lines[nth]


def test_plan_empty_file(tmp_path):
    e = _err(tmp_path, "  \n")
    assert e.line == 1 and "empty file" in str(e)


def test_plan_invalid_json(tmp_path):
    e = _err(tmp_path, '{\n "fileType": "Plan",\n "mission": {\n}}}\n')
    assert e.line == 4 and "not valid JSON" in str(e)


def test_plan_wrong_file_type(tmp_path):
    e = _err(tmp_path, _plan([_si()]).replace('"Plan"', '"GeoFence"'))
    assert e.line == 1 and "wrong fileType 'GeoFence'" in str(e)


def test_plan_missing_home(tmp_path):
    text = _plan([_si()]).replace('"plannedHomePosition"', '"plannedHome"')
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, '"mission"') and "plannedHomePosition" in str(e)


def test_plan_wrong_param_count(tmp_path):
    bad = _si()
    bad["params"] = [0, 0, 0, 0, 1]
    text = _plan([_si(), bad])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3) and "mission.items[1]: params has 5 values, expected 7" in str(e)


def test_plan_non_numeric(tmp_path):
    text = _plan([_si(), _si(lat="-35.x")])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3) and "params[4] is not a number: '-35.x'" in str(e)
    text = _plan([_si(cmd="16")])
    assert "command is not a number" in str(_err(tmp_path, text))


def test_plan_lat_lon_out_of_range(tmp_path):
    text = _plan([_si(), _si(lon=200.5)])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3) and "item 2: longitude 200.5 out of range" in str(e)
    text = _plan([_si(lat=-90.5)])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 2) and "item 1: latitude -90.5 out of range" in str(e)


def test_plan_null_position(tmp_path):
    text = _plan([_si(), _si(lat=None)])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3) and "item 2: latitude is nan but command 16 needs a position" in str(e)


def test_plan_do_jump_to_missing_item(tmp_path):
    text = _plan([_si(jid=1), _si(jid=2), _si(cmd=177, p1=9, p2=1, jid=3, frame=2)])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 4) and "item 3: DO_JUMP to missing item (doJumpId 9)" in str(e)
    text = _plan([_si(), _si(cmd=177, p1=7, p2=1, frame=2)])  # no doJumpIds: param1 is the seq
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3) and "DO_JUMP to missing item 7" in str(e)


def test_plan_duplicate_do_jump_id(tmp_path):
    text = _plan([_si(jid=1), _si(jid=1)])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3) and "duplicate doJumpId 1" in str(e)


def test_plan_unknown_item_type(tmp_path):
    text = _plan([_si(), {"type": "Fancy"}])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, '"Fancy"') - 1 and "unknown item type 'Fancy'" in str(e)


def test_complex_item_without_generated_items_is_refused(tmp_path):
    p = GOLDEN / "landing-pattern.plan"
    with pytest.raises(MissionFormatError) as ei:
        read_mission(p)
    text = p.read_text()
    assert str(ei.value).startswith(f"{p}:{_line_of(text, '{', 3)}: mission.items[1]: ComplexItem 'fwLandingPattern'")


def test_failed_plan_write_keeps_old_file(tmp_path):
    out = tmp_path / "keep.plan"
    out.write_text("{}")
    bad = Mission.from_items([MissionItem(seq=0, command=16, frame=0, lat_deg=-35, lon_deg=149),
                              MissionItem(seq=0, command=177, param1=5, param2=1)])
    with pytest.raises(MissionFormatError, match="DO_JUMP to missing item 5"):
        write_mission(bad, out)
    assert out.read_text() == "{}" and os.listdir(tmp_path) == ["keep.plan"]


from hypothesis import given, settings, strategies as st  # noqa: E402

_param = st.one_of(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6), st.just(math.nan))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([16, 21, 22, 178, 206]), st.sampled_from([2, 3, 10]),
                          st.floats(-90, 90), st.floats(-180, 180), st.floats(-500, 5000), _param, _param,
                          st.booleans()), min_size=1, max_size=10),
       st.integers(1, 10))
def test_plan_round_trip_property(rows, jump_to):
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=584.0)]
    for cmd, frame, lat, lon, alt, p1, p4, auto in rows:
        items.append(MissionItem(seq=0, command=cmd, frame=frame, lat_deg=lat, lon_deg=lon, alt_m=alt,
                                 param1=p1 if cmd != 16 else 0.0, param4=p4, autocontinue=int(auto)))
    items.append(MissionItem(seq=0, command=177, frame=2, param1=float(min(jump_to, len(items) - 1)), param2=2.0))
    m = Mission.from_items(items)
    text = format_plan(m)
    back = parse_plan(text)
    assert back == m
    assert format_plan(back) == text


# --- QGroundControl's altitude modes, null altitudes, its own form on write --------------------
# The plan below is written as QGroundControl 4.x saves one (keys sorted, every SimpleItem that
# specifies an altitude with AltitudeMode/Altitude/AMSLAltAboveTerrain, null for NaN): home
# without a terrain height, items in modes 1-4 in frames 3/0/10, params[6] null where QGC leaves
# it so, speed items (QGC's speed section: DO_CHANGE_SPEED, airspeed, no throttle change) and the
# four loiters. Its expected .waypoints was checked by hand against the rules in the module doc.

QGC_MODES = GOLDEN / "qgc-altitude-modes.plan"


def _qgc_doc():
    return json.loads(QGC_MODES.read_text())


def test_qgc_plan_reads_every_altitude_mode_as_qgc_does():
    m = read_mission(QGC_MODES)
    raw = _qgc_doc()["mission"]["items"]
    assert len(m) == len(raw) + 1
    # home [lat, lon, null]: QGC's PlannedHomePositionAltitude without terrain data, 0
    assert (m.items[0].lat_deg, m.items[0].lon_deg, m.items[0].alt_m) == (-35.363262, 149.165237, 0.0)
    for seq, obj in enumerate(raw, start=1):
        it = m.items[seq]
        assert (it.command, it.frame) == (obj["command"], obj["frame"])
        p7 = obj["params"][6]
        if p7 is not None:
            assert it.alt_m == p7  # what QGC uploads, whatever the mode
        elif obj["AltitudeMode"] == 3:
            assert it.alt_m == obj["AMSLAltAboveTerrain"]  # terrain + Altitude, AMSL
        else:
            assert it.alt_m == obj["Altitude"]
    # the null ones by name: relative 120, calculated above terrain 662.5 AMSL, terrain frame 95
    assert [m.items[s].alt_m for s in (3, 7, 9)] == [120.0, 662.5, 95.0]


def test_qgc_plan_to_waypoints_matches_hand_checked(tmp_path):
    out = tmp_path / "q.waypoints"
    write_mission(read_mission(QGC_MODES), out)
    assert out.read_bytes() == (GOLDEN / "qgc-altitude-modes.plan.expected.waypoints").read_bytes()


@pytest.mark.parametrize("global_mode", [0, 1, 2, 3, 4])
def test_qgc_round_trip_is_exact_in_every_global_mode(global_mode, tmp_path):
    doc = _qgc_doc()
    doc["mission"]["globalPlanAltitudeMode"] = global_mode
    src = tmp_path / "in.plan"
    src.write_text(json.dumps(doc, indent=4))
    out = tmp_path / "out.plan"
    write_mission(read_mission(src), out)
    assert json.loads(out.read_text()) == doc  # same JSON values: nulls, modes, home null
    assert read_mission(out) == read_mission(src)


def test_item_altitude_mode_0_and_5_take_altitude_when_params6_is_null(tmp_path):
    # QGC writes a per-item mode 1-4; 0 (mixed) and 5 (none) are read like them: Altitude is what
    # _altitudeChanged puts into param7 in every mode but 3
    for mode in (0, 5):
        obj = _si(alt=None, jid=1)
        obj.update({"AltitudeMode": mode, "Altitude": 75, "AMSLAltAboveTerrain": None})
        text = _plan([obj])
        m = parse_plan(text)
        assert m.items[1].alt_m == 75.0
        assert json.loads(format_plan(m)) == json.loads(text)


def test_params6_wins_over_altitude_when_both_are_set():
    obj = _si(alt=130)
    obj.update({"AltitudeMode": 1, "Altitude": 75, "AMSLAltAboveTerrain": None})
    assert parse_plan(_plan([obj])).items[1].alt_m == 130.0  # the value QGC uploads


def test_calc_above_terrain_without_terrain_height_is_refused(tmp_path):
    obj = _si(alt=None, frame=0)
    obj.update({"AltitudeMode": 3, "Altitude": 80, "AMSLAltAboveTerrain": None})
    text = _plan([_si(), obj])
    e = _err(tmp_path, text)
    assert e.line == _line_of(text, "{", 3)
    assert "mission.items[1]: AltitudeMode 3 (calculated above terrain) with params[6] and " \
           "AMSLAltAboveTerrain null" in str(e) and "80 m" in str(e)


def test_unknown_altitude_mode_is_refused(tmp_path):
    obj = _si(alt=None)
    obj.update({"AltitudeMode": 7, "Altitude": 80, "AMSLAltAboveTerrain": None})
    e = _err(tmp_path, _plan([obj]))
    assert "mission.items[0]: AltitudeMode 7 is not one of QGroundControl's (0-5)" in str(e)


def test_relative_item_with_params6_and_altitude_null_is_refused(tmp_path):
    obj = _si(alt=None)
    obj.update({"AltitudeMode": 1, "Altitude": None, "AMSLAltAboveTerrain": None})
    e = _err(tmp_path, _plan([obj]))
    assert "item 1: altitude is nan but command 16 needs a position" in str(e)


def test_home_with_null_latitude_is_refused(tmp_path):
    text = _plan([_si()], home=(None, 149.1, None))
    e = _err(tmp_path, text)
    assert "mission.plannedHomePosition: latitude is null" in str(e)


def test_null_home_altitude_writes_back_null_until_home_changes():
    m = parse_plan(_plan([_si()], home=(-35.36, 149.16, None)))
    assert m.items[0].alt_m == 0.0
    assert json.loads(format_plan(m))["mission"]["plannedHomePosition"] == [-35.36, 149.16, None]
    moved = Mission(items=(replace(m.items[0], alt_m=584.0),) + m.items[1:], has_home=True, meta=m.meta)
    assert json.loads(format_plan(moved))["mission"]["plannedHomePosition"] == [-35.36, 149.16, 584]


def test_new_items_are_written_in_qgc_form_with_mode_from_frame():
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.36, lon_deg=149.16, alt_m=584.0)]
    for frame in (3, 0, 10):
        items.append(MissionItem(seq=0, command=16, frame=frame, lat_deg=-35.361, lon_deg=149.161,
                                 alt_m=100.5, param4=math.nan))
    items.append(MissionItem(seq=0, command=178, frame=2, param1=0, param2=25, param3=-1))
    items.append(MissionItem(seq=0, command=19, frame=3, param1=30, param3=60, lat_deg=-35.37, lon_deg=149.17,
                             alt_m=90.0))
    doc = json.loads(format_plan(Mission.from_items(items)))
    out = doc["mission"]["items"]
    assert [o.get("AltitudeMode") for o in out] == [1, 2, 4, None, 1]
    for o in (out[0], out[1], out[2], out[4]):
        assert set(o) == {"AMSLAltAboveTerrain", "Altitude", "AltitudeMode", "autoContinue", "command",
                          "doJumpId", "frame", "params", "type"}
        assert o["Altitude"] == o["params"][6] and o["AMSLAltAboveTerrain"] is None
    assert set(out[3]) == {"autoContinue", "command", "doJumpId", "frame", "params", "type"}
    assert out[0]["params"][3] is None  # NaN yaw: null, as QGC writes it


def test_smoothed_qgc_plan_keeps_the_untouched_items_as_qgc_wrote_them(tmp_path):
    from uavspline.cli import main

    out = tmp_path / "smooth.plan"
    assert main(["smooth", str(QGC_MODES), "-o", str(out), "--airspeed", "22", "-q"]) == 0
    src = _qgc_doc()
    doc = json.loads(out.read_text())
    assert doc["mission"]["plannedHomePosition"] == src["mission"]["plannedHomePosition"]
    assert doc["mission"]["globalPlanAltitudeMode"] == 0
    smoothed = read_mission(out)
    orig = read_mission(QGC_MODES)
    kept = {it.with_seq(0) for it in orig.items[1:]}
    by_content = {}
    for k, obj in enumerate(src["mission"]["items"]):
        by_content.setdefault(orig.items[k + 1].with_seq(0), obj)
    n_kept = 0
    for it, obj in zip(smoothed.items[1:], doc["mission"]["items"]):
        assert obj["doJumpId"] == it.seq
        if it.with_seq(0) in kept:
            # moved (items were inserted before it) but unchanged: its JSON as read, renumbered
            n_kept += 1
            assert {**by_content[it.with_seq(0)], "doJumpId": it.seq} == obj
        elif it.command == 16:
            # a dense waypoint: QGC's form, mode from its frame
            assert obj["AltitudeMode"] == {3: 1, 0: 2, 10: 4}[it.frame]
            assert obj["Altitude"] == obj["params"][6] == it.alt_m
    # takeoff, both speed items, the loiters and the land at least
    assert n_kept >= 7


def test_cli_refuses_calc_above_terrain_without_height_and_writes_nothing(tmp_path, capsys):
    from uavspline.cli import main

    obj = _si(alt=None, frame=0)
    obj.update({"AltitudeMode": 3, "Altitude": 80, "AMSLAltAboveTerrain": None})
    src = tmp_path / "t.plan"
    src.write_text(_plan([obj]))
    out = tmp_path / "t.waypoints"
    rc = main(["smooth", str(src), "-o", str(out), "--airspeed", "22"])
    err = capsys.readouterr().err.strip()
    assert rc == MissionFormatError.exit_code and not out.exists()
    assert len(err.splitlines()) == 1 and "AltitudeMode 3 (calculated above terrain)" in err
