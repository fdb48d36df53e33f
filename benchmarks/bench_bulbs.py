"""What bulbs cost the turn planner: ``turnplan.plan_run`` on runs of sharp corners, bulbs on
(``BULB_EXCURSION_TURN_RADII`` 1.5, the default) against off (None: the loops beyond the
waypoints), at the SITL airframe's 107 m planning radius.

Run from the repo root: ``python benchmarks/bench_bulbs.py``. Three runs of 40 corners with
900 m legs: a zig-zag whose corners all turn 160 degrees (one bulb search, the rest from the
cache), corners of random turns of 145-179 degrees (every search its own), and the random walk
of ``bench_pipeline`` (turns up to 100 degrees: no corner sharp enough to be checked). Prints
the best of 3 (each bulbs-on run with a cold cache) and the ratio on / off.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavspline.geometry import turnplan  # noqa: E402

R_M = 107.0
LEG_M = 900.0


def run(turns_deg) -> np.ndarray:
    h = 0.0
    pts = [np.zeros(2)]
    for t in [0.0, *turns_deg]:
        h += math.radians(t)
        pts.append(pts[-1] + LEG_M * np.array([math.cos(h), math.sin(h)]))
    return np.array(pts)


def best_of(P, bulbs: bool, repeats: int = 3) -> float:
    best = math.inf
    saved = turnplan.BULB_EXCURSION_TURN_RADII
    try:
        turnplan.BULB_EXCURSION_TURN_RADII = 1.5 if bulbs else None
        for _ in range(repeats):
            turnplan._bulb_local.cache_clear()
            t0 = time.perf_counter()
            turnplan.plan_run(P, 1.0 / R_M, radius_m=R_M)
            best = min(best, time.perf_counter() - t0)
    finally:
        turnplan.BULB_EXCURSION_TURN_RADII = saved
    return best


def main() -> int:
    rng = np.random.default_rng(0)
    cases = {
        "zig-zag, 40 corners of 160 deg": [160.0 * (-1) ** k for k in range(40)],
        "40 corners of 145-179 deg": list(rng.uniform(145.0, 179.0, 40) * rng.choice([-1.0, 1.0], 40)),
        "random walk, turns up to 100 deg": list(rng.uniform(-100.0, 100.0, 40)),
    }
    print(f"turnplan.plan_run at R = {R_M:g} m, legs {LEG_M:g} m, best of 3")
    for name, turns in cases.items():
        P = run(turns)
        on, off = best_of(P, True), best_of(P, False)
        print(f"  {name:36s} bulbs on {on * 1e3:8.1f} ms   off {off * 1e3:7.1f} ms   ratio {on / off:6.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
