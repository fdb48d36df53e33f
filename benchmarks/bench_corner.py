"""Peak curvature of 1e6 random corners: lookup table vs closed form vs dense sampling.

Prints ns per corner and the ratio to one memory-bound elementwise pass (L * r + a) over the
same arrays. The chapter (Table 9.3) reports 0.91 ms per 1000 table queries (910 ns each) and
122 ms per 1000 for solving dk/du = 0 numerically.

    python benchmarks/bench_corner.py [--n 1000000]
"""
import argparse
import time

import numpy as np

from uavspline import peak_curvature
from uavspline.geometry.corner import corner_curvature, table_nbytes


def best_of(f, rep=7):
    t = []
    for _ in range(rep):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    args = ap.parse_args(argv)
    n = args.n
    rng = np.random.default_rng(0)
    L = rng.uniform(1.0, 1000.0, n)
    r = np.exp(rng.uniform(np.log(0.01), np.log(100.0), n))
    a = rng.uniform(np.radians(1.0), np.pi, n)

    t_pass = best_of(lambda: L * r + a)
    t_table = best_of(lambda: peak_curvature(L, r, a, method="table"))
    t_exact = best_of(lambda: peak_curvature(L, r, a, method="exact"))
    # Dense-sampling baseline on a subset (it is slow): the closed-form profile sampled at
    # 2001 points per corner, the way one would find a peak without the analysis.
    m = 2000
    u = np.linspace(0.0, 1.0, 2001)
    t_dense = best_of(lambda: corner_curvature(L[:m, None], r[:m, None], a[:m, None], u[None, :]).max(axis=1), rep=3)
    # scipy-based dense baseline: evaluate a scipy BSpline of the corner at 2001 points
    from scipy.interpolate import BSpline
    from uavspline.geometry.smooth import spline_from_polyline

    def scipy_dense(k=200):
        for i in range(k):
            v = np.array([[-L[i], 0.0], [0.0, 0.0], [r[i] * L[i] * np.cos(np.pi - a[i]), r[i] * L[i] * np.sin(np.pi - a[i])]])
            sp = spline_from_polyline(v)
            d1 = sp(u, 1)
            d2 = sp(u, 2)
            np.max(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3)
    t_scipy = best_of(scipy_dense, rep=3)

    kt = peak_curvature(L, r, a, method="table")
    ke = peak_curvature(L, r, a, method="exact")
    rel = np.abs(kt - ke) / ke
    ns = lambda t, k=n: t / k * 1e9
    print(f"corners: {n:,}   table: {table_nbytes()} bytes   max rel error table vs exact: {rel.max():.2e}")
    print(f"{'method':<34}{'ns/corner':>12}{'x pass':>10}{'x chapter table':>17}")
    rows = [("elementwise pass L*r+a", ns(t_pass)),
            ("table (uavspline)", ns(t_table)),
            ("exact closed form (uavspline)", ns(t_exact)),
            ("dense closed-form sampling, 2001 pts", ns(t_dense, m)),
            ("dense scipy BSpline sampling, 2001 pts", ns(t_scipy, 200))]
    for name, v in rows:
        print(f"{name:<34}{v:12.1f}{v / ns(t_pass):10.1f}{v / 910.0:17.3f}")
    print(f"table / pass = {t_table / t_pass:.1f}x (target <= 40x); "
          f"chapter table / ours = {910.0 / ns(t_table):.1f}x")


if __name__ == "__main__":
    main()
