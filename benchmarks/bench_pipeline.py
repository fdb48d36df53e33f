"""End-to-end ``smooth_mission`` for 100, 1,000 and 10,000 waypoints: time per stage and scaling.

Run from the repo root: ``python benchmarks/bench_pipeline.py``. The missions are a random
walk of plain waypoints (legs 250-600 m, turns up to ±100°, altitude steps of up to ±15 m),
one run each, flown at 22 m/s and 45° bank (turn radius 49 m), tolerance 1 m, no item budget
(``max_items=0``; 10,000 corners do not fit 700 items at any tolerance). Prints the best of a
few repeats per size, the time of every stage, the dense waypoint count next to its lower bound,
and the 10x-size ratios (10 = time grows linearly with the waypoint count), then the 10,000
waypoints again with ``turns="inside"`` (the segment method inside the hull: no turn planning). Target: 10,000 waypoints in
under 1 s in-process.

Measured on the shared 2-core machine under a load of 2-3 from other sessions (best of 3 runs,
alternating with the code before the second speed-up, commit 79bf7c2; README "Benchmark"
has the per-stage table): 100 waypoints 125 -> 101 ms, 1,000 220 -> 154 ms, 10,000
2.59 -> 1.04 s (outside turns; ``--turns inside`` 0.95 -> 0.80 s), scaling per 10x the
waypoints x1.5 and x6.8 (was x1.8 and x11.8). Stage times are wall times; several stages of
a long run use a second thread.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavspline import Limits, LocalFrame, Mission, MissionItem, smooth_mission  # noqa: E402

HOME = (-35.363262, 149.165237)


def mission(n: int, seed: int = 0) -> Mission:
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.uniform(-np.radians(100), np.radians(100), n))
    leg = rng.uniform(250.0, 600.0, n)
    e = np.cumsum(leg * np.cos(heading))
    nn = np.cumsum(leg * np.sin(heading))
    alt = 100.0 + np.cumsum(rng.choice([-15.0, 0.0, 0.0, 15.0], n))
    alt = np.clip(alt, 40.0, 400.0)
    lat, lon, _ = LocalFrame(*HOME).enu_to_geodetic(e, nn, 0.0)
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=HOME[0], lon_deg=HOME[1], alt_m=584.0)]
    items += [MissionItem(seq=0, command=16, lat_deg=float(a), lon_deg=float(b), alt_m=float(c))
              for a, b, c in zip(lat, lon, alt)]
    return Mission.from_items(items)


def run(n: int, repeat: int, **kwargs):
    m = mission(n)
    limits = Limits(airspeed_m_s=22.0)
    best, best_res = float("inf"), None
    for _ in range(repeat):
        # a new items tuple each time: mission.item_column caches the columns of the last tuple
        # it read, and a real run reads a mission once
        fresh = Mission.from_items(list(m.items))
        t = time.perf_counter()
        res = smooth_mission(fresh, limits, tolerance_m=1.0, max_items=0, **kwargs)
        dt = time.perf_counter() - t
        if dt < best:
            best, best_res = dt, res
    return best, best_res


def main() -> None:
    sizes = (100, 1_000, 10_000)
    totals = {}
    for n in sizes:
        t, res = run(n, repeat=5 if n < 10_000 else 3)
        totals[n] = t
        rep = res.report
        print(f"{n:>6} waypoints: {t * 1000:8.1f} ms total  ->  {rep['items_out']} items, "
              f"{rep['dense_item_count']} dense waypoints, lower bound {rep['lower_bound_3d']:.0f} "
              f"({rep['dense_item_count'] / max(rep['lower_bound_3d'], 1e-9):.2f}x), "
              f"max curvature {max(r['horizontal']['max_curvature_1_m'] for r in rep['runs']):.5f} "
              f"<= {rep['limits']['k_h_1_m']:.5f} 1/m")
        for stage, s in res.timings_s.items():
            print(f"         {stage:<36} {s * 1000:8.1f} ms  {100 * s / t:5.1f} %")
    print("scaling (time ratio for 10x the waypoints; 10 = linear):")
    for a, b in zip(sizes[:-1], sizes[1:]):
        print(f"  {a:>6} -> {b:<6} {totals[b] / totals[a]:6.2f}x")
    verdict = "PASS" if totals[10_000] < 1.0 else "MISS"
    print(f"10,000 waypoints: {totals[10_000]:.3f} s  ({verdict}: target < 1 s)")
    # the same without outside turns (planning them smooths every candidate group on its own)
    t_in, res_in = run(10_000, repeat=3, turns="inside")
    rep = res_in.report
    print(f"10,000 waypoints, --turns inside: {t_in:.3f} s  ({'PASS' if t_in < 1.0 else 'MISS'}: "
          f"target < 1 s; {rep['dense_item_count']} dense waypoints, "
          f"{rep['dense_item_count'] / max(rep['lower_bound_3d'], 1e-9):.2f}x the lower bound; "
          f"the default (fidelity) turns cost {totals[10_000] / t_in:.2f}x)")


if __name__ == "__main__":
    main()
