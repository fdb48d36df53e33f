"""The airframe's turn rate fitted on real ArduPlane SITL logs (``sitl_logs/``), and its CLI.

Oracle: the radius of each steady turn by a least-squares circle through the flown positions
(geometry only, no velocity, no course rate), against the radius the fitted factors predict
from that turn's roll and speed.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from uavspline.flight.airframe import (DEFAULT_AIRFRAME, Airframe, AirframeFileError, fit_airframe, read_airframe,
                                turn_samples, write_airframe)
from uavspline.cli import main
from uavspline.errors import InputError
from uavspline.mission.geo import LocalFrame
from uavspline.mission.limits import Limits
from uavspline.mavlink.logs import read_tlog

LOGS = Path(__file__).resolve().parent.parent / "sitl_logs"
FLIGHTS = [LOGS / "flaps-original.tlog", LOGS / "CMAC-grid-original.tlog"]


def _circle_radius(e, n):
    """Kasa least-squares circle through points: its radius."""
    A = np.column_stack([e, n, np.ones_like(e)])
    b = e * e + n * n
    (cx2, cy2, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = cx2 / 2, cy2 / 2
    return math.sqrt(c + cx * cx + cy * cy)


@pytest.fixture(scope="module")
def fitted():
    return fit_airframe(FLIGHTS)


def test_fit_predicts_the_radius_of_every_steady_turn(fitted):
    checked = 0
    for path in FLIGHTS:
        log = read_tlog(path)
        ts = turn_samples(log)
        tr = log.track
        frame = LocalFrame(float(np.median(tr.lat_deg)), float(np.median(tr.lon_deg)))
        for seg in range(ts.turns):
            m = ts.segment == seg
            t = ts.t_s[m]
            sel = (tr.t_s >= t[0]) & (tr.t_s <= t[-1])
            e, n, _ = frame.geodetic_to_enu(tr.lat_deg[sel], tr.lon_deg[sel])
            heading_change = abs(np.sum(ts.course_rate_rad_s[m]) * 0.1)
            if heading_change < math.radians(60):  # too short an arc for a circle fit
                continue
            r_geom = _circle_radius(np.asarray(e), np.asarray(n))
            v = float(np.median(ts.ground_speed_m_s[m]))
            roll = float(np.median(np.abs(ts.roll_rad[m])))
            r_pred = v * v / (fitted.turn_efficiency * 9.80665 * math.tan(roll))
            assert r_pred == pytest.approx(r_geom, rel=0.06), (path.name, seg, r_geom, r_pred)
            checked += 1
    assert checked >= 10
    # the coordinated-turn formula is far off: the reason to fit at all
    assert fitted.turn_efficiency < 0.85


def test_both_logs_agree_and_the_default_is_their_fit(fitted):
    per_log = fitted.fit["logs"]
    assert len(per_log) == 2
    effs = [p["turn_efficiency"] for p in per_log]
    assert abs(effs[0] - effs[1]) < 0.02
    assert fitted.turn_factor == pytest.approx(fitted.turn_efficiency / fitted.turn_speed_ratio ** 2)
    # DEFAULT_AIRFRAME holds these logs' factors, rounded
    assert DEFAULT_AIRFRAME.turn_efficiency == pytest.approx(fitted.turn_efficiency, abs=0.01)
    assert DEFAULT_AIRFRAME.turn_speed_ratio == pytest.approx(fitted.turn_speed_ratio, abs=0.01)
    # the anchor: a 45 deg limit turns about 78-87 m at 22 m/s, not the formula's 49 m
    assert 70.0 < fitted.radius_m(22.0, 45.0) < 90.0


def test_logs_without_turns_are_skipped_and_none_is_an_error():
    exchanges = LOGS / "protocol-exchanges.tlog"
    a = fit_airframe([exchanges, FLIGHTS[0]])
    assert len(a.fit["skipped"]) == 1 and "no steady turns" in a.fit["skipped"][0]
    with pytest.raises(InputError, match="no steady turns"):
        fit_airframe([exchanges])


def test_limits_plan_for_the_airframe():
    ideal = Limits(22.0, bank_max_deg=45.0)
    lim = ideal.with_airframe(DEFAULT_AIRFRAME)
    v = DEFAULT_AIRFRAME.turn_speed_ratio * 22.0
    plan = DEFAULT_AIRFRAME.plan_bank_fraction * 45.0
    assert lim.plan_bank_deg == pytest.approx(plan)
    assert lim.turn_radius_m == pytest.approx(v * v / (DEFAULT_AIRFRAME.turn_efficiency * 9.80665
                                                       * math.tan(math.radians(plan))))
    assert lim.turn_radius_m == pytest.approx(DEFAULT_AIRFRAME.radius_m(22.0, plan))
    assert "default: ArduPlane SITL plane model" in lim.turn_radius_source
    assert "ideal airframe" in ideal.turn_radius_source
    # the planning margin: the steady roll of the planned turn is at most 0.9 x the limit
    assert plan <= 0.9 * 45.0


def test_limits_cli_writes_a_file_smooth_reads(tmp_path, capsys):
    out = tmp_path / "air.json"
    assert main(["limits", str(FLIGHTS[0]), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "fitted on flaps-original.tlog" in text and "planning radius" in text
    air = read_airframe(out)
    assert air.turn_efficiency == pytest.approx(fit_airframe([FLIGHTS[0]]).turn_efficiency)
    mission = LOGS / "flaps.waypoints"
    rep = tmp_path / "r.json"
    assert main(["smooth", str(mission), "-o", str(tmp_path / "o.waypoints"), "--airspeed", "22",
                 "--airframe", str(out), "--report", str(rep)]) == 0
    printed = capsys.readouterr().out
    assert f"airframe file {out}" in printed and "planning radius" in printed
    limits = json.loads(rep.read_text())["limits"]
    assert f"airframe file {out}" in limits["turn_radius_source"]
    assert limits["turn_radius_m"] == pytest.approx(
        Limits(22.0).with_airframe(air).turn_radius_m)
    # no file: the default, and it says so
    assert main(["limits"]) == 0
    assert "default: ArduPlane SITL plane model" in capsys.readouterr().out


@pytest.mark.parametrize("content, why", [
    ("{", "not JSON"),
    ('{"format": "other"}', "not an airframe file"),
    ('{"format": "uavspline-airframe", "version": 1, "turn_efficiency": 0.7}', "'turn_speed_ratio' missing"),
    ('{"format": "uavspline-airframe", "version": 1, "turn_efficiency": 9, "turn_speed_ratio": 1,'
     ' "plan_bank_fraction": 0.8}', "turn_efficiency"),
])
def test_bad_airframe_file_one_line_exit_8(tmp_path, capsys, content, why):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    with pytest.raises(AirframeFileError, match=why):
        read_airframe(bad)
    out = tmp_path / "o.waypoints"
    code = main(["smooth", str(LOGS / "flaps.waypoints"), "-o", str(out), "--airspeed", "22",
                 "--airframe", str(bad)])
    err = capsys.readouterr().err
    assert code == 8 and err.count("\n") == 1 and str(bad) in err and not out.exists()


def test_write_read_round_trip(tmp_path):
    a = Airframe(0.7, 1.05, 0.85, source="argument", fit={"x": 1})
    write_airframe(a, tmp_path / "a.json")
    b = read_airframe(tmp_path / "a.json")
    assert (b.turn_efficiency, b.turn_speed_ratio, b.plan_bank_fraction) == (0.7, 1.05, 0.85)
    assert b.fit == {"x": 1}
