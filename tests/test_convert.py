"""``uavspline convert``: through cli.main, as a user runs it."""
import json
from pathlib import Path

from uavspline import read_mission
from uavspline.cli import main

GOLDEN = Path(__file__).parent / "golden" / "formats"


def test_convert_plan_to_waypoints_and_back(tmp_path, capsys):
    out = tmp_path / "h.waypoints"
    assert main(["convert", str(GOLDEN / "hand.plan"), str(out)]) == 0
    assert out.read_bytes() == (GOLDEN / "hand.plan.expected.waypoints").read_bytes()
    assert "9 items, with home at seq 0" in capsys.readouterr().out
    assert main(["convert", "-q", str(out), str(tmp_path / "h.plan")]) == 0
    assert read_mission(tmp_path / "h.plan") == read_mission(GOLDEN / "hand.plan")
    assert capsys.readouterr().out == ""


def test_convert_export_and_no_comments(tmp_path):
    assert main(["convert", "-q", str(GOLDEN / "hand.waypoints"), str(tmp_path / "m.geojson")]) == 0
    assert json.loads((tmp_path / "m.geojson").read_text())["type"] == "FeatureCollection"
    assert main(["convert", "-q", "--no-comments", str(GOLDEN / "hand.waypoints"), str(tmp_path / "q.waypoints")]) == 0
    assert "#" not in (tmp_path / "q.waypoints").read_text()


def test_convert_bad_input_is_one_line_and_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35\t149\t584\t1\n1\t0\t3\t16\t0\t0\t0\t0\t-95\t149\t100\t1\n")
    out = tmp_path / "out.plan"
    assert main(["convert", str(bad), str(out)]) == 3
    err = capsys.readouterr().err
    assert err == f"uavspline: error: {bad}:3: item 1: latitude -95.0 out of range [-90, 90]\n"
    assert not out.exists()
    assert main(["convert", str(GOLDEN / "hand.waypoints"), str(tmp_path / "x.kml.txt.csv")]) == 3
    assert "unknown mission file extension '.csv'" in capsys.readouterr().err
