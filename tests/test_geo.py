"""Local frame: checked against pyproj.Geod geodesics (an independent computation)."""
import math

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st
from pyproj import Geod

from uavspline import InputError, Mission, MissionItem
from uavspline.mission.geo import LocalFrame, enu2geodetic, frame_for_mission, geodetic2enu, origin_item

GEOD = Geod(ellps="WGS84")

origins = st.tuples(st.floats(-85, 85), st.floats(-180, 180))


def _points_around(lat0, lon0, n, rng, max_m=100e3):
    az = rng.uniform(-180, 180, n)
    dist = rng.uniform(0, max_m, n)
    lon, lat, _ = GEOD.fwd(np.full(n, lon0), np.full(n, lat0), az, dist)
    return np.asarray(lat), np.asarray(lon), az, dist


@settings(max_examples=40, deadline=None)
@given(origins, st.integers(0, 2**32 - 1))
def test_round_trip_below_1_mm(origin, seed):
    lat0, lon0 = origin
    rng = np.random.default_rng(seed)
    lat, lon, _, _ = _points_around(lat0, lon0, 200, rng)
    alt = rng.uniform(-100, 5000, 200)
    f = LocalFrame(lat0, lon0, 584.0)
    lat2, lon2, alt2 = f.enu_to_geodetic(*f.geodetic_to_enu(lat, lon, alt))
    _, _, err = GEOD.inv(lon, lat, lon2, lat2)
    assert np.max(err) < 1e-3
    assert np.max(np.abs(alt2 - alt)) < 1e-9
    assert np.all(np.abs(lon2) <= 180.0)


@settings(max_examples=40, deadline=None)
@given(origins, st.integers(0, 2**32 - 1))
# Found by hypothesis: pyproj.CRS snapped lon_0 = 9.4e-9 (below 1e-8 degrees) to 0, so every
# point sat 1.047 mm east of where its geodesic distance and azimuth put it.
@example((0.0, 9.4e-9), 113)
@example((-7.5e-9, 0.0), 0)
def test_distances_within_1e4_relative_of_geodesics(origin, seed):
    lat0, lon0 = origin
    rng = np.random.default_rng(seed)
    lat, lon, az, dist = _points_around(lat0, lon0, 300, rng)
    e, n, _ = LocalFrame(lat0, lon0).geodetic_to_enu(lat, lon, 0.0)
    # azimuthal equidistant: distance and bearing from the origin are the geodesic ones
    assert np.max(np.abs(np.hypot(e, n) - dist)) < 1e-3  # 1 mm
    # ... and so is the bearing: the point sits where (distance, azimuth) puts it, to 1 mm
    a = np.radians(az)
    assert np.max(np.hypot(e - dist * np.sin(a), n - dist * np.cos(a))) < 1e-3
    # any pair of points within 100 km of the origin
    i, j = rng.integers(0, len(lat), (2, 400))
    _, _, d_true = GEOD.inv(lon[i], lat[i], lon[j], lat[j])
    d_plane = np.hypot(e[i] - e[j], n[i] - n[j])
    ok = d_true > 1.0
    rel = np.abs(d_plane[ok] - d_true[ok]) / d_true[ok]
    assert rel.max() < 1e-4


@pytest.mark.parametrize("lat0, lon0", [(0.0, 9.4e-9), (-9.9e-9, 0.0), (3e-12, -5e-9), (45.0, 1e-9)])
def test_origin_below_1e8_degrees_is_kept(lat0, lon0):
    # pyproj.CRS would snap these to 0, about 1 mm away: a point 2 m from the origin must sit
    # at its geodesic distance and azimuth to 1e-7 m, and the origin at (0, 0)
    f = LocalFrame(lat0, lon0)
    e, n, _ = f.geodetic_to_enu(lat0, lon0)
    assert abs(e) < 1e-9 and abs(n) < 1e-9
    for az in (30.0, -120.0):
        lon, lat, _ = GEOD.fwd(lon0, lat0, az, 2.0)
        e, n, _ = f.geodetic_to_enu(lat, lon)
        a = math.radians(az)
        assert math.hypot(e - 2.0 * math.sin(a), n - 2.0 * math.cos(a)) < 1e-7


