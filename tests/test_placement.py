"""Dense waypoints placed so that ArduPlane's L1 guidance flies the planned path.

Oracles: the flight model (:func:`uavspline.flight.flysim.fly`, a step-by-step simulation of the same
L1 law and waypoint switching, independent of the phase-averaged formula in
:mod:`uavspline.geometry.placement`), scipy's BSpline of the report for the geometry, and real
ArduPlane SITL where ``../shared/sitl/arduplane`` exists.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import BSpline

from uavspline.flight.flysim import FlyParams, FlyStart, fly
from uavspline.mission.geo import LocalFrame
from uavspline.mission.model import Mission, MissionItem
from uavspline.geometry.placement import GuidanceModel, flown_radius_m, inward_offsets_m, placement_radius_m

HOME = (-35.363262, 149.165237, 584.0)
#: the SITL plane model's airframe as the flight model flies it (fitted in test_flysim)
SPEED_RATIO, EFFICIENCY = 1.08, 0.74


def _model(acceptance_m, period=15.0):
    return GuidanceModel(ground_speed_m_s=SPEED_RATIO * 22.0, navl1_period_s=period, navl1_damping=0.75,
                         acceptance_m=acceptance_m, turn_efficiency=EFFICIENCY)


def _circle_mission(radius_m, acceptance_m, step_deg=10.0, laps=3, takeoff=False, centre_n=700.0):
    f = LocalFrame(HOME[0], HOME[1])
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=HOME[0], lon_deg=HOME[1], alt_m=HOME[2])]
    if takeoff:
        items.append(MissionItem(seq=0, command=22, frame=3, param1=15.0, alt_m=100.0))
    n = int(round(360 / step_deg))
    for _ in range(laps):
        for k in range(n):
            th = math.radians(-90.0 + k * step_deg)
            la, lo, _ = f.enu_to_geodetic(radius_m * math.cos(th), centre_n + radius_m * math.sin(th))
            items.append(MissionItem(seq=0, command=16, frame=3, lat_deg=float(la), lon_deg=float(lo),
                                     alt_m=100.0, param2=acceptance_m))
    return Mission.from_items(items), f


def _flown_radius_model(wp_radius, acceptance, period=15.0):
    mission, f = _circle_mission(wp_radius, acceptance)
    p = FlyParams(airspeed_m_s=22.0, roll_limit_deg=45.0, navl1_period_s=period, turn_efficiency=EFFICIENCY,
                  eas2tas=SPEED_RATIO, max_time_s=150.0)
    fl = fly(mission, p, start=FlyStart(wp_radius, 700.0 - 40.0, 100.0, 0.0, 1))
    keep = fl.track.t_s > 60.0  # settled
    return np.hypot(fl.en[keep, 0], fl.en[keep, 1] - 700.0)


@pytest.mark.parametrize("wp_radius, acceptance", [(70, 52), (100, 52), (100, 20), (130, 52), (160, 40)])
def test_steady_offset_formula_agrees_with_the_step_simulation(wp_radius, acceptance):
    r = _flown_radius_model(wp_radius, acceptance)
    spacing = 2 * math.pi * wp_radius / 36
    predicted = float(flown_radius_m(_model(acceptance), wp_radius, spacing))
    flown = float(np.median(r))
    # within 1.5 m or a quarter of the offset (the phase average ignores the roll lag)
    assert predicted == pytest.approx(flown, abs=max(1.5, 0.25 * (flown - wp_radius)))
    assert predicted > wp_radius + 3.0  # L1 does fly outside


@pytest.mark.parametrize("radius, acceptance", [(100, 52), (130, 52), (150, 30)])
def test_placed_circle_is_flown_on_the_circle(radius, acceptance):
    m = _model(acceptance)
    placed = float(placement_radius_m(m, radius, 2 * math.pi * radius / 36))
    assert placed < radius
    assert float(flown_radius_m(m, placed, 2 * math.pi * placed / 36)) == pytest.approx(radius, abs=0.05)
    r = _flown_radius_model(placed, acceptance)
    assert np.percentile(np.abs(r - radius), 95) <= 2.0


def test_offsets_vanish_on_straight_stretches_and_grow_with_curvature():
    m = _model(52)
    k = np.array([0.0, 1e-6, 1 / 2000, 1 / 500, 1 / 200, 1 / 100])
    off = inward_offsets_m(m, k, np.full(k.size, 25.0))
    assert off[0] == 0.0 and off[1] == 0.0
    assert np.all(np.diff(off[1:]) > 0)
    exact = [100 - float(placement_radius_m(m, 100.0, 25.0)), 200 - float(placement_radius_m(m, 200.0, 25.0))]
    assert off[-1] == pytest.approx(exact[0], abs=0.05) and off[-2] == pytest.approx(exact[1], abs=0.05)


def test_pipeline_moves_dense_waypoints_toward_the_centre_of_curvature():
    """On every run, each dense waypoint sits on the curve without placement, and with placement
    it is moved along the curve's normal, toward its centre, by no more than the L1 distance."""
    from uavspline import smooth_mission
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.mission.formats import read_mission
    from uavspline.mission.limits import Limits
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "sitl_logs" / "flaps.waypoints"
    lim = Limits(airspeed_m_s=22.0, navl1_period_s=15.0).with_airframe(DEFAULT_AIRFRAME)
    mission = read_mission(path)
    on = smooth_mission(mission, lim, place=False)
    placed = smooth_mission(mission, lim)
    assert placed.report["placement"]["offset_max_m"] > 3.0
    assert on.report["placement"] is None
    l1 = placed.report["placement"]["l1_distance_m"]
    moved = 0
    for r_on, r_pl in zip(on.runs, placed.runs):
        if r_on.path is None:
            continue
        H = r_on.path.horizontal.spline
        assert len(r_on.dense_enu) == len(r_pl.dense_enu)
        u = np.linspace(H.t[H.k], H.t[-H.k - 1], 200001)
        C = H(u)
        for p0, p1 in zip(r_on.dense_enu[:, :2], r_pl.dense_enu[:, :2]):
            j = int(np.argmin(np.hypot(*(C - p0).T)))
            d1, d2 = H(u[j], 1), H(u[j], 2)
            k_signed = (d1[0] * d2[1] - d1[1] * d2[0]) / np.hypot(*d1) ** 3
            normal_left = np.array([-d1[1], d1[0]]) / np.hypot(*d1)
            shift = p1 - p0
            along = float(np.dot(shift, d1 / np.hypot(*d1)))
            across = float(np.dot(shift, normal_left))
            assert abs(along) < 0.2 and np.hypot(*shift) <= l1
            if np.hypot(*shift) > 0.05:
                assert np.sign(across) == np.sign(k_signed)  # toward the centre
                moved += 1
    assert moved > 20


