"""The product's promise, flown by ArduPlane: the smoothed mission is flyable, the original not.

For every mission in ``missions/`` and ``../shared/missions-real/``: smoothed the way ``process``
smooths it for ArduPlane SITL's vehicle (AIRSPEED_CRUISE 22, ROLL_LIMIT_DEG 45, NAVL1_PERIOD 15,
the default airframe: turns planned at 0.8 × 45° for the SITL plane's real turn rate, dense
waypoints placed for L1), then flown

- by the flight model fitted to SITL (:meth:`uavspline.flight.flysim.FlyParams.arduplane_sitl`; it agrees
  with SITL within max(3 m, 25 %), ``benchmarks/bench_model_vs_sitl.py``), and
- by real ArduPlane SITL where ``../shared/sitl/arduplane`` exists (skipped with the reason
  elsewhere): a few minutes of each mission at speedup 40.

The smoothed flight must stay within ``P95_PATH_M`` (p95) of the planned path (the dense
waypoints are placed inside curves so that the track, not the waypoint polygon, lies on it) and
``P95_MAX_M`` of the mission the vehicle holds, its roll at or under 0.9 × ROLL_LIMIT_DEG and never
at the limit, and the path must not cut across the mission's turns (``pipeline.cut_across``);
the original must exceed ``P95_MAX_M`` or reach the roll limit. Missions with terrain-following
legs are not flown in SITL: it has no terrain data and refuses to arm ("waiting for terrain
data"); the model flies them.

``NOT_YET`` lists the missions the pipeline does not make flyable yet, each with the reason
measured on it; they are strict xfails, so fixing one fails the suite until it moves out.
"""
from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pytest

from uavspline.flight.flysim import FlyParams, fly
from uavspline.mission.formats import read_mission
from uavspline.flight.score import score_flight

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "missions").glob("*.waypoints")) + \
    sorted((ROOT.parent / "shared" / "missions-real").glob("*.waypoints"))
IDS = [p.name for p in MISSIONS]
AIRSPEED = 22.0
ROLL_LIMIT_DEG = 45.0
#: ArduPlane SITL's vehicle (plane.parm and the flights' ROLL_LIMIT_DEG)
VEHICLE = {"AIRSPEED_CRUISE": AIRSPEED, "ROLL_LIMIT_DEG": ROLL_LIMIT_DEG, "NAVL1_PERIOD": 15.0,
           "WP_RADIUS": 50.0}
MODEL = FlyParams.arduplane_sitl(airspeed_m_s=AIRSPEED, roll_limit_deg=ROLL_LIMIT_DEG, navl1_period_s=15.0,
                                 wp_radius_m=50.0, max_time_s=1800.0)
P95_MAX_M = 10.0
P95_PATH_M = 7.0
ROLL_MAX_DEG = 0.9 * ROLL_LIMIT_DEG
#: SITL flights: flight-time limit (s) and speedup
SITL_FLIGHT_S = 240.0
SITL_SPEEDUP = 40.0
#: The smoothing of the tests below that are not about the vehicle: 30 degrees of bank for an
#: ideal airframe, flown by the ideal model at ArduPlane's defaults.
SMOOTH_BANK_DEG = 30.0
IDEAL_MODEL = FlyParams(airspeed_m_s=AIRSPEED, roll_limit_deg=ROLL_LIMIT_DEG, max_time_s=1800.0)
IDEAL_P95_MAX_M = 5.0


#: Measured with the fidelity turns (the default), the guidance lead of one L1 distance, the
#: tight and searched turns (grouped ones with the flight margin), forever DO_JUMP connectors:
#: flown by the SITL-fitted model at p95 8.5-10.9 m from the mission held (against 10) and
#: 7.9-12.0 m from the planned path (against 7; on a steady turn at the planning radius the
#: model's floor is 7.1 m, benchmarks/bench_tracking_floor.py), at up to 43 deg of roll (real
#: ArduPlane: at most 39.6 deg on the same missions, docs/flight.md). Numbers: held-mission p95 / planned-path p95 /
#: largest roll (and the share of time at the roll limit, where not 0).
_FIDELITY = "fidelity turns: model p95 {} m from the mission held, {} m from the path, roll {} deg"
NOT_YET = {
    "circuit-sharp.waypoints": _FIDELITY.format(9.3, 9.3, 34),
    "survey-short-lanes.waypoints": _FIDELITY.format(10.9, 12.0, 39),
    "CMAC-grid.waypoints": _FIDELITY.format(10.5, 11.3, 43) + ", 0.02 % at the limit",
    "Dalby-OBC2016.waypoints": _FIDELITY.format(10.0, 7.9, 39) + ", 0.07 % at the limit",
    "ap-terrain.waypoints": _FIDELITY.format(8.5, 9.1, 37),
    "flaps.waypoints": _FIDELITY.format(10.4, 8.9, 37),
}


