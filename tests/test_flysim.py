"""The flyability simulator: validated against the real SITL flights, physics against formulas."""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest

from uavspline.cli import main
from uavspline.errors import InputError
from uavspline.flight.flysim import (SITL_PLANE_SPEED_RATIO, SITL_PLANE_TURN_EFFICIENCY, FlyParams, FlyStart, fly,
                              track_agreement)
from uavspline.mission.geo import LocalFrame
from uavspline.mavlink.logs import read_tlog
from uavspline.mission.model import Mission, MissionItem
from uavspline.flight.score import score_flight

LOGS = Path(__file__).resolve().parent.parent / "sitl_logs"
# sitl_logs/README.md: the parameters of these flights
LOG_PARAMS = {"AIRSPEED_CRUISE": 22.0, "WP_RADIUS": 50.0, "NAVL1_PERIOD": 15.0,
              "NAVL1_DAMPING": 0.75, "ROLL_LIMIT_DEG": 45.0, "TECS_CLMB_MAX": 5.0,
              "TECS_SINK_MAX": 5.0}


@functools.lru_cache(maxsize=None)
def sitl_and_sim(name):
    """The SITL flight's score, and the model flying the same mission from the SITL's state at
    the start of the scored stretch until its end."""
    log = read_tlog(LOGS / f"{name}.tlog")
    sitl = score_flight(log)
    mission = log.accepted_mission()
    tr = log.track
    i0 = int(np.searchsorted(tr.t_s, sitl.t_start_s))
    home = mission.items[0]
    frame = LocalFrame(home.lat_deg, home.lon_deg)
    e, n, _ = frame.geodetic_to_enu(tr.lat_deg[i0], tr.lon_deg[i0])
    cur = int(log.progress.current_seq[np.searchsorted(log.progress.current_t_s,
                                                       sitl.t_start_s)])
    after_takeoff = mission.items[cur - 1].command == 22
    bank = np.degrees(np.interp(tr.t_s[i0], log.attitude.t_s, log.attitude.roll_rad))
    start = FlyStart(float(e), float(n), float(tr.rel_alt_m[i0]),
                     math.degrees(math.atan2(tr.ve_m_s[i0], tr.vn_m_s[i0])), cur,
                     prev_seq=None if after_takeoff else cur - 1,
                     crosstrack=not after_takeoff, bank_deg=float(bank))
    params = FlyParams.from_autopilot(LOG_PARAMS, turn_efficiency=SITL_PLANE_TURN_EFFICIENCY,
                                      eas2tas=SITL_PLANE_SPEED_RATIO,
                                      max_time_s=sitl.t_end_s - sitl.t_start_s)
    flight = fly(mission, params, start=start)
    sel = (tr.t_s >= sitl.t_start_s) & (tr.t_s <= sitl.t_end_s)
    sitl_en = np.column_stack(frame.geodetic_to_enu(tr.lat_deg[sel], tr.lon_deg[sel])[:2])
    return log, sitl, flight, score_flight(flight), track_agreement(flight.en, sitl_en)


@pytest.mark.parametrize("name", ["flaps-original", "CMAC-grid-original"])
def test_model_track_agrees_with_sitl(name):
    _, _, flight, _, agree = sitl_and_sim(name)
    assert agree["p95"] <= 25.0, agree
    assert flight.ended == "max_time"  # flew the whole stretch


@pytest.mark.parametrize("name", ["flaps-original", "CMAC-grid-original"])
def test_model_scores_within_30_percent_of_sitl(name):
    _, sitl, _, sim, _ = sitl_and_sim(name)
    for attr in ("distance_p50_m", "distance_p95_m", "distance_max_m", "roll_saturation"):
        assert getattr(sim, attr) == pytest.approx(getattr(sitl, attr), rel=0.30), attr


def test_model_switches_waypoints_like_arduplane():
    # the same sequence of reached waypoints as the vehicle reported, DO_JUMP x3 included
    log, sitl, flight, _, _ = sitl_and_sim("flaps-original")
    r = log.progress
    in_window = (r.reached_t_s > sitl.t_start_s) & (r.reached_t_s < sitl.t_end_s)
    nav = {it.seq for it in log.accepted_mission().items if it.is_nav}
    want = [s for s in r.reached_seq[in_window] if s in nav]  # SITL also reports DO_LAND_START
    got = list(flight.progress.reached_seq[: len(want)])
    assert got == want and want.count(2) == 4  # the first lap and 3 jumps back