@pytest.mark.sitl
def test_sitl_flies_the_placed_circle_on_the_circle(tmp_path):
    """Real ArduPlane: a 100 m circle placed by the model, flown within 2.5 m (p95)."""
    from _arduplane import SPEEDUP, require_sitl

    binary = require_sitl()
    from uavspline.mavlink.logs import read_tlog
    from uavspline.flight.sitl import fly_mission

    radius, acceptance = 100.0, 52.0
    placed = float(placement_radius_m(_model(acceptance), radius, 2 * math.pi * radius / 36))
    mission, f = _circle_mission(placed, acceptance, laps=2, takeoff=True)
    flight = fly_mission(mission, tmp_path / "circle.tlog", binary=binary, speedup=SPEEDUP,
                         params={"NAVL1_PERIOD": 15.0}, time_limit_s=200.0)
    log = read_tlog(flight.tlog_path)
    tr = log.track
    cur = np.interp(tr.t_s, log.progress.current_t_s, log.progress.current_seq)
    second_lap = cur >= 2 + 36 + 3
    e, n, _ = f.geodetic_to_enu(tr.lat_deg[second_lap], tr.lon_deg[second_lap])
    r = np.hypot(e, n - 700.0)
    assert len(r) > 200
    assert np.percentile(np.abs(r - radius), 95) <= 2.5, (np.median(r), np.percentile(np.abs(r - radius), 95))
    # 100 m is tighter than the default airframe's planning radius at 22 m/s (107 m, 36 deg): the
    # roll flown stays within 0.9 x ROLL_LIMIT_DEG
    roll = np.degrees(np.abs(np.interp(tr.t_s[second_lap], log.attitude.t_s, log.attitude.roll_rad)))
    assert roll.max() <= 0.9 * 45.0, roll.max()
    # and without the placement it would have been flown 10+ m outside (the model, checked above)
    assert float(flown_radius_m(_model(acceptance), radius, 2 * math.pi * radius / 36)) > radius + 9.0