def vehicle_limits():
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.limits import Limits

    return Limits.from_params(VEHICLE).with_airframe(DEFAULT_AIRFRAME)


@functools.lru_cache(maxsize=None)
def smoothed(path: Path, lead: bool = True):
    from uavspline import smooth_mission

    return smooth_mission(read_mission(path), vehicle_limits(), lead=lead)


@functools.lru_cache(maxsize=None)
def flown(path: Path, smooth: bool, lead: bool = True):
    mission = smoothed(path, lead).mission if smooth else read_mission(path)
    return score_flight(fly(mission, MODEL))


def on_path(result, flight):
    """p95 distance of the flown track to the planned path, and the largest roll, while the
    vehicle flies the dense waypoints (first pass)."""
    from uavspline.geometry.placement import first_pass_on_runs, track_to_path_m

    tr = flight.track
    m = first_pass_on_runs(result, flight.progress, tr.t_s)
    assert m.sum() > 100, "too few samples on the path"
    d = track_to_path_m(result, tr.lat_deg[m], tr.lon_deg[m])
    roll = np.interp(tr.t_s[m], flight.attitude.t_s, flight.attitude.roll_rad)
    return float(np.percentile(d, 95)), float(np.degrees(np.max(np.abs(roll))))


def terrain_following(mission) -> bool:
    return any(it.frame in (10, 11) for it in mission.items)


def test_missions_found():
    assert len(MISSIONS) >= 3


@pytest.mark.parametrize("path", MISSIONS, ids=IDS)
def test_original_is_not_flyable_as_drawn(path):
    s = flown(path, False)
    assert s.distance_p95_m > P95_MAX_M or s.roll_saturation > 0, s.to_dict()


@pytest.mark.parametrize("path", [
    pytest.param(p, marks=pytest.mark.xfail(strict=True, reason=NOT_YET[p.name])) if p.name in NOT_YET
    else p for p in MISSIONS], ids=IDS)
def test_smoothed_is_flyable(path):
    # flyable and still the mission: a path that cuts across the turns (a lane pattern or a
    # circuit collapsed to a line) is easy to fly and useless
    from uavspline.mission.pipeline import cut_across

    r = smoothed(path)
    assert cut_across(r.report) is None, cut_across(r.report)
    s = flown(path, True)
    assert s.distance_p95_m <= P95_MAX_M, s.to_dict()
    assert s.roll_saturation == 0.0, s.to_dict()
    p95, roll = on_path(r, fly(r.mission, MODEL))
    assert p95 <= P95_PATH_M and roll <= ROLL_MAX_DEG, (p95, roll)


@pytest.mark.sitl
@pytest.mark.parametrize("path", [
    pytest.param(p, marks=pytest.mark.xfail(strict=True, reason=NOT_YET[p.name])) if p.name in NOT_YET
    else p for p in MISSIONS], ids=IDS)
def test_smoothed_is_flyable_in_arduplane(path):
    """Real ArduPlane flies the smoothed mission within P95_PATH_M of the planned path and
    P95_MAX_M of what it holds, its roll at or under 0.9 x ROLL_LIMIT_DEG (the first
    SITL_FLIGHT_S seconds of the mission)."""
    from _arduplane import require_sitl

    binary = require_sitl()
    from uavspline.mavlink.logs import read_tlog
    from uavspline.flight.sitl import fly_mission

    r = smoothed(path)
    mission = r.mission
    if terrain_following(mission):
        pytest.skip("terrain-following legs: SITL has no terrain data and will not arm")
    with tempfile.TemporaryDirectory(prefix="flyability-") as tmp:
        flight = fly_mission(mission, Path(tmp) / "f.tlog", binary=binary, speedup=SITL_SPEEDUP,
                             params={k: v for k, v in VEHICLE.items() if k != "AIRSPEED_CRUISE"},
                             time_limit_s=SITL_FLIGHT_S)
        log = read_tlog(flight.tlog_path)
    s = score_flight(log, plan=flight.held)
    assert s.samples > 100, s.to_dict()
    assert s.distance_p95_m <= P95_MAX_M, s.to_dict()
    assert s.roll_saturation == 0.0, s.to_dict()
    p95, roll = on_path(r, log)
    assert p95 <= P95_PATH_M and roll <= ROLL_MAX_DEG, (p95, roll)


