"""Read/write speed of the mission formats for 100, 1,000 and 10,000 waypoints.

Run from the repo root: ``python benchmarks/bench_formats.py``. Prints seconds per operation
and the 10x-size ratios (1 means time grows linearly with the item count)."""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavspline import Mission, MissionItem, read_mission, write_mission  # noqa: E402


def mission(n: int, seed: int = 0) -> Mission:
    rng = np.random.default_rng(seed)
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0)]
    lat = -35.36 + rng.uniform(0, 0.01, n)
    lon = 149.16 + rng.uniform(0, 0.01, n)
    alt = 100 + rng.uniform(0, 50, n)
    items += [MissionItem(seq=0, command=16, lat_deg=float(a), lon_deg=float(b), alt_m=float(c))
              for a, b, c in zip(lat, lon, alt)]
    return Mission.from_items(items)


def best_of(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    sizes = (100, 1_000, 10_000)
    with tempfile.TemporaryDirectory() as d:
        for ext in (".waypoints", ".plan", ".kml", ".geojson"):
            times_w, times_r = [], []
            for n in sizes:
                m = mission(n)
                p = Path(d) / f"m{n}{ext}"
                times_w.append(best_of(lambda: write_mission(m, p)))
                if ext in (".waypoints", ".plan"):
                    times_r.append(best_of(lambda: read_mission(p)))
            line = f"{ext:<11} write " + "  ".join(f"{n:>6}: {t * 1e3:8.1f} ms" for n, t in zip(sizes, times_w))
            line += f"   ratio x10: {times_w[2] / times_w[1]:.1f}"
            print(line)
            if times_r:
                line = f"{'':<11} read  " + "  ".join(f"{n:>6}: {t * 1e3:8.1f} ms" for n, t in zip(sizes, times_r))
                line += f"   ratio x10: {times_r[2] / times_r[1]:.1f}"
                print(line)


if __name__ == "__main__":
    main()