def test_mission_from_home_with_takeoff_reproduces_scores():
    from uavspline.mission.formats import read_mission

    mission = read_mission(LOGS / "flaps.waypoints")
    flight = fly(mission, FlyParams.from_autopilot(LOG_PARAMS, turn_efficiency=SITL_PLANE_TURN_EFFICIENCY,
                                                      eas2tas=SITL_PLANE_SPEED_RATIO))
    assert flight.ended == "landed"
    s = score_flight(flight)
    _, sitl, _, _, _ = sitl_and_sim("flaps-original")
    assert s.distance_p95_m == pytest.approx(sitl.distance_p95_m, rel=0.30)
    assert s.roll_saturation == pytest.approx(sitl.roll_saturation, rel=0.30)
    assert flight.track.rel_alt_m.max() == pytest.approx(80.0, abs=3.0)


# ------------------------------------------------------------------ physics against formulas

def _square_mission(side_m=1500.0, lat0=-35.0, lon0=149.0, alt=100.0, turns=1, jump=False):
    f = LocalFrame(lat0, lon0)
    pts = [(0, 0), (side_m, 0), (side_m, side_m), (0, side_m)] * turns + [(0, 0)]
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=lat0, lon_deg=lon0, alt_m=0.0)]
    for e, n in pts:
        la, lo, _ = f.enu_to_geodetic(e, n)
        items.append(MissionItem(seq=0, command=16, frame=3, lat_deg=float(la),
                                 lon_deg=float(lo), alt_m=alt))
    return Mission.from_items(items), f


@pytest.mark.parametrize("eff", [1.0, 0.7])
def test_steady_turn_radius(eff):
    m, f = _square_mission()
    p = FlyParams(airspeed_m_s=20.0, eas2tas=1.0, roll_limit_deg=30.0, wp_radius_m=50,
                  turn_efficiency=eff, max_time_s=400)
    fl = fly(m, p)
    roll = np.degrees(np.asarray(fl.attitude.roll_rad))
    sat = np.abs(roll) > 29.99
    assert sat.sum() > 20
    # curvature of the recorded track where the bank sits on the limit, by finite differences
    e, n = fl.en[:, 0], fl.en[:, 1]
    t = fl.track.t_s
    de, dn = np.gradient(e, t), np.gradient(n, t)
    dde, ddn = np.gradient(de, t), np.gradient(dn, t)
    k = np.abs(de * ddn - dn * dde) / np.hypot(de, dn) ** 3
    inner = sat & np.roll(sat, 2) & np.roll(sat, -2)
    r_oracle = 20.0 ** 2 / (eff * 9.80665 * math.tan(math.radians(30.0)))
    assert np.median(1 / k[inner]) == pytest.approx(r_oracle, rel=0.01)


def test_roll_limits_respected_and_straight_legs_converge():
    m, f = _square_mission()
    p = FlyParams(airspeed_m_s=20.0, roll_limit_deg=35.0, roll_rate_max_deg_s=40.0,
                  wp_radius_m=60, max_time_s=600)
    fl = fly(m, p)
    roll = np.degrees(np.asarray(fl.attitude.roll_rad))
    assert np.abs(roll).max() <= 35.0 + 1e-9
    rate = np.abs(np.diff(roll)) / np.diff(fl.attitude.t_s)
    assert rate.max() <= 40.0 + 1e-6
    # on the middle of each leg the aircraft is on the line
    s = score_flight(fl)
    assert s.distance_p50_m < 1.0
    assert s.alt_error_p50_m < 0.5


def test_acceptance_distance_scales_with_turn_angle():
    # 90 deg corner: reached at min(WP_RADIUS*eas2tas^2, L1); 45 deg corner: half of it
    f = LocalFrame(-35.0, 149.0)
    pts = [(0, 0), (2000, 0), (2000, 2000), (2000 + 1414.2, 2000 + 1414.2)]
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0)]
    for e, n in pts:
        la, lo, _ = f.enu_to_geodetic(e, n)
        items.append(MissionItem(seq=0, command=16, frame=3, lat_deg=float(la),
                                 lon_deg=float(lo), alt_m=100.0))
    m = Mission.from_items(items)
    p = FlyParams(airspeed_m_s=20.0, eas2tas=1.1, wp_radius_m=60.0, navl1_period_s=17,
                  max_time_s=600)
    fl = fly(m, p)
    rt, rs = fl.progress.reached_t_s, fl.progress.reached_seq
    l1 = 0.3183099 * 0.75 * 17 * 22.0

    def dist_at(seq):
        t = rt[list(rs).index(seq)]
        i = int(np.argmin(np.abs(fl.track.t_s - t)))
        e, n = pts[seq - 1]
        return math.hypot(fl.en[i, 0] - e, fl.en[i, 1] - n)

    d90 = min(60.0 * 1.1 ** 2, l1)
    assert dist_at(2) == pytest.approx(d90, abs=2.5)          # 90 deg at seq 2
    assert dist_at(3) == pytest.approx(d90 * 45 / 90, abs=2.5)  # 45 deg at seq 3