def test_across_the_antimeridian():
    f = LocalFrame(-16.5, 179.98)  # Fiji
    lat = np.array([-16.5, -16.5, -16.4])
    lon = np.array([-179.95, 179.90, 180.0])
    e, n, _ = f.geodetic_to_enu(lat, lon)
    assert e[0] > 7000 and e[1] < -8000 and abs(n[0]) < 5.0  # a parallel curves away from the east axis
    _, _, d = GEOD.inv(lon[0], lat[0], lon[1], lat[1])
    assert abs(math.hypot(e[0] - e[1], n[0] - n[1]) - d) / d < 1e-6
    lat2, lon2, _ = f.enu_to_geodetic(e, n)
    _, _, err = GEOD.inv(lon, lat, lon2, lat2)
    assert err.max() < 1e-3


def test_axes_point_east_and_north():
    f = LocalFrame(60.0, 10.0)
    lon, lat, _ = GEOD.fwd([10.0, 10.0], [60.0, 60.0], [0.0, 90.0], [1000.0, 1000.0])
    e, n, _ = f.geodetic_to_enu(lat, lon)
    assert abs(e[0]) < 1e-6 and abs(n[0] - 1000.0) < 1e-6
    assert abs(e[1] - 1000.0) < 1e-6 and abs(n[1]) < 1e-6


def test_function_forms_match_the_class():
    e, n, u = geodetic2enu(-35.36, 149.17, 600.0, -35.363262, 149.165237, 584.0)
    lat, lon, alt = enu2geodetic(e, n, u, -35.363262, 149.165237, 584.0)
    assert abs(lat - -35.36) < 1e-10 and abs(lon - 149.17) < 1e-10 and abs(alt - 600.0) < 1e-9
    assert float(u) == 16.0


def test_bad_inputs():
    with pytest.raises(InputError, match="lat0_deg"):
        LocalFrame(95.0, 0.0)
    with pytest.raises(InputError, match="lon0_deg"):
        LocalFrame(0.0, float("nan"))
    f = LocalFrame(0.0, 0.0)
    with pytest.raises(InputError, match=r"lat_deg\[1\]"):
        f.geodetic_to_enu([0.0, float("nan")], [0.0, 0.0])
    with pytest.raises(InputError, match="outside"):
        f.geodetic_to_enu([91.0], [0.0])


def _item(cmd, lat, lon, frame=3):
    return MissionItem(seq=0, command=cmd, frame=frame, lat_deg=lat, lon_deg=lon, alt_m=100.0)


def test_frame_origin_rules():
    home = _item(16, -35.363262, 149.165237, frame=0)
    takeoff_here = _item(22, 0.0, 0.0)
    wp = _item(16, -35.37, 149.17)
    assert origin_item(Mission.from_items([home, takeoff_here, wp])) .lat_deg == -35.363262
    # a home of 0/0 is not usable: the first positioned item (not the 0/0 takeoff) is
    unset = _item(16, 0.0, 0.0, frame=0)
    f = frame_for_mission(Mission.from_items([unset, takeoff_here, wp]))
    assert (f.lat0_deg, f.lon0_deg, f.alt0_m) == (-35.37, 149.17, 0.0)
    # PX4-style: no home
    f = frame_for_mission(Mission.from_items([takeoff_here, wp], has_home=False))
    assert (f.lat0_deg, f.lon0_deg) == (-35.37, 149.17)
    with pytest.raises(InputError, match="usable position"):
        frame_for_mission(Mission.from_items([unset, takeoff_here]))
    # report form rebuilds the same frame
    assert LocalFrame.from_dict(f.to_dict()) == f and "+proj=aeqd" in f.to_dict()["projection"]
