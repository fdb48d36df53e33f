"""smooth_polyline: scaling with the number of points, and the chapter's comparison.

1. Seconds for 1e2 .. 1e5 points and the ratio t(1e5)/t(1e4) (linear: about 10).
   Input: a mission-like random polyline, legs uniform 100-500 m, turns uniform +-90 deg,
   turn radius 50 m (k_max = 0.02 1/m); about 40 % of its corners violate the bound.
2. The chapter's comparison (its Tables 9.5/9.6) on our own examples: path length and
   deviation (mean, max) against the polyline, for the unbounded midpoint spline and both
   bounding solutions.

    python benchmarks/bench_smooth.py
"""
import time

import numpy as np

from uavspline import smooth_polyline
from uavspline.geometry.smooth import _deviation, _length, spline_from_polyline
from uavspline.geometry.bound import _corner_k


def mission_like(n, seed=0, turn_deg=90.0):
    rng = np.random.default_rng(seed)
    legs = rng.uniform(100.0, 500.0, n - 1)
    heading = np.cumsum(rng.uniform(-np.radians(turn_deg), np.radians(turn_deg), n - 1))
    d = np.stack([legs * np.cos(heading), legs * np.sin(heading)], axis=1)
    return np.concatenate([[[0.0, 0.0]], np.cumsum(d, axis=0)])


def timing():
    print("smooth_polyline scaling (k_max = 0.02 1/m, best of 3)")
    print(f"{'points':>8}{'seconds':>10}{'us/point':>10}{'violating':>11}{'single':>8}{'double':>8}{'cut':>6}")
    times = {}
    for n in (100, 1000, 10_000, 100_000):
        p = mission_like(n)
        viol = int(np.sum(_corner_k(p) > 0.02))
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            res = smooth_polyline(p, 0.02)
            best = min(best, time.perf_counter() - t0)
        times[n] = best
        print(f"{n:>8}{best:10.3f}{best / n * 1e6:10.1f}{viol:>11}{res.n_single:>8}{res.n_double:>8}{res.n_deleted:>6}")
    print(f"t(1e5)/t(1e4) = {times[100_000] / times[10_000]:.2f} (target <= 12); "
          f"t(1e5) = {times[100_000]:.2f} s (target < 2 s)")


EXAMPLES = {
    # a planner's path with a hairpin, a right angle and a long gentle section (m)
    "example 1 (k_max 0.2)": (np.array([[0, 0], [20, 5], [28, 25], [10, 30], [15, 50], [40, 52],
                                         [60, 40], [75, 45]], dtype=float), 0.2),
    # a survey-like path: 60 m lanes 25 m apart, turn radius 6.7 m
    "example 2 (k_max 0.15)": (np.array([[0, 0], [60, 0], [60, 25], [0, 25], [0, 50], [60, 50],
                                          [60, 75], [0, 75]], dtype=float), 0.15),
    # a random mission-like path, radius 50 m
    "example 3 (k_max 0.02)": (mission_like(12, seed=4), 0.02),
}


def comparison():
    print("\nthe chapter's comparison on our examples (lengths and deviation from the polyline, m)")
    print(f"{'path':<28}{'length':>10}{'dev mean':>10}{'dev max':>10}{'max k':>10}")
    for name, (p, k_max) in EXAMPLES.items():
        print(name)
        poly_len = float(np.sum(np.hypot(*np.diff(p, axis=0).T)))
        print(f"  {'linear path':<26}{poly_len:10.2f}{'-':>10}{'-':>10}{'-':>10}")
        ref = spline_from_polyline(p)
        n_span = 2 * len(p) - 2
        dmax, dmean = _deviation(ref, n_span, np.arange(len(p), dtype=float), p)
        kref = float(_corner_k(p).max())
        print(f"  {'reference B-spline':<26}{_length(ref, n_span):10.2f}{dmean:10.2f}{dmax:10.2f}{kref:10.3f}")
        for method, label in (("single", "solution 1 (single peak)"), ("double", "solution 2 (double peak)"),
                              ("auto", "auto")):
            r = smooth_polyline(p, k_max, method=method)
            print(f"  {label:<26}{r.length_m:10.2f}{r.deviation_mean_m:10.2f}{r.deviation_max_m:10.2f}"
                  f"{r.max_curvature:10.3f}")


if __name__ == "__main__":
    timing()
    comparison()
