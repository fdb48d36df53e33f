"""Fidelity of every sample and real mission after ``smooth_mission`` with default limits.

Run from the repo root: ``python benchmarks/bench_fidelity.py``. Smooths each mission in
``missions/`` and ``../shared/missions-real/`` (skipping an absent directory) for a 22 m/s
aircraft with ArduPlane's other defaults (45° roll limit: turn radius 49.4 m), tolerance 1 m,
700 items, outside turns, and prints the fidelity of the smoothed mission to the drawn one
(definitions: docs/fidelity.md): the excursion from the drawn legs in metres and in turn radii,
the planned over the drawn route length, the worst drawn waypoint's distance from the path,
the mean and worst share of the legs >= 200 m followed along their line, and the time the
fidelity took. Then the same for the 10,000-waypoint random walk of ``bench_pipeline.py``
(fidelity is computed on first use of ``SmoothMissionResult.fidelity``, not inside
``smooth_mission``, so that benchmark's time does not include it).

Issue 12's targets, for comparison: excursion <= 2 turn radii, length <= x1.4, every drawn
waypoint within 15 m, no long leg under 40 %.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from uavspline import InfeasibleError, Limits, read_mission, smooth_mission  # noqa: E402

DIRS = (ROOT / "missions", ROOT / ".." / "shared" / "missions-real")


def row(name: str, result, dt_s: float) -> str:
    f = result.fidelity
    if f is None:
        return f"| {name} | (nothing positioned) |"
    w, g = f.worst_waypoint, f.worst_leg
    wp = f"{w.distance_m:.1f} (seq {w.seq})" if w else "-"
    legs = f"{len(f.legs)} | {100 * f.leg_share_mean:.0f} % | {100 * g.share:.0f} % ({g.from_seq}->{g.to_seq})" \
        if f.legs else "0 | - | -"
    return (f"| {name} | {f.excursion_m:.0f} | {f.excursion_turn_radii:.1f} | x{f.length_ratio:.2f} | {wp} | "
            f"{legs} | {1000 * dt_s:.1f} |")


def main() -> None:
    limits = Limits(airspeed_m_s=22.0)
    print(f"turn radius {limits.turn_radius_m:.1f} m (22 m/s, {limits.bank_max_deg:g} deg roll limit)")
    print("| mission | excursion m | turn radii | length | worst waypoint m | long legs | mean share "
          "| worst leg | fidelity ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for d in DIRS:
        if not d.is_dir():
            print(f"| ({d} absent: skipped) |")
            continue
        for path in sorted(d.glob("*.waypoints")) + sorted(d.glob("*.plan")):
            mission = read_mission(str(path))
            try:
                result = smooth_mission(mission, limits)
            except InfeasibleError as exc:
                print(f"| {path.name} | smoothing fails: {exc} |")
                continue
            t = time.perf_counter()
            result.fidelity  # computed on first use
            row_text = row(path.name, result, time.perf_counter() - t)
            print(row_text)

    from bench_pipeline import mission as random_walk

    m = random_walk(10_000)
    t = time.perf_counter()
    result = smooth_mission(m, limits, tolerance_m=1.0, max_items=0)
    t_smooth = time.perf_counter() - t
    t = time.perf_counter()
    result.fidelity
    t_fid = time.perf_counter() - t
    print(row(f"random walk, 10,000 waypoints ({len(result.mission)} items out)", result, t_fid))
    print(f"10,000 waypoints: smooth_mission {t_smooth:.2f} s, then fidelity {t_fid:.2f} s")


if __name__ == "__main__":
    main()
