"""Every sample and real mission flown in real ArduPlane SITL, as drawn and after ``process``.

Run from the repo root: ``python benchmarks/bench_sitl.py [--speedup N] [--time-limit S]
[--binary PATH] [--json OUT] [MISSION ...]``. For each mission of ``missions/`` and
``../shared/missions-real/`` (an absent directory is skipped; the binary defaults to
``../shared/sitl/arduplane``) it runs ``uavspline.flight.sitlflights.fly_and_score``: two SITL instances
booted at the mission's home (``plane.parm`` defaults, ROLL_LIMIT_DEG 45, RTL_AUTOLAND 1, no
wind), one flying the mission as drawn, the other flying it after the product's main job,
``uavspline process --connect`` on its SERIAL1 with the vehicle's own limits, in parallel. Each
flight ends at the end of its mission (disarmed after the landing, or RTL after "Mission
complete") or after ``--time-limit`` seconds of flight time (missions that loop forever).

One row per flight, scored from its .tlog (definitions: docs/fidelity.md): tracking distance to
the mission the vehicle held (p50 / p95 / max, the scoring window of ``logcheck``), the largest
|roll| and the share of time at >= 95 % of the roll limit in that window, the flown track's
worst distance to a drawn waypoint, the mean and worst share of the drawn legs >= 200 m flown
along their line, the planned route's length over the drawn one and its excursion from the drawn
legs. A mission with terrain-relative items is not flown (row "not flown"): this SITL has no
terrain data and ArduPlane will not arm for it. Issue 12's targets, for comparison: p95 <= 3 m, roll <= 40.5 deg, every waypoint within
15 m, no long leg under 40 %, length <= x1.4, excursion <= 174 m.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline.mission.formats import read_mission  # noqa: E402
from uavspline.cli import build_parser  # noqa: E402
from uavspline.flight.sitlflights import FlightOptions, fly_and_score, tlog_paths  # noqa: E402

DIRS = (ROOT / "missions", ROOT.parent / "shared" / "missions-real")
BINARY = ROOT.parent / "shared" / "sitl" / "arduplane"

HEADER = ("| mission | flown | items | flight s, end | p50 / p95 / max m | roll max deg | at limit % "
          "| worst waypoint m | legs mean / worst % | length | excursion m | wall s |")


def row(name: str, card) -> str:
    t, tf, pf, rec = card.tracking, card.track_fidelity, card.plan_fidelity, card.flight.record
    w = tf.worst_waypoint
    wp = f"{w.distance_m:.1f} (seq {w.seq})" if w else "-"
    legs = f"{100 * tf.leg_share_mean:.0f} / {100 * tf.worst_leg.share:.0f}" if tf.legs else "-"
    return (f"| {name} | {card.label} | {len(card.flight.held)} | {rec.flight_time_s:.0f}, {rec.end} | "
            f"{t.distance_p50_m:.1f} / {t.distance_p95_m:.1f} / {t.distance_max_m:.1f} | "
            f"{card.roll_max_deg:.1f} | {100 * t.roll_saturation:.1f} | {wp} | {legs} | "
            f"x{pf.length_ratio:.2f} | {pf.excursion_m:.0f} | {card.flight.wall_s:.0f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("missions", nargs="*", help="mission files (default: every mission of the two folders)")
    ap.add_argument("--binary", default=str(BINARY))
    ap.add_argument("--speedup", type=float, default=30.0)
    ap.add_argument("--time-limit", type=float, default=900.0, metavar="S",
                    help="flight time in AUTO after which a flight is stopped (default 900 s)")
    ap.add_argument("--json", metavar="OUT", help="also write every flight's scores here")
    ap.add_argument("--keep", metavar="DIR", help="keep the tlogs and smoothed missions in DIR")
    args = ap.parse_args(argv)
    if not Path(args.binary).is_file():
        print(f"ArduPlane SITL not found at {args.binary}: nothing to fly", file=sys.stderr)
        return 2
    files = [Path(p) for p in args.missions] or [p for d in DIRS if d.is_dir() for p in sorted(d.glob("*.waypoints"))]
    options = FlightOptions(binary=args.binary, speedup=args.speedup, time_limit_s=args.time_limit, quiet=True,
                            cli_parser=build_parser())
    print(f"ArduPlane SITL {args.binary}, speedup {args.speedup:g}, time limit {args.time_limit:g} s of "
          f"flight, ROLL_LIMIT_DEG 45, no wind; drawn and smoothed flights in parallel")
    print(HEADER)
    print("|" + "---|" * (HEADER.count("|") - 1))
    out = []
    t0 = time.monotonic()
    for path in files:
        mission = read_mission(path)
        with tempfile.TemporaryDirectory(prefix="bench-sitl-") as tmp:
            where = Path(args.keep) if args.keep else Path(tmp)
            where.mkdir(parents=True, exist_ok=True)
            tlogs = tlog_paths(where / f"{path.stem}.tlog", tmp, ["drawn", "smoothed"])
            try:
                with contextlib.redirect_stdout(io.StringIO()):  # process's own step messages
                    cards = fly_and_score(mission, options, ["drawn", "smoothed"], tlogs)
            except Exception as exc:  # one mission's failure is a row, not the end of the table
                print(f"| {path.name} | not flown: {type(exc).__name__}: {exc} |", flush=True)
                continue
        for c in cards:
            print(row(path.name, c), flush=True)
            out.append({"mission": str(path), **c.to_dict()})
    print(f"total wall time {time.monotonic() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