def test_without_the_lead_the_turns_are_flown_wide():
    path = ROOT / "missions" / "climb-steps.waypoints"
    with_lead, without = flown(path, True, True), flown(path, True, False)
    assert with_lead.distance_p95_m <= P95_MAX_M, with_lead.to_dict()
    assert without.distance_p95_m > 2 * with_lead.distance_p95_m, (with_lead.to_dict(), without.to_dict())


def _after_takeoff(waypoints_en, **kw):
    """Smooth a mission: home, a takeoff (its lat/lon left 0: ArduPlane ignores it), the
    waypoints (east, north m), the last one a NAV_LAND; returns the result and the first run's
    horizontal spline (scipy, from the report: an independent evaluation)."""
    from scipy.interpolate import BSpline

    from uavspline import smooth_mission
    from uavspline.mission.geo import LocalFrame
    from uavspline.mission.limits import Limits
    from uavspline.mission.model import Mission, MissionItem

    f = LocalFrame(-35.0, 149.0)
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=0.0),
             MissionItem(seq=0, command=22, frame=3, param1=15.0, alt_m=60.0)]
    for k, (e, n) in enumerate(waypoints_en):
        la, lo, _ = f.enu_to_geodetic(e, n)
        last = k == len(waypoints_en) - 1
        items.append(MissionItem(seq=0, command=21 if last else 16, frame=3, lat_deg=float(la),
                                 lon_deg=float(lo), alt_m=0.0 if last else 100.0))
    res = smooth_mission(Mission.from_items(items),
                         Limits(airspeed_m_s=AIRSPEED, bank_max_deg=SMOOTH_BANK_DEG), **kw)  # ideal airframe
    H = res.report["runs"][0]["horizontal"]
    return res, BSpline(np.array(H["knots"]), np.array(H["control_points"]), H["degree"])


@pytest.mark.xfail(strict=True, reason="fidelity turns: flown by the ideal model at p95 5.7 m, max 58 m "
                                      "from the mission held (the limit: max 5 m)")
def test_the_turn_after_a_takeoff_is_smoothed_from_where_the_aircraft_took_off():
    # climb-out north to the first waypoint, then a 56 degree turn there onto the next leg
    res, sp = _after_takeoff([(0, 1500), (1200, 2300), (2400, 2300), (3000, 1000), (3000, 0)])
    d = sp(0.0, 1)
    assert np.dot(d / np.hypot(*d), [0.0, 1.0]) > 1 - 1e-9  # leaves along home -> waypoint 2
    s = score_flight(fly(res.mission, IDEAL_MODEL))
    # the turn exits' acceptance (pipeline.exit_leads) is tuned on ArduPlane SITL's airframe; the
    # ideal one rolls out faster and ends 1 m further off at one exit (max 5.2 m, 4.2 m without)
    assert s.distance_p95_m <= IDEAL_P95_MAX_M and s.distance_max_m <= 1.25 * IDEAL_P95_MAX_M, s.to_dict()
    assert s.roll_saturation == 0.0, s.to_dict()


#: Climb-out north to waypoint 2, then back south-east: a 158 degree turn.
REVERSAL = [(0, 1500), (600, 0), (2000, -800), (3000, 0)]


def test_a_first_waypoint_that_reverses_the_climb_out_gets_a_bulb_not_a_corner():
    # a 158 degree turn after the climb-out, flown as a bulb about waypoint 2, within the bound
    res, sp = _after_takeoff(REVERSAL)
    d = sp(0.0, 1)
    assert np.dot(d / np.hypot(*d), [0.0, 1.0]) > 1 - 1e-9  # leaves the run's start northwards
    u = np.linspace(0.0, 1.0, 40001)
    d1, d2 = sp(u, 1), sp(u, 2)
    k = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3
    assert k.max() <= res.report["limits"]["k_h_1_m"] * (1 + 1e-6)
    s = score_flight(fly(res.mission, IDEAL_MODEL))
    assert s.roll_saturation == 0.0, s.to_dict()


@pytest.mark.xfail(strict=True, reason="bulb turns (turnplan._bulb): the ideal model flies the reversal's "
                                      "bulb at p95 6.1 m from the mission held (limit 5 m; the loop beyond "
                                      "waypoint 2 it replaced: 3.6 m); real ArduPlane flies it at p95 8.7 m "
                                      "against 9.2 m for the loop (test_a_climb_out_reversal_is_flown_"
                                      "about_its_waypoint_in_arduplane)")
def test_a_first_waypoint_that_reverses_the_climb_out_is_tracked_closely_by_the_ideal_model():
    res, _ = _after_takeoff(REVERSAL)
    s = score_flight(fly(res.mission, IDEAL_MODEL))
    assert s.distance_p95_m <= IDEAL_P95_MAX_M, s.to_dict()


