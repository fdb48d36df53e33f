"""`uavspline smooth` in-process: outputs by extension, and bad input -> one line, non-zero exit,
no output file created or overwritten."""
import json
from pathlib import Path

import pytest

import uavspline
from uavspline.cli import main

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "missions" / "circuit-sharp.waypoints"



def _one_error_line(capsys):
    err = capsys.readouterr().err
    assert err.startswith("uavspline: error: ") and err.count("\n") == 1, err
    return err


def test_smooth_writes_mission_report_and_plot(tmp_path, capsys):
    out, rep, png = tmp_path / "o.waypoints", tmp_path / "r.json", tmp_path / "p.png"
    rc = main(["smooth", str(SAMPLE), "-o", str(out), "--report", str(rep), "--plot", str(png),
               "--airspeed", "22"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "planning radius" in text and "items: 20 in ->" in text and "(argument)" in text
    m = uavspline.read_mission(out)
    r = json.loads(rep.read_text())
    assert r["items_out"] == len(m) and r["frame"]["projection"].startswith("+proj=aeqd")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("ext", [".plan", ".kml", ".geojson", ".txt"])
def test_smooth_output_formats(tmp_path, ext):
    out = tmp_path / f"o{ext}"
    assert main(["smooth", str(SAMPLE), "-o", str(out), "--airspeed", "22", "-q"]) == 0
    assert out.stat().st_size > 0
    if ext in (".plan", ".txt"):
        assert len(uavspline.read_mission(out)) > 20
    if ext == ".geojson":
        json.loads(out.read_text())


def test_params_file_gives_the_airspeed(tmp_path, capsys):
    p = tmp_path / "plane.param"
    p.write_text("AIRSPEED_CRUISE,22\nROLL_LIMIT_DEG,40\n")
    out = tmp_path / "o.waypoints"
    assert main(["smooth", str(SAMPLE), "-o", str(out), "--params", str(p)]) == 0
    text = capsys.readouterr().out
    assert "AIRSPEED_CRUISE" in text and "40 deg" in text


BAD = [
    (["--airspeed", "22", "--tolerance", "-1"], "tolerance"),
    ([], "airspeed"),
    (["--airspeed", "-5"], "airspeed"),
    (["--airspeed", "22", "--max-items", "5"], "--max-items"),
    (["--airspeed", "22", "--pin", "2"], "--pin 2"),
    (["--airspeed", "22", "--max-deviation", "1"], "deviation"),
    (["--airspeed", "22", "--strict", "--climb-rate", "0.5"], "climb"),
]


@pytest.mark.parametrize("extra,needle", BAD, ids=[b[1] for b in BAD])
def test_bad_arguments_leave_no_output(tmp_path, capsys, extra, needle):
    out = tmp_path / "o.waypoints"
    rep = tmp_path / "r.json"
    rc = main(["smooth", str(SAMPLE), "-o", str(out), "--report", str(rep)] + extra)
    assert rc != 0
    assert needle in _one_error_line(capsys)
    assert not out.exists() and not rep.exists()


def test_bad_input_files_never_touch_an_existing_output(tmp_path, capsys):
    out = tmp_path / "o.waypoints"
    out.write_text("keep me\n")
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.0\t149.0\n")  # 10 columns
    for argv in (["smooth", str(bad), "-o", str(out), "--airspeed", "22"],
                 ["smooth", str(tmp_path / "missing.waypoints"), "-o", str(out), "--airspeed", "22"],
                 ["smooth", str(SAMPLE), "-o", str(tmp_path / "o.csv"), "--airspeed", "22"],
                 ["smooth", str(SAMPLE), "-o", str(tmp_path / "nodir" / "o.waypoints"), "--airspeed", "22"],
                 ["smooth", str(SAMPLE), "-o", str(out), "--airspeed", "22", "--params", str(bad)],
                 ["smooth", str(bad), "-o", str(out), "--report", str(bad), "--airspeed", "22"]):
        rc = main(argv)
        assert rc != 0
        _one_error_line(capsys)
        assert out.read_text() == "keep me\n"
    assert not (tmp_path / "o.csv").exists()
    assert bad.read_text().startswith("QGC WPL 110\n0\t1")  # the input is never overwritten
    err_line = main(["smooth", str(bad), "-o", str(out), "--airspeed", "22"])
    assert err_line == 3 and "bad.waypoints:2" in capsys.readouterr().err


def test_cut_turns_are_warned_about(tmp_path, capsys):
    # 40-60 m lanes at a 49 m turn radius: the U-turns cannot be rounded between the lanes;
    # kept inside the hull (--turns inside) they are cut across, and said so
    out = tmp_path / "s.waypoints"
    rc = main(["smooth", str(ROOT / "missions" / "survey-short-lanes.waypoints"), "-o", str(out),
                   "--airspeed", "22", "--turns", "inside"])
    text = capsys.readouterr()
    assert rc == 0 and out.exists()
    assert "cuts across" in text.out + text.err
    # by default (fidelity turns) the lanes are flown end to end and the turns go outside
    rc = main(["smooth", str(ROOT / "missions" / "survey-short-lanes.waypoints"), "-o", str(out),
               "--airspeed", "22"])
    text = capsys.readouterr()
    assert rc == 0 and "cuts across" not in text.out + text.err
    # with the segment method they are flown outside the lanes as bulbs: no cut, reported
    rc = main(["smooth", str(ROOT / "missions" / "survey-short-lanes.waypoints"), "-o", str(out),
               "--airspeed", "22", "--turns", "outside"])
    text = capsys.readouterr()
    assert rc == 0 and "cuts across" not in text.out + text.err
    # eight U-turns between the lanes, and the bulb onto the first lane after the climb-out
    assert "outside turns: 9 U-turn(s)" in text.out and "(seqs 2-3, 5-6," in text.out


def test_rounded_turns_are_not_warned_about(tmp_path, capsys):
    out = tmp_path / "s.waypoints"
    rc = main(["smooth", str(ROOT / "missions" / "climb-steps.waypoints"), "-o", str(out),
                   "--airspeed", "22"])
    text = capsys.readouterr()
    assert rc == 0
    assert "cuts across" not in text.out + text.err


def test_lanes_closer_than_two_turn_radii_get_a_lane_order_hint_with_the_lengths_flown(tmp_path, capsys):
    import re

    lanes = ROOT / "missions" / "survey-short-lanes.waypoints"
    assert main(["smooth", str(lanes), "-o", str(tmp_path / "a.waypoints"), "--airspeed", "22"]) == 0
    hint = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("hint: ")]
    assert len(hint) == 1, hint
    got = {k: float(v) for k, v in re.findall(r"--lane-order (\w+) flies (\d+) m", hint[0])}
    drawn = float(re.search(r"instead of (\d+) m", hint[0]).group(1))
    # the same lengths the reordered smoothing reports for that lane set
    assert main(["smooth", str(lanes), "-o", str(tmp_path / "b.waypoints"), "--airspeed", "22",
                 "--lane-order", "alternate"]) == 0
    text = capsys.readouterr().out
    line = [ln for ln in text.splitlines() if ln.startswith("lanes: ")][0]
    lengths = {k: float(v) for k, v in re.findall(r"(as-drawn|alternate|shortest) (\d+) m", line)}
    assert got == {"alternate": lengths["alternate"], "shortest": lengths["shortest"]}
    assert drawn == lengths["as-drawn"] and max(got.values()) < drawn
    assert "hint: " not in text  # an order was asked for


def test_no_lane_hint_without_close_lanes(tmp_path, capsys):
    assert main(["smooth", str(ROOT / "missions" / "climb-steps.waypoints"), "-o", str(tmp_path / "a.waypoints"),
                 "--airspeed", "22"]) == 0
    assert "hint: " not in capsys.readouterr().out
