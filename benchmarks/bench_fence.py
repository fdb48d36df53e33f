"""The geofence and --max-excursion checks on top of ``smooth_mission``: their cost per size.

Run from the repo root: ``python benchmarks/bench_fence.py``. The missions of
``bench_pipeline.py`` (a random walk of plain waypoints, 22 m/s, 45° bank, tolerance 1 m, no item
budget) with ``--turns inside`` (so no fence forces a second smoothing), against a fence of one
inclusion circle around everything, one 64-vertex exclusion polygon and three exclusion
circles placed off the route, and with ``max_excursion_m`` large enough to pass. Prints the best
of a few repeats: smoothing alone, with the fence, with the excursion limit.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_formats import best_of as best  # noqa: E402
from bench_pipeline import HOME, mission  # noqa: E402
from uavspline import Limits, LocalFrame, Mission, smooth_mission  # noqa: E402
from uavspline.mission.fence import FenceZone, Geofence  # noqa: E402


def fence_for(m: Mission) -> Geofence:
    f = LocalFrame(*HOME)
    lat = np.array([it.lat_deg for it in m.items])
    lon = np.array([it.lon_deg for it in m.items])
    e, n, _ = f.geodetic_to_enu(lat, lon)
    c = np.array([e.mean(), n.mean()])
    r_all = float(np.max(np.hypot(e - c[0], n - c[1]))) + 2000.0
    zones = [FenceZone("circle", 0, True, *_ll(f, [c]), r_all)]
    far = c + np.array([r_all - 500.0, 0.0])  # inside the big circle, away from the walk
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    poly = far + 200.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    zones.append(FenceZone("polygon", 0, False, *_ll(f, poly)))
    for k in range(3):
        zones.append(FenceZone("circle", k + 1, False, *_ll(f, [far + [0.0, 300.0 * (k + 1)]]), 50.0))
    return Geofence(tuple(zones), "bench")


def _ll(f, pts):
    pts = np.asarray(pts, dtype=float)
    lat, lon, _ = f.enu_to_geodetic(pts[:, 0], pts[:, 1])
    return tuple(map(float, np.atleast_1d(lat))), tuple(map(float, np.atleast_1d(lon)))


def main() -> None:
    limits = Limits(airspeed_m_s=22.0)
    for n, repeat in ((100, 5), (1000, 3), (10000, 2)):
        m = mission(n)
        fence = fence_for(m)
        kw = dict(tolerance_m=1.0, max_items=0, turns="inside")

        def fresh():
            return Mission.from_items(list(m.items))
        t0 = best(lambda: smooth_mission(fresh(), limits, geofence=Geofence(()), **kw), repeat)
        t1 = best(lambda: smooth_mission(fresh(), limits, geofence=fence, **kw), repeat)
        t2 = best(lambda: smooth_mission(fresh(), limits, geofence=Geofence(()), max_excursion_m=1e6, **kw), repeat)
        print(f"{n:6d} waypoints: smooth {t0 * 1e3:8.1f} ms   + fence ({len(fence)} zones) "
              f"{(t1 - t0) * 1e3:7.1f} ms   + max-excursion {(t2 - t0) * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
