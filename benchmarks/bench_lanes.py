"""Survey lanes and lane orders on the sample and real missions.

Run from the repo root: ``python benchmarks/bench_lanes.py [MISSION ...]``. For every mission in
``missions/`` and ``../shared/missions-real/`` (an absent directory skipped), plus any given on
the command line, and for two planning radii: the coordinated-turn radius of a 22 m/s aircraft
at 45° (49.4 m, the ideal airframe) and the radius the CLI plans with by default (the default
airframe of :mod:`uavspline.flight.airframe`: 107 m), it prints the lane sets :mod:`uavspline.mission.lanes`
recognises (source, lanes, spacing in metres and turn radii), the total length at the turn
radius of each order (as drawn, alternate, shortest; whether shortest is exact) and the time
taken; then, smoothed with ``smooth_mission(..., lane_order=ORDER)``, the share of each lane
followed along its line by the planned path (fidelity.md's measure: min and mean over the
lanes) and the planned over drawn length of the reordered mission.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline import Limits, read_mission, smooth_mission  # noqa: E402
from uavspline.flight.airframe import DEFAULT_AIRFRAME  # noqa: E402
from uavspline.mission.lanes import LANE_ORDERS, order_lanes, recognise_lanes  # noqa: E402

DIRS = (ROOT / "missions", ROOT / ".." / "shared" / "missions-real")
LIMITS = {"ideal": Limits(airspeed_m_s=22.0),
          "default airframe": Limits(airspeed_m_s=22.0).with_airframe(DEFAULT_AIRFRAME)}


def lane_shares(result):
    """(min, mean) share of the reordered mission's lanes followed along their line."""
    radius = result.report["limits"]["turn_radius_m"]
    sets = recognise_lanes(result.original, radius)
    keys = {(result.original.items[ln.first].seq, result.original.items[ln.last].seq)
            for s in sets for ln in s.lanes}
    legs = {(g.from_seq, g.to_seq): g.share for g in result.fidelity.legs}
    got = [legs[k] for k in keys if k in legs]
    return (min(got), sum(got) / len(got)) if got else (None, None)


def main(argv) -> int:
    paths = [p for d in DIRS if d.is_dir() for p in sorted(d.glob("*.waypoints"))] + [Path(a) for a in argv]
    print("| mission | radius | lane sets (source, lanes, spacing) | as drawn | alternate | shortest | "
          "time |")
    print("|---|---|---|---|---|---|---|")
    smooth_rows = []
    for path in paths:
        mission = read_mission(path)
        for name, limits in LIMITS.items():
            radius = limits.turn_radius_m
            t0 = time.perf_counter()
            res = order_lanes(mission, radius, "shortest")
            dt = time.perf_counter() - t0
            if not res.sets:
                print(f"| {path.name} | {radius:.0f} m | none | | | | {1000 * dt:.0f} ms |")
                continue
            for k, (s, lens, exact) in enumerate(zip(res.sets, res.lengths_m, res.exact)):
                desc = (f"{s.source}, {len(s.lanes)} lanes of {sum(l.length_m for l in s.lanes) / len(s.lanes):.0f} m,"
                        f" {s.spacing_m:.0f} m = {s.spacing_m / radius:.2f} R")
                print(f"| {path.name if k == 0 else ''} | {radius:.0f} m | {desc} | {lens['as-drawn']:.0f} m | "
                      f"{lens['alternate']:.0f} m (stride {res.strides[k]}) | {lens['shortest']:.0f} m "
                      f"({'exact' if exact else 'heuristic'}) | {1000 * dt:.0f} ms |")
            if len(mission) < 400:  # the smoothing of large missions is bench_pipeline's job
                smooth_rows.append((path, name, limits, mission))
    print()
    print("| mission | radius | order | order flown | lanes followed along their line (min / mean) | "
          "planned / drawn length |")
    print("|---|---|---|---|---|---|")
    for path, name, limits, mission in smooth_rows:
        for order in LANE_ORDERS:
            r = smooth_mission(mission, limits, lane_order=order)
            lo, mean = lane_shares(r)
            flown = ", ".join(s["order"] for s in r.report["lane_order"]["sets"] or []) or order
            shares = "-" if lo is None else f"{100 * lo:.0f} % / {100 * mean:.0f} %"
            print(f"| {path.name} | {r.report['limits']['turn_radius_m']:.0f} m | {order} | {flown} | {shares} | "
                  f"x{r.fidelity.length_ratio:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
