"""QGC WPL 110 reading/writing: golden files, round trips, malformed input, atomic writes."""
import math
import os
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from uavspline import Mission, MissionFormatError, MissionItem, read_mission, validate_mission, write_mission
from uavspline.mission.formats.wpl import format_wpl, parse_wpl
from tests.project_data import real_missions

GOLDEN = Path(__file__).parent / "golden" / "formats"
REAL_FILES = real_missions()

H = "QGC WPL 110\n"
HOME = "0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584\t1\n"


def wp(seq, lat=-35.36, lon=149.16, alt=100.0, cmd=16, frame=3, p1=0.0, p2=0.0):
    return f"{seq}\t0\t{frame}\t{cmd}\t{p1}\t{p2}\t0\t0\t{lat}\t{lon}\t{alt}\t1\n"


def test_golden_read_fields():
    m = read_mission(GOLDEN / "hand.waypoints")
    assert m.has_home and len(m) == 4
    home, takeoff, point, jump = m.items
    assert (home.current, home.frame, home.command) == (1, 0, 16)
    assert (home.lat_deg, home.lon_deg, home.alt_m) == (-35.363262, 149.165237, 584.0)
    assert (takeoff.command, takeoff.param1, takeoff.alt_m) == (22, 15.0, 40.0)
    assert not takeoff.has_position  # lat = lon = 0 means "here"
    assert (point.lat_deg, point.lon_deg, point.alt_m) == (-35.3612345678, 149.1623456789, 100.25)
    assert (jump.command, jump.param1, jump.param2) == (177, 2.0, -1.0)
    assert m.meta["comments"] == [(0, "written by hand for uavspline tests"),
                                  (2, "a point given to 1e-10 degrees"), (4, "trailing note")]


def test_golden_write_matches_hand_written_expected(tmp_path):
    m = read_mission(GOLDEN / "hand.waypoints")
    out = tmp_path / "out.waypoints"
    write_mission(m, out)
    assert out.read_bytes() == (GOLDEN / "hand.expected.waypoints").read_bytes()
    assert read_mission(out) == m
    assert read_mission(out).meta["comments"] == m.meta["comments"]


def test_output_is_tab_separated_with_8_decimals(tmp_path):
    m = parse_wpl(H + HOME + wp(1, lat=-35.1, lon=149.2))
    rows = format_wpl(m).splitlines()[1:]
    for row in rows:
        fields = row.split("\t")
        assert len(fields) == 12
        for f in fields[8:10]:
            assert len(f.split(".")[1]) >= 8


def test_precision_beyond_f_survives(tmp_path):
    # %f would round this to -35.123457 (about 4 cm off)
    lat, lon = -35.12345678901234, 149.98765432109876
    m = parse_wpl(H + HOME + wp(1, lat=repr(lat), lon=repr(lon)))
    out = tmp_path / "p.waypoints"
    write_mission(m, out)
    back = read_mission(out).items[1]
    assert back.lat_deg == lat and back.lon_deg == lon


@pytest.mark.skipif(not REAL_FILES, reason="no real missions")
@pytest.mark.parametrize("path", REAL_FILES, ids=lambda p: p.name)
def test_real_missions_read_and_round_trip(path, tmp_path):
    m = read_mission(path)
    assert m.has_home and len(m) > 5
    # every item line of the file became one item with the file's seq
    n_lines = sum(1 for ln in path.read_text().splitlines()[1:] if ln.strip())
    assert len(m) == n_lines
    out = tmp_path / path.name
    write_mission(m, out)
    assert read_mission(out) == m
    # and the text written is stable
    write_mission(read_mission(out), tmp_path / "again.waypoints")
    assert (tmp_path / "again.waypoints").read_text() == out.read_text()


finite = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e7, max_value=1e7)
items_st = st.lists(
    st.tuples(st.sampled_from([16, 22, 21, 178, 19, 189]), st.sampled_from([0, 3, 10, 6]),
              st.floats(-90, 90), st.floats(-180, 180), finite, finite,
              st.one_of(finite, st.just(float("nan"))), st.integers(0, 1)),
    min_size=1, max_size=12)


