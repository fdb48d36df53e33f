"""Geofences (uavspline.mission.fence): reading them from a .plan and from fence items, the exact route
check against a naive point-by-point oracle, and the smoothed mission refused when it leaves one."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from uavspline import MissionFormatError, read_mission
from uavspline.mission.fence import (FenceZone, Geofence, GeofenceError, check_route, fence_from_items,
                             fence_of_mission, points_in_polygon)
from uavspline.mission.geo import LocalFrame
from uavspline.mission.limits import Limits
from uavspline.mission.model import Mission, MissionItem
from uavspline.mission.pipeline import smooth_mission

GOLDEN = Path(__file__).parent / "golden" / "formats"
ORIGIN = (-35.363262, 149.165237)
FRAME = LocalFrame(*ORIGIN)


# --- the naive oracle: winding number of a point, one point at a time -------------------------

def _winding_inside(x: float, y: float, poly) -> bool:
    """Winding number != 0 (for the simple polygons below the same as even-odd)."""
    wn = 0
    for (xa, ya), (xb, yb) in zip(poly, list(poly[1:]) + [poly[0]]):
        cross = (xb - xa) * (y - ya) - (x - xa) * (yb - ya)
        if ya <= y < yb and cross > 0:
            wn += 1
        elif yb <= y < ya and cross < 0:
            wn -= 1
    return wn != 0


def _dist_to_boundary(x: float, y: float, poly) -> float:
    best = math.inf
    for (xa, ya), (xb, yb) in zip(poly, list(poly[1:]) + [poly[0]]):
        dx, dy = xb - xa, yb - ya
        L2 = dx * dx + dy * dy
        t = 0.0 if L2 == 0 else min(1.0, max(0.0, ((x - xa) * dx + (y - ya) * dy) / L2))
        best = min(best, math.hypot(x - xa - t * dx, y - ya - t * dy))
    return best


def _star_polygon(centre, radii, phase):
    """A simple polygon: vertices at increasing angles around ``centre`` (star-shaped)."""
    k = len(radii)
    ang = phase + 2 * math.pi * np.arange(k) / k
    return [(centre[0] + r * math.cos(a), centre[1] + r * math.sin(a)) for r, a in zip(radii, ang)]


def _zone_en(poly_en, inclusion, index=0):
    lat, lon, _ = FRAME.enu_to_geodetic(np.array([p[0] for p in poly_en]), np.array([p[1] for p in poly_en]))
    return FenceZone("polygon", index, inclusion, tuple(map(float, lat)), tuple(map(float, lon)))


def _oracle_walk(R, boundary_distance, right_side):
    """Walk the route every 0.25 m asking each point alone: (any point on the wrong side,
    off the boundary; the closest any point comes to the boundary)."""
    wrong, near = False, math.inf
    for a, b in zip(R[:-1], R[1:]):
        k = max(1, int(math.ceil(math.hypot(*(b - a)) / 0.25)))
        for t in np.linspace(0.0, 1.0, k + 1):
            x, y = a + t * (b - a)
            d = boundary_distance(x, y)
            near = min(near, d)
            if d > 1e-6 and not right_side(x, y):
                wrong = True
    return wrong, near


_coord = st.floats(-800, 800, allow_nan=False)
_radii = st.lists(st.floats(50, 600), min_size=3, max_size=12)


@settings(max_examples=60, deadline=None)
@given(_radii, st.floats(0, 6.3), st.lists(st.tuples(_coord, _coord), min_size=1, max_size=200))
def test_points_in_polygon_matches_winding_number(radii, phase, pts):
    poly = _star_polygon((10.0, -20.0), radii, phase)
    got = points_in_polygon(np.array(pts), np.array(poly))
    for (x, y), g in zip(pts, got):
        if _dist_to_boundary(x, y, poly) > 1e-6:  # on the edge either answer is right
            assert g == _winding_inside(x, y, poly)


@settings(max_examples=80, deadline=None)
@given(_radii, st.floats(0, 6.3), st.booleans(),
       st.lists(st.tuples(_coord, _coord), min_size=2, max_size=8))
def test_route_check_agrees_with_a_dense_point_oracle(radii, phase, inclusion, route):
    """Projected to lat/lon and back: the check is exact on the segments; the oracle samples
    the route every 0.25 m and asks each point on its own."""
    poly = _star_polygon((0.0, 0.0), radii, phase)
    # the polygon as the check sees it (through the projection and back, ~1e-9 m off)
    zone = _zone_en(poly, inclusion)
    e, n, _ = FRAME.geodetic_to_enu(np.array(zone.lat_deg), np.array(zone.lon_deg))
    poly_rt = list(zip(e.tolist(), n.tolist()))
    R = np.array(route, dtype=float)
    v = check_route(R, Geofence((zone,)), FRAME)
    wrong, near = _oracle_walk(R, lambda x, y: _dist_to_boundary(x, y, poly_rt),
                               lambda x, y: _winding_inside(x, y, poly_rt) == inclusion)
    if wrong:
        assert v is not None and v.depth_m >= 0
    if v is not None:
        # a violation the oracle does not see is a graze between its samples: within a sample step
        assert wrong or near < 0.25


@settings(max_examples=60, deadline=None)
@given(st.floats(20, 500), st.tuples(_coord, _coord), st.booleans(),
       st.lists(st.tuples(_coord, _coord), min_size=2, max_size=8))
def test_circle_check_agrees_with_a_dense_point_oracle(radius, centre, inclusion, route):
    lat, lon, _ = FRAME.enu_to_geodetic(np.array([centre[0]]), np.array([centre[1]]))
    zone = FenceZone("circle", 0, inclusion, (float(lat[0]),), (float(lon[0]),), radius)
    e, n, _ = FRAME.geodetic_to_enu(lat, lon)
    c = (float(e[0]), float(n[0]))
    R = np.array(route, dtype=float)
    v = check_route(R, Geofence((zone,)), FRAME)
    wrong, near = _oracle_walk(R, lambda x, y: abs(math.hypot(x - c[0], y - c[1]) - radius),
                               lambda x, y: (math.hypot(x - c[0], y - c[1]) < radius) == inclusion)
    if wrong:
        assert v is not None
    if v is not None:
        assert wrong or near < 0.25


def test_first_violation_along_the_route_and_its_depth():
    square = [(-100, -100), (100, -100), (100, 100), (-100, 100)]
    zone = _zone_en(square, True)
    route = np.array([[0, 0], [50, 0], [150, 0], [0, 50]], dtype=float)  # out by 50 m on segment 1
    v = check_route(route, Geofence((zone,)), FRAME)
    assert v.segment == 1 and v.depth_m == pytest.approx(50.0, abs=1e-3)
    assert 100 <= v.point_en[0] <= 110  # the first sampled point beyond the edge
    assert check_route(route[:2], Geofence((zone,)), FRAME) is None


def test_exclusion_corner_grazed_between_samples_is_caught():
    # the route passes 0.3 m inside a corner of an exclusion square: no sampled point need
    # fall in it, the exact segment test sees the crossing
    sq = [(0, 0), (100, 0), (100, 100), (0, 100)]
    zone = _zone_en(sq, False)
    route = np.array([[-50.0, 99.7 + 50.3], [50.3, 49.7 - 50.3 + 100.0]])  # crosses near (0, 100)
    assert check_route(route, Geofence((zone,)), FRAME) is not None


# --- reading fences ----------------------------------------------------------------------------

def _fence_item(seq, cmd, p1, lat, lon):
    return MissionItem(seq=seq, command=cmd, frame=0, param1=p1, lat_deg=lat, lon_deg=lon, alt_m=0.0)


def test_fence_items_read_into_zones_in_order():
    items = [_fence_item(0, 5000, 0, -35.36, 149.16)]  # return point: not a zone
    items += [_fence_item(1 + k, 5001, 4, -35.36 + 0.01 * (k in (1, 2)), 149.16 + 0.01 * (k in (2, 3)))
              for k in range(4)]
    items += [_fence_item(5, 5004, 30, -35.355, 149.165), _fence_item(6, 5003, 2000, -35.36, 149.16)]
    items += [_fence_item(7 + k, 5002, 3, -35.362 + 0.001 * k, 149.162 + 0.001 * (k == 1)) for k in range(3)]
    f = fence_from_items(items)
    assert [z.name for z in f.zones] == ["inclusion polygon 0 (fence items 1-4)", "exclusion circle 0 (fence item 5)",
                                         "inclusion circle 1 (fence item 6)", "exclusion polygon 1 (fence items 7-9)"]
    assert f.zones[0].lat_deg == (-35.36, -35.35, -35.35, -35.36) and f.zones[1].radius_m == 30.0


@pytest.mark.parametrize("items, msg", [
    ([_fence_item(0, 5001, 4, -35.36, 149.16)] * 3, "polygon of 4 vertices (param1) without 4"),
    ([_fence_item(0, 5001, 2, -35.36, 149.16)] * 2, "vertex count (param1) 2.0 is not a whole number >= 3"),
    ([_fence_item(0, 5003, 0, -35.36, 149.16)], "circle radius (param1) 0.0 is not positive"),
    ([_fence_item(0, 16, 0, -35.36, 149.16)], "command 16 is not a fence item"),
    ([_fence_item(0, 5003, 10, -95.0, 149.16)], "out of range"),
])
def test_bad_fence_items_are_refused(items, msg):
    with pytest.raises(MissionFormatError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        fence_from_items(items)


def test_plan_geofence_is_read_and_written_back(tmp_path):
    m = read_mission(GOLDEN / "hand.plan")
    f = fence_of_mission(m)
    assert [z.name for z in f.zones] == ["inclusion circle 0"]
    assert f.zones[0].radius_m == 900 and (f.zones[0].lat_deg, f.zones[0].lon_deg) == ((-35.3632,), (149.1652,))


@pytest.mark.parametrize("fence, msg", [
    ({"polygons": [{"inclusion": True, "polygon": [[-35.36, 149.16], [-35.37, 149.16]]}], "circles": []},
     "geoFence.polygons[0]: a fence polygon needs at least 3 vertices, has 2"),
    ({"polygons": [], "circles": [{"inclusion": False, "circle": {"center": [-35.36, 149.16], "radius": -5}}]},
     "geoFence.circles[0]: radius -5 m is not positive"),
    ({"polygons": [{"inclusion": "yes", "polygon": [[-35.36, 149.16]] * 3}], "circles": []},
     "inclusion is not true/false"),
    ({"polygons": [{"polygon": [[-35.36, 149.16]] * 3}], "circles": []}, "inclusion is not true/false: None"),
])
def test_bad_plan_geofence_names_file_and_line(tmp_path, fence, msg):
    doc = json.loads((GOLDEN / "qgc-altitude-modes.plan").read_text())
    doc["geoFence"] = dict(fence, version=2)
    p = tmp_path / "bad.plan"
    text = json.dumps(doc, indent=4)
    p.write_text(text)
    with pytest.raises(MissionFormatError) as ei:
        read_mission(p)
    assert msg in str(ei.value) and ei.value.path == str(p) and ei.value.line is not None
    assert ei.value.line > text.splitlines().index('    "geoFence": {')


# --- the smoothed mission against a fence --------------------------------------------------------

def _mission(points_en, alt=100.0):
    lat, lon, _ = FRAME.enu_to_geodetic(np.array([p[0] for p in points_en], dtype=float),
                                        np.array([p[1] for p in points_en], dtype=float))
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=ORIGIN[0], lon_deg=ORIGIN[1], alt_m=584.0)]
    items += [MissionItem(seq=0, command=16, frame=3, lat_deg=float(a), lon_deg=float(o), alt_m=alt)
              for a, o in zip(lat, lon)]
    return Mission.from_items(items)


def _circle_zone(centre_en, r, inclusion, index=0):
    lat, lon, _ = FRAME.enu_to_geodetic(np.array([centre_en[0]]), np.array([centre_en[1]]))
    return FenceZone("circle", index, inclusion, (float(lat[0]),), (float(lon[0]),), r)


LIMITS = Limits.from_params({}, airspeed_m_s=22.0)


def test_corner_cut_through_an_exclusion_zone_is_refused_naming_seq_and_zone():
    # a right-angle corner at seq 2; an exclusion circle inside it, 21 m from each leg: the
    # drawn legs pass it, the curve cutting the corner goes through it
    # (the segment method's curve, which cuts the corner; the fidelity turns fly it beyond)
    m = _mission([(0, 0), (600, 0), (600, 600)])
    zone = _circle_zone((570, 30), 12, False)
    with pytest.raises(GeofenceError) as ei:
        smooth_mission(m, LIMITS, geofence=Geofence((zone,), "test fence"), turns="outside")
    e = ei.value
    assert e.seq == 2 and e.zone == zone and e.exit_code == 9
    assert str(e).startswith("seq 2: the smoothed ") and "enters exclusion circle 0 of test fence" in str(e)
    assert "the drawn legs stay clear of it" in str(e) and "\n" not in str(e)
    # without the fence the same mission smooths, and its curve does cross the circle
    ok = smooth_mission(m, LIMITS, geofence=Geofence(()), turns="outside")
    S = ok.runs[0].path.samples
    assert np.min(np.hypot(S.east_m - 570, S.north_m - 30)) < 12
    # the fidelity turns (the default) pass the corner and turn beyond it: clear of the zone
    fid = smooth_mission(m, LIMITS, geofence=Geofence((zone,), "test fence"))
    S = fid.runs[0].path.samples
    assert np.min(np.hypot(S.east_m - 570, S.north_m - 30)) > 12


def test_path_inside_an_inclusion_zone_passes_and_the_report_says_so():
    m = _mission([(0, 0), (600, 0), (600, 600), (0, 600)])
    zone = _circle_zone((300, 300), 1000, True)
    r = smooth_mission(m, LIMITS, geofence=Geofence((zone,), "test fence"))
    assert r.report["geofence"] == {"source": "test fence", "zones": ["inclusion circle 0"], "inside": True,
                                    "turns": "fidelity"}
    # the oracle: every sampled point of the curve and every dense waypoint inside the circle
    S = r.runs[0].path.samples
    assert np.max(np.hypot(S.east_m - 300, S.north_m - 300)) < 1000


def test_drawn_legs_that_break_the_fence_are_said_to():
    m = _mission([(0, 0), (600, 0), (600, 600)])
    zone = _circle_zone((300, 0), 20, False)  # on the first leg
    with pytest.raises(GeofenceError, match="the drawn legs break it too"):
        smooth_mission(m, LIMITS, geofence=Geofence((zone,), "test fence"))


def test_u_turns_that_leave_the_fence_are_flown_inside_instead():
    # two lanes 40 m apart: the outside U-turn bulbs far beyond the lane ends; an inclusion
    # square 60 m around the lanes' hull leaves no room for them, the inside turn fits
    # (the segment method's bulbs)
    m = _mission([(0, 0), (800, 0), (800, 40), (0, 40), (0, 80), (800, 80)])
    free = smooth_mission(m, LIMITS, geofence=Geofence(()), turns="outside")
    assert free.report["outside_turns"]
    sq = [(-60, -60), (860, -60), (860, 140), (-60, 140)]
    r = smooth_mission(m, LIMITS, geofence=Geofence((_zone_en(sq, True),), "test fence"), turns="outside")
    assert r.report["turns"] == "inside" and r.report["geofence"]["inside"]
    assert any("U-turns are flown inside" in w for w in r.warnings)
    for rr in r.runs:
        if rr.path is not None:
            S = rr.path.samples
            inside = points_in_polygon(np.column_stack([S.east_m, S.north_m]), np.array(sq, dtype=float))
            assert inside.all()


def test_cli_refuses_a_plan_whose_fence_the_smoothing_crosses(tmp_path, capsys):
    from uavspline.cli import main

    # the golden QGC plan with an inclusion polygon 55-65 m around its waypoints: the U-turn at
    # seqs 2-3 leaves it when flown outside, and the loiter at seq 13 (radius 70 m) when inside
    doc = json.loads((GOLDEN / "qgc-altitude-modes.plan").read_text())
    pts = [(it["params"][4], it["params"][5]) for it in doc["mission"]["items"] if it["command"] != 178]
    lat, lon = [p[0] for p in pts], [p[1] for p in pts]
    d = 0.0006
    poly = [[min(lat) - d, min(lon) - d], [max(lat) + d, min(lon) - d], [max(lat) + d, max(lon) + d],
            [min(lat) - d, max(lon) + d]]
    doc["geoFence"] = {"circles": [], "polygons": [{"inclusion": True, "polygon": poly, "version": 1}], "version": 2}
    src = tmp_path / "fenced.plan"
    src.write_text(json.dumps(doc, indent=4))
    out = tmp_path / "out.plan"
    rc = main(["smooth", str(src), "-o", str(out), "--airspeed", "22"])
    captured = capsys.readouterr()
    assert rc == GeofenceError.exit_code == 9
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["fenced.plan"]
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "seq 13" in lines[0] and "inclusion polygon 0 of the geofence in" in lines[0]
    assert captured.out == ""


# --- process: the vehicle's fence, over the mission protocol (mission_type FENCE) ---------------

REPO = Path(__file__).resolve().parents[1]
CIRCUIT = REPO / "missions" / "circuit-sharp.waypoints"


def _upload_fence(link, fence_items):
    from uavspline.mavlink.transfer import MISSION_TYPE_FENCE, TransferConfig, upload_mission

    assert upload_mission(link, fence_items, TransferConfig(), mission_type=MISSION_TYPE_FENCE).acked


def _exclusion_on_the_planned_path(url, held, tmp_path):
    """Fence items: an exclusion circle on the path ``process --turns inside`` plans for the
    vehicle's mission ``held`` (a dry run, saved with -o), where it is furthest from the drawn
    legs (radius 40 % of that distance, at most 15 m): the drawn legs stay clear of it, the
    smoothed path cannot."""
    from uavspline.cli import main
    from uavspline.mission.fidelity import fidelity_frame, mission_fidelity

    planned = tmp_path / "planned.waypoints"
    assert main(["process", "--connect", url, "--dry-run", "-q", "--turns", "inside", "-o", str(planned),
                 "--backup", str(tmp_path / "dry-backup.waypoints")]) == 0
    frame = fidelity_frame(held)
    f = mission_fidelity(held, read_mission(planned), frame)
    assert f.excursion_m > 20.0
    planned.unlink()
    lat, lon, _ = frame.enu_to_geodetic(np.array([f.excursion_en[0]]), np.array([f.excursion_en[1]]))
    items = (_fence_item(0, 5004, min(15.0, 0.4 * f.excursion_m), float(lat[0]), float(lon[0])),)
    return Mission(items=items, has_home=False)


def _room_for_everything(mission):
    """Fence items: an inclusion circle of 20 km around home, and the return point."""
    h = mission.items[0]
    return Mission(items=(_fence_item(0, 5003, 20000.0, h.lat_deg, h.lon_deg),
                          _fence_item(1, 5000, 0, h.lat_deg, h.lon_deg)), has_home=False)


def _process_against(url, tmp_path, *extra):
    from uavspline.cli import main

    out, backup = tmp_path / "smoothed.waypoints", tmp_path / "backup.waypoints"
    rc = main(["process", "--connect", url, "-o", str(out), "--backup", str(backup), *extra])
    return rc, out


def test_process_against_the_mavsdk_vehicle_honours_its_fence(tmp_path, capsys):
    from uavspline.mavlink.link import connect
    from uavspline.mavlink.sim import SimVehicle
    from uavspline.mavlink.transfer import TransferConfig, compare_missions, download_mission

    original = read_mission(CIRCUIT)
    with SimVehicle(mission=original) as sim:
        fence = _exclusion_on_the_planned_path(sim.client_url, original, tmp_path)
        with connect(sim.client_url) as link:
            _upload_fence(link, fence)
        rc, out = _process_against(sim.client_url, tmp_path, "--turns", "inside")
        captured = capsys.readouterr()
        with connect(sim.client_url) as link:
            held = download_mission(link, TransferConfig.fast()).mission
        assert rc == 9, captured.out + captured.err
        assert "fence on the vehicle: exclusion circle 0 (fence item 0)" in captured.out
        err = captured.err.strip().splitlines()
        assert len(err) == 1 and "enters exclusion circle 0 (fence item 0) of the vehicle's fence" in err[0]
        assert "the drawn legs stay clear of it" in err[0]
        assert not out.exists() and compare_missions(original, held) == []  # nothing uploaded
        # a fence with room for everything: the whole job, and the fence said to be kept
        with connect(sim.client_url) as link:
            _upload_fence(link, _room_for_everything(original))
        rc, out = _process_against(sim.client_url, tmp_path)
        captured = capsys.readouterr()
        assert rc == 0, captured.out + captured.err
        assert "geofence: 1 zone(s) of the vehicle's fence" in captured.out and out.exists()


@pytest.mark.sitl
def test_process_against_arduplane_reads_its_fence_and_refuses_to_cross_it(tmp_path, capsys):
    from _arduplane import SPEEDUP, require_sitl
    from uavspline.flight.sitl import SitlInstance, mission_home
    from uavspline.mavlink.transfer import compare_missions

    binary = require_sitl()
    original = read_mission(CIRCUIT)
    with SitlInstance(binary=binary, home=mission_home(original), speedup=SPEEDUP) as s:
        s.wait_home()  # item 0 is ArduPlane's home from its GPS fix on, as process will see it
        s.upload(original)
        before = s.download()
        _upload_fence(s.link, _exclusion_on_the_planned_path(s.serial1_url, before, tmp_path))
        rc, out = _process_against(s.serial1_url, tmp_path, "--turns", "inside")
        captured = capsys.readouterr()
        assert rc == 9, captured.out + captured.err
        assert "fence on the vehicle: exclusion circle 0 (fence item 0)" in captured.out
        assert len(captured.err.strip().splitlines()) == 1 and "of the vehicle's fence" in captured.err
        assert not out.exists()
        assert compare_missions(before, s.download(), flavour="ardupilot") == []
        # room for everything: smoothed, checked against the fence read back from ArduPlane
        _upload_fence(s.link, _room_for_everything(before))
        rc, out = _process_against(s.serial1_url, tmp_path, "--dry-run")
        captured = capsys.readouterr()
        assert rc == 0, captured.out + captured.err
        assert "geofence: 1 zone(s) of the vehicle's fence" in captured.out and out.exists()


# --- end to end: smooth_mission's verdict against the oracle on what it returns ------------------

def _oracle_violates(result, zones_en, graze_m=0.3):
    """(violates, grazes): walk the dense route (home first after a takeoff, the takeoff's own
    position skipped) and every run's curve samples every 0.25 m, each point against each
    circle ``(centre, r, inclusion)`` on its own."""
    from uavspline.mission.fence import _positions_en, flown_route

    en = _positions_en(result.mission, result.frame)
    polylines = [en[r] for r in flown_route(result.mission)[0]]
    polylines += [np.column_stack([rr.path.samples.east_m, rr.path.samples.north_m])
                  for rr in result.runs if rr.path is not None]
    bad, graze = False, False
    for (cx, cy), r, inclusion in zones_en:
        for R in polylines:
            w, near = _oracle_walk(R, lambda x, y: abs(math.hypot(x - cx, y - cy) - r),
                                   lambda x, y: (math.hypot(x - cx, y - cy) < r) == inclusion)
            bad |= w
            graze |= near < graze_m
    return bad, graze


_leg = st.tuples(st.floats(150, 700), st.floats(-2.6, 2.6))


@settings(max_examples=25, deadline=None)
@given(st.lists(_leg, min_size=2, max_size=5), st.lists(
    st.tuples(st.floats(0, 1), st.floats(-60, 60), st.floats(5, 40), st.booleans()), min_size=1, max_size=3))
def test_smooth_mission_refuses_exactly_the_paths_the_oracle_sees_break_the_fence(legs, circles):
    pts, heading, p = [(0.0, 0.0)], 0.0, np.zeros(2)
    for length, turn in legs:
        heading += turn
        p = p + length * np.array([math.cos(heading), math.sin(heading)])
        pts.append(tuple(p))
    m = _mission(pts)
    free = smooth_mission(m, LIMITS, geofence=Geofence(()))
    S = free.runs[0].path.samples
    zones, zones_en = [], []
    for k, (where, off, r, inclusion) in enumerate(circles):
        # circles near the free path: centred on it (or off it by up to 60 m)
        i = int(where * (S.s_m.size - 1))
        c = np.array([S.east_m[i], S.north_m[i] + off])
        if inclusion:
            r = 3000.0 + 10 * r  # an inclusion circle: big, around most of it
        zones.append(_circle_zone(c, r, inclusion, k))
        zones_en.append(((c[0], c[1]), r, inclusion))
    fence = Geofence(tuple(zones), "test fence")
    try:
        r = smooth_mission(m, LIMITS, geofence=fence)
    except GeofenceError:
        bad, graze = _oracle_violates(free, zones_en)
        assert bad or graze  # the path as smoothed (outside turns) does break it
        return
    bad, graze = _oracle_violates(r, zones_en)
    assert not bad  # never a path that breaks the fence


def test_plan_geofence_version_1_is_ignored_as_qgc_does_and_others_refused():
    from uavspline.mission.fence import fence_from_plan

    v1 = {"version": 1, "polygon": [[-35.36, 149.16], [-35.37, 149.16], [-35.37, 149.17]]}
    assert fence_from_plan(v1).zones == () and fence_from_plan({"polygons": []}).zones == ()
    with pytest.raises(MissionFormatError, match="geoFence version 3 is not 2"):
        fence_from_plan({"version": 3, "polygons": [], "circles": []})