def test_wind_changes_groundspeed():
    m, f = _square_mission(side_m=3000)
    p = FlyParams(airspeed_m_s=20.0, eas2tas=1.0, wind_e_m_s=5.0, max_time_s=100)
    fl = fly(m, p)
    gs = np.hypot(fl.track.vn_m_s, fl.track.ve_m_s)
    # first leg is eastbound, downwind: ground speed airspeed + wind once established
    assert np.median(gs[200:800]) == pytest.approx(25.0, abs=0.05)
    assert score_flight(fl).distance_p50_m < 1.0


def test_do_jump_repeats_and_speed():
    import time

    m, _ = _square_mission(side_m=800)
    items = list(m.items) + [MissionItem(seq=0, command=177, param1=1, param2=2)]
    mj = Mission.from_items(items)
    t0 = time.perf_counter()
    fl = fly(mj, FlyParams(max_time_s=3600))
    assert time.perf_counter() - t0 < 10
    assert fl.ended == "mission complete"
    assert list(fl.progress.reached_seq).count(2) == 3  # once + 2 repeats


def test_bad_parameters():
    with pytest.raises(InputError, match="roll_limit_deg"):
        FlyParams(roll_limit_deg=0)
    with pytest.raises(InputError, match="wind"):
        FlyParams(airspeed_m_s=10, wind_e_m_s=9)
    m = Mission.from_items([MissionItem(seq=0, command=16, frame=0, lat_deg=-35, lon_deg=149)])
    with pytest.raises(InputError, match="no positioned"):
        fly(m)


def test_fly_cli(tmp_path, capsys):
    mission = str(LOGS / "flaps.waypoints")
    rep = tmp_path / "fly.json"
    rc = main(["fly", mission, "--sitl", "--wp-radius", "50", "--navl1-period", "15",
               "--max-distance", "20", "--report", str(rep)])
    out = capsys.readouterr().out
    assert rc == 1 and "FAIL: distance p95" in out and "limit from model" in out
    import json

    assert json.loads(rep.read_text())["passed"] is False
    assert main(["fly", mission, "--max-distance", "200", "--plot", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["fly", str(tmp_path / "none.waypoints")]) == 3


def test_track_agreement_against_exact_distances():
    from uavspline.flight.score import nearest_on_polyline

    rng = np.random.default_rng(5)
    a = np.cumsum(rng.normal(0, 5, (300, 2)), axis=0)
    b = a + rng.normal(0, 3, a.shape)
    got = track_agreement(a, b, spacing_m=0.2)
    d = np.concatenate([nearest_on_polyline(a, b)[0], nearest_on_polyline(b, a)[0]])
    assert got["p95"] == pytest.approx(np.percentile(d, 95), abs=0.1)
    assert got["max"] == pytest.approx(d.max(), abs=0.1)


def test_l1_follows_a_dense_curve_outside_it_more_with_a_longer_period():
    # ArduPlane's L1 has no curvature feed-forward: on a dense polyline along an arc it settles
    # outside the arc, by an offset growing with the L1 distance (NAVL1_PERIOD). This is what
    # bounds how closely any dense (smoothed) mission can be flown.
    f = LocalFrame(-35.36, 149.16)
    R, sp = 150.0, 20.0
    pts = [(x, 0.0) for x in np.arange(0, 400, sp)]
    pts += [(400 + R * np.sin(a), R - R * np.cos(a)) for a in np.arange(0, np.pi, sp / R)]
    pts += [(400 - x, 2 * R) for x in np.arange(0, 400, sp)]
    pts += [(-R * np.sin(a), R + R * np.cos(a)) for a in np.arange(0, np.pi, sp / R)]
    pts = pts * 2 + [(0.0, 0.0)]
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.36, lon_deg=149.16)]
    for e, n in pts:
        la, lo, _ = f.enu_to_geodetic(e, n)
        items.append(MissionItem(seq=0, command=16, frame=3, param2=10.0, lat_deg=float(la),
                                 lon_deg=float(lo), alt_m=100.0))
    m = Mission.from_items(items)
    off = []
    for period in (17.0, 12.0, 8.0):
        s = score_flight(fly(m, FlyParams(airspeed_m_s=22.0, navl1_period_s=period)))
        late = s.track_t_s > s.track_t_s[0] + 60  # after the initial capture
        off.append(float(np.percentile(s.track_distance_m[late], 50)))
    assert off[0] > off[1] > off[2]
    assert off[0] > 10.0 and off[2] < 5.0
    # the steady-state formula bounds it, and is close where the integrator stays out
    from uavspline.flight.flysim import l1_arc_offset_m

    gs = 22.0 * fly(m, FlyParams(airspeed_m_s=22.0, max_time_s=1)).fly_params.eas2tas
    pred = [l1_arc_offset_m(R, gs, p) for p in (17.0, 12.0, 8.0)]
    assert all(o <= 1.05 * q for o, q in zip(off, pred))
    assert off[0] == pytest.approx(pred[0], rel=0.3)