@settings(max_examples=60, deadline=None)
@given(items_st, st.lists(st.text(alphabet="abc #\t", max_size=8), max_size=3))
def test_round_trip_property(tmp_path_factory, rows, comments):
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=584.0)]
    for cmd, frame, lat, lon, alt, p1, p2, cont in rows:
        items.append(MissionItem(seq=0, command=cmd, frame=frame, lat_deg=lat, lon_deg=lon, alt_m=alt,
                                 param1=p1, param2=p2, autocontinue=cont))
    m = Mission.from_items(items, meta={"comments": [(i, c.strip()) for i, c in enumerate(comments)]})
    text = format_wpl(m)
    back = parse_wpl(text)
    assert back == m and back.has_home
    assert back.meta.get("comments", []) == m.meta["comments"]
    assert format_wpl(back) == text


def test_px4_style_file_has_no_home():
    text = H + wp(0, cmd=22, alt=30) + wp(1) + wp(2) + wp(3, cmd=177, p1=0, p2=1)
    m = parse_wpl(text)
    assert not m.has_home and m.home is None
    assert m.items[0].command == 22


# --- malformed input: one test per case, each checks path and line ---------------------------

def _err(tmp_path, text, name="bad.waypoints"):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(MissionFormatError) as ei:
        read_mission(p)
    return str(p), ei.value


def test_empty_file(tmp_path):
    path, e = _err(tmp_path, "")
    assert str(e) == f"{path}:1: empty file (expected the header 'QGC WPL 110')"


def test_header_only_is_an_empty_mission(tmp_path):
    # what a vehicle with no mission backs up to; the pipeline refuses it, the formats do not
    p = tmp_path / "empty.waypoints"
    p.write_text(H + "# the vehicle's mission was empty\n")
    m = read_mission(p)
    assert len(m) == 0 and not m.has_home
    write_mission(m, tmp_path / "again.waypoints")
    assert (tmp_path / "again.waypoints").read_text() == H + "# the vehicle's mission was empty\n"
    with pytest.raises(MissionFormatError, match="mission has no items"):
        validate_mission(m)


def test_wrong_header(tmp_path):
    path, e = _err(tmp_path, "QGC WPL\n" + HOME)
    assert str(e).startswith(f"{path}:1: wrong header")
    path, e = _err(tmp_path, "QGC WPL 100\n" + HOME)
    assert str(e).startswith(f"{path}:1: unsupported version")


def test_wrong_column_count(tmp_path):
    path, e = _err(tmp_path, H + HOME + "# c\n" + "1\t0\t3\t16\t0\t0\t0\t0\t-35\t149\t100\n")
    assert str(e) == f"{path}:4: wrong column count 11, expected 12"


def test_non_numeric_field(tmp_path):
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(2, lat="-35.x"))
    assert str(e).startswith(f"{path}:4: latitude (x) (column 9) is not a number: '-35.x'")
    path, e = _err(tmp_path, H + HOME + wp(1).replace("\t3\t", "\t3.5\t", 1))
    assert str(e).startswith(f"{path}:3: frame (column 3) is not an integer")
    path, e = _err(tmp_path, H + HOME + wp(1, p1="1_0"))
    assert f"{path}:3:" in str(e) and "param1" in str(e)


def test_latitude_out_of_range(tmp_path):
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(2, lat=95.0))
    assert str(e) == f"{path}:4: item 2: latitude 95.0 out of range [-90, 90]"


def test_longitude_out_of_range(tmp_path):
    path, e = _err(tmp_path, H + HOME + wp(1, lon=-181.5))
    assert str(e) == f"{path}:3: item 1: longitude -181.5 out of range [-180, 180]"


def test_nan_position(tmp_path):
    path, e = _err(tmp_path, H + HOME + wp(1) + "\n" + wp(2, lon="nan"))
    assert str(e) == f"{path}:5: item 2: longitude is nan but command 16 needs a position"
    # NaN in a DO item's unused fields is fine
    m = parse_wpl(H + HOME + wp(1) + wp(2, cmd=178, lat="nan", lon="nan", alt="nan"))
    assert math.isnan(m.items[2].lat_deg)


def test_sequence_gap(tmp_path):
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(3))
    assert str(e) == f"{path}:4: item 2: sequence gap: expected seq 2, got 3"
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(1))
    assert str(e) == f"{path}:4: item 2: sequence out of order: expected seq 2, got 1"


def test_do_jump_to_missing_item(tmp_path):
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(2) + wp(3, cmd=177, p1=7, p2=-1))
    assert str(e) == f"{path}:5: item 3: DO_JUMP to missing item 7 (mission has items 0..3)"
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(2, cmd=177, p1=0, p2=1))
    assert str(e).startswith(f"{path}:4:") and "home" in str(e)
    path, e = _err(tmp_path, H + HOME + wp(1) + wp(2, cmd=177, p1=1.5, p2=1))
    assert str(e).startswith(f"{path}:4:") and "param1" in str(e)


