"""Tests of uavspline.flight.score: the README table, and the geometry against independent oracles."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod

from uavspline.errors import InputError
from uavspline.mavlink.logs import read_tlog
from uavspline.mission.model import Mission, MissionItem
from uavspline.flight.score import (
    LocalProjection,
    nearest_on_polyline,
    plan_path,
    score_flight,
    score_track,
)

LOGS = Path(__file__).resolve().parent.parent / "sitl_logs"

# sitl_logs/README.md: p50, p95, max distance (m), roll at >= 95% of the limit
README_TABLE = {
    "flaps-original": (10.0, 56.0, 66.8, 0.44),
    "CMAC-grid-original": (6.9, 47.4, 58.5, 0.33),
}


@pytest.mark.parametrize("name", sorted(README_TABLE))
def test_reproduces_readme_table(name):
    # the README's definition: the seq-order polyline, without the DO_JUMP legs
    s = score_flight(read_tlog(LOGS / f"{name}.tlog"), jump_legs=False, takeoff_at_home=False)
    p50, p95, dmax, sat = README_TABLE[name]
    assert s.distance_p50_m == pytest.approx(p50, rel=0.05)
    assert s.distance_p95_m == pytest.approx(p95, rel=0.05)
    assert s.distance_max_m == pytest.approx(dmax, rel=0.05)
    assert s.roll_saturation == pytest.approx(sat, rel=0.05)
    assert s.roll_limit_source == "log" and s.roll_limit_deg == 45.0


def test_seq0_is_not_the_origin():
    # the vehicle's read-back has seq 0 = 0/0; scoring against it must give the same numbers
    L = read_tlog(LOGS / "flaps-original.tlog")
    back = L.downloads[0].mission
    assert back.items[0].lat_deg == 0.0
    a, b = score_flight(L), score_flight(L, plan=back)
    assert b.distance_p95_m == pytest.approx(a.distance_p95_m, abs=1e-6)
    assert (b.origin_lat_deg, b.origin_lon_deg) == (back.items[1].lat_deg, back.items[1].lon_deg)


def test_projection_is_equidistant_from_centre():
    lat0, lon0 = -35.361279, 149.164230
    proj = LocalProjection(lat0, lon0)
    rng = np.random.default_rng(1)
    lat = lat0 + rng.uniform(-0.05, 0.05, 200)
    lon = lon0 + rng.uniform(-0.05, 0.05, 200)
    en = proj.to_en(lat, lon)
    _, _, dist = Geod(ellps="WGS84").inv(np.full(200, lon0), np.full(200, lat0), lon, lat)
    np.testing.assert_allclose(np.hypot(en[:, 0], en[:, 1]), dist, rtol=1e-9, atol=1e-6)
    back = proj.to_latlon(en)
    np.testing.assert_allclose(back[0], lat, atol=1e-10)
    np.testing.assert_allclose(back[1], lon, atol=1e-10)


def test_nearest_on_polyline_against_dense_sampling():
    rng = np.random.default_rng(3)
    V = np.cumsum(rng.normal(0, 100, (12, 2)), axis=0)
    V[5] = V[4]  # a zero-length segment must not break it
    P = rng.uniform(V.min(0) - 50, V.max(0) + 50, (500, 2))
    dense = np.concatenate([a + np.linspace(0, 1, 1501)[:, None] * (b - a)
                            for a, b in zip(V[:-1], V[1:])])
    oracle = np.sqrt(((P[:, None, :] - dense[None]) ** 2).sum(2)).min(1)
    d, seg, t = nearest_on_polyline(P, V, chunk=7)
    np.testing.assert_allclose(d, oracle, atol=0.1)
    assert np.all(d <= oracle + 1e-9)  # exact distance never exceeds a sampled one
    q = V[seg] + t[:, None] * (V[seg + 1] - V[seg])
    np.testing.assert_allclose(np.hypot(*(P - q).T), d, atol=1e-9)


def _mission(points_latlon, alt=100.0, frame=3, extra=()):
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=0.0, lon_deg=0.0, alt_m=0.0)]
    items += [MissionItem(seq=i + 1, command=16, frame=frame, lat_deg=la, lon_deg=lo, alt_m=alt)
              for i, (la, lo) in enumerate(points_latlon)]
    items += list(extra)
    return Mission.from_items(items)


def test_synthetic_offset_track_and_roll():
    proj = LocalProjection(-35.0, 149.0)
    en = np.array([[0, 0], [1000, 0], [1000, 1000]], float)
    lat, lon = proj.to_latlon(en)
    plan = plan_path(_mission(list(zip(lat, lon))))
    np.testing.assert_allclose(plan.en, en, atol=1e-6)
    # fly the first leg 10 m to the left (north) of it, 20 m above the plan
    x = np.linspace(100, 900, 801)
    tlat, tlon = proj.to_latlon(np.column_stack([x, np.full_like(x, 10.0)]))
    t = np.arange(x.size) * 0.1
    roll = np.where(np.arange(x.size) % 4 == 0, np.radians(44.0), np.radians(10.0))
    s = score_track(plan, t, tlat, tlon, np.full_like(x, 120.0), t, roll, roll_limit_deg=45.0)
    assert s.distance_p50_m == pytest.approx(10.0, abs=1e-3)
    assert s.distance_max_m == pytest.approx(10.0, abs=1e-3)
    assert s.alt_error_mean_m == pytest.approx(20.0)
    assert s.roll_saturation == pytest.approx(0.25, abs=0.002)  # 44 >= 0.95*45 = 42.75
    s2 = score_track(plan, t, tlat, tlon, np.full_like(x, 100.0), t, roll, roll_limit_deg=50.0)
    assert s2.roll_saturation == 0.0 and s2.alt_error_max_m == pytest.approx(0.0, abs=1e-9)


def test_corner_overshoot_and_cut():
    proj = LocalProjection(-35.0, 149.0)
    en = np.array([[0, 0], [1000, 0], [1000, 1000]], float)   # left turn at (1000, 0)
    lat, lon = proj.to_latlon(en)
    plan = plan_path(_mission(list(zip(lat, lon))))
    # overshoot: run 30 m past the corner (outside, east/south of it), then come back
    a = np.column_stack([np.linspace(600, 1030, 200), np.zeros(200)])
    b = np.column_stack([np.full(200, 1030.0), np.linspace(0, -25, 200)])
    c = np.column_stack([np.linspace(1030, 1000, 100), np.linspace(-25, 400, 100)])
    track = np.concatenate([a, b, c])
    tl = proj.to_latlon(track)
    t = np.arange(len(track)) * 0.1
    s = score_track(plan, t, tl[0], tl[1], np.full(len(t), 100.0), t, np.zeros(len(t)), 45.0)
    (corner,) = s.corners
    assert corner.seq == 2 and corner.turn_deg == pytest.approx(90.0, abs=0.01)
    assert corner.overshoot_m == pytest.approx(np.hypot(30, 25), rel=1e-3)
    assert corner.cut_m == pytest.approx(0.0, abs=1e-6)
    # cut the corner instead: straight diagonal inside
    d = np.column_stack([np.linspace(800, 1000, 300), np.linspace(0, 200, 300)])
    dl = proj.to_latlon(d)
    t = np.arange(len(d)) * 0.1
    s = score_track(plan, t, dl[0], dl[1], np.full(len(t), 100.0), t, np.zeros(len(t)), 45.0)
    assert s.corners[0].overshoot_m == pytest.approx(0.0, abs=1e-6)  # ends lie on the legs
    # the diagonal's midpoint (900, 100) is 100 m from both legs
    assert s.corners[0].cut_m == pytest.approx(100.0, rel=1e-2)
    assert s.worst_corner.seq == 2


def test_roll_limit_argument_when_log_has_none():
    L = read_tlog(LOGS / "flaps-original.tlog")
    s = score_flight(L, roll_limit_deg=30.0)
    assert s.roll_limit_source == "log"  # the log's value wins
    import dataclasses

    bare = dataclasses.replace(L, params={})
    s30 = score_flight(bare, roll_limit_deg=30.0)
    s45 = score_flight(bare)
    assert s30.roll_limit_source == "argument" and s45.roll_limit_source == "default"
    assert s30.roll_saturation > s45.roll_saturation
    assert s45.roll_saturation == pytest.approx(s.roll_saturation)


def test_errors():
    L = read_tlog(LOGS / "protocol-exchanges.tlog")
    one = _mission([(-35.0, 149.0)])
    with pytest.raises(InputError, match="positioned nav item"):
        plan_path(one)
    plan = plan_path(_mission([(-35.0, 149.0), (-35.01, 149.0)]))
    with pytest.raises(InputError, match="roll_limit_deg"):
        score_track(plan, [0.0], [-35.0], [149.0], [0.0], [0.0], [0.0], roll_limit_deg=0)
    with pytest.raises(InputError, match="no track samples"):
        score_track(plan, [0.0], [-35.0], [149.0], [0.0], [0.0], [0.0], 45.0, window=(5, 6))
    import dataclasses

    with pytest.raises(InputError, match="no complete mission"):
        score_flight(dataclasses.replace(L, transfers=()))


def test_do_jump_leg_is_part_of_the_path():
    # a square flown twice: 1 -> 2 -> 3 -> 4, DO_JUMP back to 1; the track flies the return
    # leg 4 -> 1, which is no leg of the seq-order polyline
    proj = LocalProjection(-35.0, 149.0)
    en = np.array([[0, 0], [1000, 0], [1000, 1000], [0, 1000]], float)
    lat, lon = proj.to_latlon(en)
    jump = MissionItem(seq=5, command=177, frame=0, param1=1.0, param2=1.0)
    a_lat, a_lon = proj.to_latlon([[2000.0, 1000.0]])
    after = MissionItem(seq=6, command=16, frame=3, lat_deg=float(a_lat[0]),
                        lon_deg=float(a_lon[0]), alt_m=100.0)
    mission = _mission(list(zip(lat, lon)), extra=(jump, after))
    plan = plan_path(mission)
    np.testing.assert_array_equal(plan.jump_seqs, [[4, 1]])
    assert plan_path(mission, jumps=False).jump_seqs.shape == (0, 2)
    # 5 m west of the return leg (x = -5, from y = 900 down to 100), 30 m above it
    y = np.linspace(900, 100, 801)
    track = np.column_stack([np.full_like(y, -5.0), y])
    tl = proj.to_latlon(track)
    t = np.arange(y.size) * 0.1
    zero = np.zeros_like(y)
    on = score_track(plan, t, *tl, np.full_like(y, 130.0), t, zero, roll_limit_deg=45.0)
    assert on.distance_max_m == pytest.approx(5.0, abs=1e-3)
    assert on.alt_error_max_m == pytest.approx(30.0, abs=1e-6)
    # the polyline alone: the nearest leg is 3 -> 4 / the leg to seq 6, far from the track
    off = score_track(plan_path(mission, jumps=False), t, *tl, np.full_like(y, 130.0), t, zero,
                      roll_limit_deg=45.0)
    oracle = np.min([np.hypot(track[:, 0] - p[0], track[:, 1] - p[1])
                     for a, b in zip(np.vstack([en, proj.to_en(after.lat_deg, after.lon_deg)])[:-1],
                                     np.vstack([en, proj.to_en(after.lat_deg, after.lon_deg)])[1:])
                     for p in a + np.linspace(0, 1, 2001)[:, None] * (b - a)], axis=0)
    np.testing.assert_allclose(off.track_distance_m, oracle, atol=0.5)
    assert off.distance_max_m > 400


def test_takeoff_vertex_is_where_the_aircraft_takes_off():
    # home at the origin; a takeoff whose lat/lon (ignored by ArduPlane) says 500 m north; the
    # first waypoint 1 km east; later a quadplane lands at 2 km east and takes off again there
    proj = LocalProjection(-35.0, 149.0)
    en = np.array([[0, 500], [1000, 0], [2000, 0], [2000, 800], [3000, 0]], float)
    lat, lon = proj.to_latlon(en)
    cmds = [22, 16, 85, 84, 16]
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=0.0)]
    items += [MissionItem(seq=i + 1, command=c, frame=3, lat_deg=float(a), lon_deg=float(b), alt_m=50.0)
              for i, (c, a, b) in enumerate(zip(cmds, lat, lon))]
    mission = Mission.from_items(items)
    plan = plan_path(mission, projection=proj)
    np.testing.assert_allclose(plan.en, [[0, 0], [1000, 0], [2000, 0], [2000, 0], [3000, 0]], atol=1e-6)
    drawn = plan_path(mission, projection=proj, takeoff_at_home=False)
    np.testing.assert_allclose(drawn.en, en, atol=1e-6)
    # flying home -> first waypoint on the line: on the path, not up to 500 m off it
    x = np.linspace(0, 1000, 101)
    tl = proj.to_latlon(np.column_stack([x, np.zeros_like(x)]))
    t = np.arange(x.size, dtype=float)
    zero = np.zeros_like(x)
    assert score_track(plan, t, *tl, zero + 50, t, zero, 45.0).distance_max_m < 1e-6
    far = score_track(drawn, t, *tl, zero + 50, t, zero, 45.0)
    assert far.distance_max_m == pytest.approx(500.0 * 1000.0 / np.hypot(1000.0, 500.0), rel=1e-6)
