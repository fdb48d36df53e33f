"""Grouped turns: the pose search (turnplan._search_group) against the old construction, on runs
of legs shorter than the turn, where most corners are grouped.

Run from the repo root: ``python benchmarks/bench_groups.py``. Random runs of n legs 20-60 m
long turning up to 120 degrees (R = 51 m: 22 m/s at 45 degrees), planned with the search
(default) and without it (``GROUP_SEARCH = False``): wall time and planned length, and their
ratios; then ``smooth_mission`` on zig-zags of n legs 40 m long with 90 degree corners (a whole
mission of short legs), which must stay linear in n.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline import Limits, Mission, MissionItem, smooth_mission  # noqa: E402
from uavspline.geometry import turnplan  # noqa: E402
from uavspline.mission.geo import LocalFrame  # noqa: E402

K = 1.0 / 49.4
HOME = (-35.363262, 149.165237)


def short_legs(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h = np.cumsum(rng.uniform(-np.radians(120), np.radians(120), n))
    L = rng.uniform(20, 60, n)
    return np.vstack([[0, 0], np.column_stack([np.cumsum(L * np.cos(h)), np.cumsum(L * np.sin(h))])])


def zigzag(n: int, leg_m: float = 40.0, turn_deg: float = 90.0) -> Mission:
    h = np.cumsum(np.where(np.arange(n) % 2, 1, -1) * np.radians(turn_deg))
    e, nn = np.cumsum(leg_m * np.cos(h)), np.cumsum(leg_m * np.sin(h))
    lat, lon, _ = LocalFrame(*HOME).enu_to_geodetic(e, nn, 0.0)
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=HOME[0], lon_deg=HOME[1], alt_m=584.0)]
    items += [MissionItem(seq=0, command=16, lat_deg=float(a), lon_deg=float(b), alt_m=100.0) for a, b in zip(lat, lon)]
    return Mission.from_items(items)


def main() -> None:
    print("| legs | search s | construction s | time ratio | search length m | construction length m | length ratio |")
    print("|---|---|---|---|---|---|---|")
    for n in (25, 100, 300):
        P = short_legs(n)
        out = {}
        for gs in (True, False):
            turnplan.GROUP_SEARCH = gs
            t = time.perf_counter()
            p = turnplan.plan_run(P, K)
            out[gs] = (time.perf_counter() - t, p.length_m)
        turnplan.GROUP_SEARCH = True
        (ts, ls), (tc, lc) = out[True], out[False]
        print(f"| {n} | {ts:.3f} | {tc:.3f} | {ts / max(tc, 1e-9):.1f} | {ls:.0f} | {lc:.0f} | {ls / lc:.2f} |")
    print("| zig-zag legs | smooth_mission s | items |")
    print("|---|---|---|")
    times = {}
    for n in (100, 300, 1000):
        m = zigzag(n)
        t = time.perf_counter()
        res = smooth_mission(m, Limits(airspeed_m_s=22.0), tolerance_m=1.0, max_items=0)
        times[n] = time.perf_counter() - t
        print(f"| {n} | {times[n]:.2f} | {len(res.mission)} |")
    print(f"scaling 100 -> 1000 legs: {times[1000] / times[100]:.1f}x (10 = linear)")


if __name__ == "__main__":
    main()
