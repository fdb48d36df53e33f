"""The fidelity of every smoothed mission: computed on use, written in the reports of `smooth`
and `check`, printed by both, drawn in the plot; checked against the mission file written."""
import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from uavspline import Limits, read_mission, smooth_mission
from uavspline.cli import main
from uavspline.mission.fidelity import drawn_route, mission_fidelity, path_fidelity

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = sorted((ROOT / "missions").glob("*.waypoints"))


def run_cli(args):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(args)
    return rc, out.getvalue()


def test_fidelity_is_lazy_and_leaves_the_mission_alone():
    m = read_mission(str(ROOT / "missions" / "circuit-sharp.waypoints"))
    limits = Limits(airspeed_m_s=22.0)
    a = smooth_mission(m, limits)
    assert "fidelity" not in a.__dict__  # not computed by smooth_mission
    f = a.fidelity
    assert a.__dict__["fidelity"] is f  # computed once
    b = smooth_mission(m, limits)
    assert a.mission == b.mission
    assert a.report_with_fidelity()["fidelity"] == f.to_dict()
    assert "fidelity" not in a.report  # the report itself is as before


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.name)
def test_smooth_report_carries_the_fidelity_of_the_file_written(path, tmp_path):
    out, rep = tmp_path / "out.waypoints", tmp_path / "rep.json"
    rc, text = run_cli(["smooth", str(path), "-o", str(out), "--airspeed", "22", "--report", str(rep)])
    assert rc == 0
    fid = json.loads(rep.read_text())["fidelity"]
    # scored again from the two files, in the fidelity.md frame (not the pipeline's): the
    # written mission is rounded to 1e-8 degrees and the frames differ, both far below 1 %
    again = mission_fidelity(read_mission(str(path)), read_mission(str(out)))
    assert fid["excursion_m"] == pytest.approx(again.excursion_m, rel=1e-3, abs=0.05)
    assert fid["length_ratio"] == pytest.approx(again.length_ratio, rel=1e-4)
    assert fid["waypoint_distance_max_m"] == pytest.approx(again.worst_waypoint.distance_m, rel=1e-3, abs=0.05)
    assert [g["from_seq"] for g in fid["legs"]] == [g.from_seq for g in again.legs]
    assert np.allclose([g["share"] for g in fid["legs"]], [g.share for g in again.legs], atol=0.03)
    assert fid["excursion_turn_radii"] == pytest.approx(fid["excursion_m"] / fid["turn_radius_m"])
    # and printed
    assert f"excursion {fid['excursion_m']:.0f} m" in text
    assert f"length x{fid['length_ratio']:.2f}" in text
    assert f"(seq {fid['waypoint_distance_max_seq']})" in text
    assert f"{100 * fid['leg_share_mean']:.0f} % on average, worst {100 * fid['leg_share_min']:.0f} %" in text


def test_a_mission_smoothed_away_from_its_legs_scores_so():
    """The survey's lane-end bulbs leave the drawn legs: the excursion is at least the radius
    of the turn flown outside, and the lanes themselves are followed (a check of the numbers
    against what the path is known to do, not against the module's own arithmetic)."""
    m = read_mission(str(ROOT / "missions" / "survey-short-lanes.waypoints"))
    r = smooth_mission(m, Limits(airspeed_m_s=22.0))
    f = r.fidelity
    radius = r.report["limits"]["turn_radius_m"]
    assert f.excursion_m >= radius
    planned = drawn_route(r.mission, r.frame)
    assert f.length_ratio == pytest.approx(planned.length_m / drawn_route(m, r.frame).length_m)
    lanes = [g for g in f.legs if g.from_seq != 0]
    assert lanes and min(g.share for g in lanes) > 0.9
    # the drawn mission scored against itself is perfect
    same = path_fidelity(drawn_route(m, r.frame), drawn_route(m, r.frame).points_en, planned_length_m=1.0)
    assert same.excursion_m == pytest.approx(0.0, abs=1e-6) and all(g.share == 1.0 for g in same.legs)


def test_check_prints_and_writes_fidelity(tmp_path):
    path = ROOT / "missions" / "survey-short-lanes.waypoints"
    rep = tmp_path / "check.json"
    rc, text = run_cli(["check", str(path), "--airspeed", "22", "--report", str(rep)])
    assert rc == 1  # the lane ends cannot be flown as drawn
    data = json.loads(rep.read_text())
    assert data["findings"] and data["fidelity"]["length_ratio"] > 1.0
    from uavspline.flight.airframe import DEFAULT_AIRFRAME

    # check plans as smooth does: with the airframe the command line names, else the default one
    limits = Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME)
    want = smooth_mission(read_mission(str(path)), limits).fidelity.to_dict()
    assert data["fidelity"]["excursion_m"] == pytest.approx(want["excursion_m"])
    assert f"fidelity after `smooth` (defaults): excursion {want['excursion_m']:.0f} m" in text
    rc, quiet = run_cli(["check", str(path), "--airspeed", "22", "-q"])
    assert rc == 1 and "fidelity" not in quiet


def test_check_says_when_smoothing_fails(tmp_path):
    from uavspline import LocalFrame, Mission, MissionItem, write_mission

    # 800 waypoints: more than smooth's default 700-item budget at any tolerance
    f = LocalFrame(-35.363262, 149.165237)
    e = np.arange(800) * 300.0
    n = np.where(np.arange(800) % 2, 400.0, 0.0)
    lat, lon, _ = f.enu_to_geodetic(e, n)
    items = [MissionItem(0, 16, 0, lat_deg=f.lat0_deg, lon_deg=f.lon0_deg, alt_m=584.0)]
    items += [MissionItem(0, 16, lat_deg=float(a), lon_deg=float(b), alt_m=100.0) for a, b in zip(lat, lon)]
    path = tmp_path / "many.waypoints"
    write_mission(Mission.from_items(items), str(path))
    rep = tmp_path / "c.json"
    rc, text = run_cli(["check", str(path), "--airspeed", "22", "--report", str(rep)])
    assert rc in (0, 1)
    assert "fidelity: not available, smoothing with the defaults fails:" in text and "700" in text
    data = json.loads(rep.read_text())
    assert data["fidelity"] is None and "700" in data["fidelity_unavailable"]


def test_plot_shows_the_fidelity(tmp_path):
    pytest.importorskip("matplotlib")
    path = ROOT / "missions" / "circuit-sharp.waypoints"
    png = tmp_path / "p.png"
    rc, _ = run_cli(["smooth", str(path), "-o", str(tmp_path / "o.waypoints"), "--airspeed", "22",
                     "--plot", str(png), "-q"])
    assert rc == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from uavspline.mission.plot import _draw_fidelity
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = smooth_mission(read_mission(str(path)), Limits(airspeed_m_s=22.0))
    fig, ax = plt.subplots()
    _draw_fidelity(ax, r.fidelity, drawn_route(r.original, r.frame))
    labels = [t.get_text() for t in ax.texts]
    plt.close(fig)
    f = r.fidelity
    assert len([t for t in labels if t.endswith("%")]) == len(f.legs)
    assert len([t for t in labels if t.endswith(" m")]) == sum(w.distance_m >= 0.5 for w in f.waypoints)
    assert any(line.get_label() == f"excursion {f.excursion_m:.0f} m" for line in ax.lines)