def test_not_utf8(tmp_path):
    p = tmp_path / "bin.waypoints"
    p.write_bytes((H + HOME).encode() + b"\xff\xfe\n")
    with pytest.raises(MissionFormatError) as ei:
        read_mission(p)
    assert str(ei.value).startswith(f"{p}:3: not UTF-8")


def test_missing_file_and_export_only_and_unknown_extension(tmp_path):
    with pytest.raises(MissionFormatError, match="cannot read file"):
        read_mission(tmp_path / "nope.waypoints")
    (tmp_path / "x.kml").write_text("<kml/>")
    with pytest.raises(MissionFormatError, match="export-only"):
        read_mission(tmp_path / "x.kml")
    with pytest.raises(MissionFormatError, match="unknown mission file extension '.csv'"):
        read_mission(tmp_path / "x.csv")


# --- atomic writes ------------------------------------------------------------------------------

def test_failed_write_leaves_existing_file_and_no_temp(tmp_path):
    out = tmp_path / "keep.waypoints"
    out.write_text("precious")
    bad = Mission.from_items([MissionItem(seq=0, command=16, frame=0, lat_deg=-35, lon_deg=149),
                              MissionItem(seq=0, command=16, lat_deg=123.0, lon_deg=149)])
    with pytest.raises(MissionFormatError) as ei:
        write_mission(bad, out)
    assert str(out) in str(ei.value) and "latitude 123.0" in str(ei.value)
    assert out.read_text() == "precious"
    assert sorted(os.listdir(tmp_path)) == ["keep.waypoints"]


def test_write_into_missing_directory_fails_cleanly(tmp_path):
    m = parse_wpl(H + HOME + wp(1))
    with pytest.raises(MissionFormatError, match="cannot write file"):
        write_mission(m, tmp_path / "no" / "such" / "dir.waypoints")


def test_write_replaces_file_and_keeps_mode(tmp_path):
    out = tmp_path / "m.waypoints"
    out.write_text("old")
    os.chmod(out, 0o640)
    m = parse_wpl(H + HOME + wp(1))
    write_mission(m, out)
    assert read_mission(out) == m
    assert (os.stat(out).st_mode & 0o777) == 0o640
    assert sorted(os.listdir(tmp_path)) == ["m.waypoints"]


def test_comments_can_be_left_out_for_qgroundcontrol(tmp_path):
    from uavspline.mission.formats.wpl import write_wpl
    m = read_mission(GOLDEN / "hand.waypoints")
    write_wpl(m, tmp_path / "qgc.waypoints", comments=False)
    text = (tmp_path / "qgc.waypoints").read_text()
    assert "#" not in text and read_mission(tmp_path / "qgc.waypoints") == m
    assert all(len(ln.split("\t")) == 12 for ln in text.splitlines()[1:])


def test_comments_follow_their_items_through_renumbering():
    from uavspline.mission.formats.wpl import place_comments
    m = read_mission(GOLDEN / "hand.waypoints")
    # insert two dense waypoints after the takeoff, as smoothing does, and drop nothing else
    extra = [MissionItem(seq=0, command=16, lat_deg=-35.362, lon_deg=149.164, alt_m=70.0),
             MissionItem(seq=0, command=16, lat_deg=-35.3615, lon_deg=149.1635, alt_m=90.0)]
    items = list(m.items[:2]) + extra + list(m.items[2:])
    items[-1] = MissionItem(seq=0, command=177, param1=4.0, param2=-1.0)  # jump target renumbered
    new = Mission.from_items(items, meta=m.meta)
    text = format_wpl(new)
    lines = text.splitlines()
    i = lines.index("# a point given to 1e-10 degrees")
    assert lines[i + 1].startswith("4\t0\t3\t16\t") and "-35.3612345678" in lines[i + 1]
    assert lines[1] == "# written by hand for uavspline tests" and lines[-1] == "# trailing note"
    # a comment whose item is gone keeps its order after the one before it
    gone = Mission.from_items([it for it in new.items if it.lat_deg != -35.3612345678], meta=m.meta)
    placed = place_comments(gone)
    assert placed[0] == ["written by hand for uavspline tests", "a point given to 1e-10 degrees"]
    assert placed[len(gone)] == ["trailing note"]