@pytest.mark.sitl
def test_a_climb_out_reversal_is_flown_about_its_waypoint_in_arduplane():
    """The reversal smoothed for ArduPlane SITL's vehicle and flown in it: a bulb about waypoint
    2 within 1.5 turn radii of the drawn legs (the loop beyond it went 2 out), tracked within
    P95_MAX_M of what the vehicle holds, its roll at or under 0.9 x ROLL_LIMIT_DEG, waypoint 2
    passed within the pass distance."""
    from _arduplane import require_sitl

    binary = require_sitl()
    from uavspline import smooth_mission, turnplan
    from uavspline.flight.sitl import fly_mission
    from uavspline.mavlink.logs import read_tlog
    from uavspline.mission.fidelity import fidelity_frame, mission_fidelity, track_fidelity

    drawn = _after_takeoff(REVERSAL)[0].original
    r = smooth_mission(drawn, vehicle_limits())
    R = r.report["limits"]["turn_radius_m"]
    plan = mission_fidelity(drawn, r.mission, r.frame)
    assert plan.excursion_m <= turnplan.BULB_EXCURSION_TURN_RADII * R + 5.0, plan.excursion_m
    with tempfile.TemporaryDirectory(prefix="reversal-") as tmp:
        flight = fly_mission(r.mission, Path(tmp) / "f.tlog", binary=binary, speedup=SITL_SPEEDUP,
                             params={k: v for k, v in VEHICLE.items() if k != "AIRSPEED_CRUISE"},
                             time_limit_s=SITL_FLIGHT_S)
        log = read_tlog(flight.tlog_path)
    s = score_flight(log, plan=flight.held)
    assert s.samples > 100, s.to_dict()
    assert s.distance_p95_m <= P95_MAX_M and s.roll_saturation == 0.0, s.to_dict()
    _, roll = on_path(r, log)
    assert roll <= ROLL_MAX_DEG, roll
    f = fidelity_frame(drawn)
    e, n, _ = f.geodetic_to_enu(log.track.lat_deg, log.track.lon_deg, np.zeros(len(log.track.lat_deg)))
    flown = track_fidelity(drawn, np.column_stack([e, n]), f)
    w2 = next(w for w in flown.waypoints if w.seq == 2)
    assert w2.distance_m <= turnplan.PASS_M, w2


def test_a_two_waypoint_leg_that_reverses_the_climb_out_gets_a_bulb():
    # climb-out north to waypoint 2, then straight to the landing south-east: a leg between two
    # anchors (no waypoint in between) reversing the climb-out by 158 degrees; kept as drawn it
    # is a corner the aircraft overshoots by a turn diameter, here it is a Dubins bulb
    from uavspline.mission.model import NAV_WAYPOINT

    res, sp = _after_takeoff([(0, 1500), (600, 0)], turns="outside")  # the segment method's bulb
    run = res.report["runs"][0]
    assert run["node_seqs"] == [2, 3]
    assert [t["seqs"] for t in res.report["outside_turns"]] == [[2, 3]]
    items = res.original.items
    ends = [np.array(res.frame.geodetic_to_enu(items[i].lat_deg, items[i].lon_deg, 0.0)[:2], dtype=float)
            for i in (2, 3)]
    assert np.allclose(sp(0.0), ends[0], atol=1e-6) and np.allclose(sp(1.0), ends[1], atol=1e-6)
    d0, d1 = sp(0.0, 1), sp(1.0, 1)
    assert np.dot(d0 / np.hypot(*d0), [0.0, 1.0]) > 1 - 1e-9  # leaves waypoint 2 along the climb-out
    leg = (ends[1] - ends[0]) / np.hypot(*(ends[1] - ends[0]))
    assert np.dot(d1 / np.hypot(*d1), leg) > 1 - 1e-9  # and lands along the leg
    u = np.linspace(0.0, 1.0, 40001)
    d1, d2 = sp(u, 1), sp(u, 2)
    k = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3
    assert k.max() <= res.report["limits"]["k_h_1_m"] * (1 + 1e-6)
    # the dense waypoints are flown between waypoint 2 and the landing
    cmds = [it.command for it in res.mission.items]
    assert cmds[:3] == [16, 22, 16] and cmds[-1] == 21 and len(cmds) > 5
    assert all(c == NAV_WAYPOINT for c in cmds[3:-1])
    s = score_flight(fly(res.mission, IDEAL_MODEL))
    assert s.distance_max_m <= IDEAL_P95_MAX_M and s.roll_saturation == 0.0, s.to_dict()
    drawn = score_flight(fly(res.original, IDEAL_MODEL))
    assert drawn.distance_max_m > 4 * IDEAL_P95_MAX_M or drawn.roll_saturation > 0, drawn.to_dict()