def test_fly_cli_params_file(tmp_path, capsys):
    par = tmp_path / "sitl.param"
    par.write_text("AIRSPEED_CRUISE 22\nWP_RADIUS 50\nNAVL1_PERIOD 15\nROLL_LIMIT_DEG 40\n")
    mission = str(LOGS / "flaps.waypoints")
    rep = tmp_path / "r.json"
    assert main(["fly", mission, "--sitl", "--params", str(par), "--report", str(rep)]) == 0
    import json

    assert json.loads(rep.read_text())["roll_limit_deg"] == 40.0
    # an explicit argument beats the file
    assert main(["fly", mission, "--params", str(par), "--roll-limit", "35",
                 "--report", str(rep)]) == 0
    assert json.loads(rep.read_text())["roll_limit_deg"] == 35.0
    bad = tmp_path / "bad.param"
    bad.write_text("ROLL_LIMIT_DEG forty\n")
    assert main(["fly", mission, "--params", str(bad)]) != 0
    assert "bad.param" in capsys.readouterr().err


def test_do_change_speed_takes_effect():
    m, _ = _square_mission(side_m=2000)
    items = list(m.items)
    items.insert(3, MissionItem(seq=0, command=178, param1=0, param2=15.0))  # after seq 2
    ms = Mission.from_items(items)
    fl = fly(ms, FlyParams(airspeed_m_s=22.0, eas2tas=1.0, max_time_s=200))
    gs = np.hypot(fl.track.vn_m_s, fl.track.ve_m_s)
    t = fl.track.t_s
    t2 = fl.progress.reached_t_s[list(fl.progress.reached_seq).index(2)]
    assert 80 < t2 < 95  # 2 km east at 22 m/s
    assert np.all(gs[t < t2] == pytest.approx(22.0, abs=1e-6))
    assert np.all(gs[t > t2 + 0.2] == pytest.approx(15.0, abs=1e-6))


def test_quadplane_climbs_and_lands_vertically_and_goes_on():
    # VTOL takeoff 20 m north of home (ArduPlane ignores its lat/lon), a waypoint 1 km east,
    # VTOL land there, VTOL takeoff again, back to a waypoint 1 km west of the landing spot
    f = LocalFrame(-35.0, 149.0)

    def at(e, n, cmd, alt):
        la, lo, _ = f.enu_to_geodetic(e, n)
        return MissionItem(seq=0, command=cmd, frame=3, lat_deg=float(la), lon_deg=float(lo), alt_m=alt)

    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=0.0),
             at(0, 20, 84, 30.0), at(1000, 0, 16, 60.0), at(2000, 0, 85, 0.0), at(2000, 0, 84, 40.0),
             at(1000, 500, 16, 60.0)]
    fl = fly(Mission.from_items(items), FlyParams(max_time_s=600, eas2tas=1.0))
    assert fl.ended == "mission complete"
    assert list(fl.progress.reached_seq) == [1, 2, 3, 4, 5]
    e, n, h = fl.en[:, 0], fl.en[:, 1], np.asarray(fl.track.rel_alt_m)
    t = np.asarray(fl.track.t_s)
    rt = dict(zip(fl.progress.reached_seq, fl.progress.reached_t_s))
    # the first climb: at home, straight up at the VTOL climb rate, to 30 m
    up = t <= rt[1]
    assert np.max(np.hypot(e[up], n[up])) < 1e-9
    assert rt[1] == pytest.approx(30.0 / 2.5, abs=0.3)
    # the landing: a descent on one spot, from the approach altitude to the ground
    down = (t > rt[2] + 60) & (t <= rt[3])
    spot = fl.en[np.searchsorted(t, rt[3])]
    assert np.hypot(spot[0] - 2000, spot[1]) < 60  # reached as a waypoint
    assert np.max(np.hypot(e[down & (t > rt[3] - 20)] - spot[0], n[down & (t > rt[3] - 20)] - spot[1])) < 1e-9
    assert h[np.searchsorted(t, rt[3])] == pytest.approx(0.0, abs=0.2)
    # the second climb starts where it landed and reaches 40 m before flying on
    k4 = np.searchsorted(t, rt[4])
    assert np.hypot(e[k4] - spot[0], n[k4] - spot[1]) < 1e-9 and h[k4] == pytest.approx(40.0, abs=0.3)
