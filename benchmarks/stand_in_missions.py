"""Write three missions that stand in for the kinds issue 12 says are flown but not given to us:
a star, a climbing route and a survey with 60 m lanes.

Run from the repo root: ``python benchmarks/stand_in_missions.py OUTDIR``, then fly them with
``python benchmarks/bench_sitl.py OUTDIR/*.waypoints`` (docs/sitl.md has the numbers). Each
mission takes off at CMAC (ArduPilot's SITL home, -35.363262, 149.165237), flies its pattern at
100 m or more and ends in RETURN_TO_LAUNCH:

- ``star.waypoints``: a five-point star, every second vertex of a 450 m circle (856 m legs,
  144 deg corners);
- ``climb.waypoints``: a zig-zag of ~500 m legs climbing 100 -> 250 m (turns of ~100 deg);
- ``survey60.waypoints``: six 500 m lanes 60 m apart, flown up and down (a 107 m turn radius
  is nearly twice the spacing).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

HOME = (-35.363262, 149.165237, 584.0)


def _lat_lon(east_m: float, north_m: float) -> tuple[float, float]:
    # a flat-earth offset is plenty for missions a few kilometres across (the planner projects
    # them with pyproj itself)
    lat0, lon0, _ = HOME
    return lat0 + north_m / 111320.0, lon0 + east_m / (111320.0 * math.cos(math.radians(lat0)))


def _mission(points_en, alts_m) -> str:
    lat0, lon0, alt0 = HOME
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{lat0:.7f}\t{lon0:.7f}\t{alt0:.1f}\t1",
             "1\t0\t3\t22\t15\t0\t0\t0\t0\t0\t50\t1"]
    for seq, ((e, n), a) in enumerate(zip(points_en, alts_m), start=2):
        la, lo = _lat_lon(e, n)
        lines.append(f"{seq}\t0\t3\t16\t0\t0\t0\t0\t{la:.7f}\t{lo:.7f}\t{a:.1f}\t1")
    lines.append(f"{len(points_en) + 2}\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1")
    return "\n".join(lines) + "\n"


def missions() -> dict[str, str]:
    """File name -> QGC WPL 110 text."""
    r = 450.0
    star = [(r * math.sin(math.radians(144.0 * k)), 300.0 + r * math.cos(math.radians(144.0 * k))) for k in range(6)]
    climb = [(0.0, 400.0), (500.0, 600.0), (100.0, 1000.0), (600.0, 1300.0), (200.0, 1700.0)]
    survey = []
    for i in range(6):
        e = -150.0 + 60.0 * i
        a, b = (200.0, 700.0) if i % 2 == 0 else (700.0, 200.0)
        survey += [(e, a), (e, b)]
    return {"star.waypoints": _mission(star, [100.0] * len(star)),
            "climb.waypoints": _mission(climb, [100.0, 140.0, 180.0, 220.0, 250.0]),
            "survey60.waypoints": _mission(survey, [100.0] * len(survey))}


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python benchmarks/stand_in_missions.py OUTDIR", file=sys.stderr)
        return 2
    out = Path(args[0])
    out.mkdir(parents=True, exist_ok=True)
    for name, text in missions().items():
        (out / name).write_text(text)
        print(out / name)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
