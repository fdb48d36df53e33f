"""``uavspline logcheck FLIGHT.tlog``: score a flight log; exit 1 when a threshold is exceeded."""
from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

from uavspline.errors import InputError

HELP = "score a flight log (.tlog / .bin) against its mission; exit 1 over a threshold"


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("score a recorded ArduPlane SITL flight", "uavspline logcheck sitl_logs/flaps-original.tlog"),
    ("gate a regression run: exit 1 over either threshold; JSON scores and a plot",
     "uavspline logcheck flight.tlog --max-distance 20 --max-roll-saturation 0.1 "
     "--report flight.json --plot flight.png"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "logcheck", help=HELP, description=HELP + ". Scores: horizontal distance from the "
        "flown track to the path the vehicle was given (p50/p95/max), altitude error, share of "
        "time at >= 95%% of the roll limit, per-corner overshoot. See README 'Flight scoring'.")
    p.add_argument("log", metavar="FLIGHT.tlog", help="telemetry log (.tlog or DataFlash .bin)")
    p.add_argument("--plan", metavar="FILE",
                   help="mission the vehicle was given (.waypoints/.plan); default: the mission "
                        "uploaded in the log")
    p.add_argument("--original", metavar="FILE",
                   help="the unsmoothed mission, drawn as 'original legs' in the plot")
    p.add_argument("--max-distance", type=float, metavar="M",
                   help="fail (exit 1) when the p95 distance to the path exceeds M metres")
    p.add_argument("--max-roll-saturation", type=float, metavar="F",
                   help="fail (exit 1) when the share of time at >= 95%% of the roll limit "
                        "exceeds F (0..1)")
    p.add_argument("--roll-limit", type=float, metavar="DEG",
                   help="roll limit when the log carries none (default 45) [ArduPlane ROLL_LIMIT_DEG, "
                        "before 4.5 LIM_ROLL_CD/100, read from the log's parameters]")
    p.add_argument("--as-drawn", dest="as_drawn", action="store_true",
                   help="score against the seq-order legs through the items as written: no DO_JUMP "
                        "legs, takeoffs at their own lat/lon (the definition of sitl_logs/README.md's "
                        "table)")
    p.add_argument("--report", metavar="FILE.json", help="write the scores as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write a plot of the flight")
    p.set_defaults(func=run)


def check_thresholds(score, max_distance=None, max_roll_saturation=None) -> list[str]:
    """The threshold failures, one line each (empty when the flight passes)."""
    fails = []
    if max_distance is not None and score.distance_p95_m > max_distance:
        fails.append(f"distance p95 {score.distance_p95_m:.1f} m > --max-distance "
                     f"{max_distance:g} m")
    if max_roll_saturation is not None and score.roll_saturation > max_roll_saturation:
        fails.append(f"roll saturation {score.roll_saturation:.3f} > --max-roll-saturation "
                     f"{max_roll_saturation:g}")
    return fails


def format_score(score, name: str) -> str:
    """The human-readable score block printed by logcheck and fly."""
    w = score.worst_corner
    lines = [
        f"{name}: {score.samples} track samples, t = {score.t_start_s:.1f}-{score.t_end_s:.1f} s "
        f"(frame centred on {score.origin_lat_deg:.7f}, {score.origin_lon_deg:.7f})",
        f"  distance to path   p50 {score.distance_p50_m:6.1f} m   p95 {score.distance_p95_m:6.1f} m"
        f"   max {score.distance_max_m:6.1f} m",
        f"  altitude error     p50 {score.alt_error_p50_m:6.1f} m   p95 {score.alt_error_p95_m:6.1f} m"
        f"   max {score.alt_error_max_m:6.1f} m   mean {score.alt_error_mean_m:+.1f} m",
        f"  roll saturation    {100 * score.roll_saturation:5.1f} % of the time at >= 95% of "
        f"{score.roll_limit_deg:g} deg (limit from {score.roll_limit_source})",
    ]
    if w is not None:
        lines.append(f"  worst corner       seq {w.seq} (turn {w.turn_deg:.0f} deg): overshoot "
                     f"{w.overshoot_m:.1f} m, cut {w.cut_m:.1f} m")
    return "\n".join(lines)


def write_json(path: str | os.PathLike, data) -> None:
    """Write JSON through a temporary file in the same directory, renamed into place."""
    p = Path(path)
    directory = p.parent if str(p.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise InputError(f"{p}: cannot write report: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=2)
            fh.write("\n")
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def run(args) -> int:
    from uavspline.formats import read_mission
    from uavspline.logs import read_log
    from uavspline.score import score_flight

    log = read_log(args.log)
    if not log.report.clean:
        print(f"warning: {log.report.describe()}", file=sys.stderr)
    plan = read_mission(args.plan) if args.plan else None
    original = read_mission(args.original) if args.original else None
    score = score_flight(log, plan=plan, roll_limit_deg=args.roll_limit, jump_legs=not args.as_drawn,
                         takeoff_at_home=not args.as_drawn)
    print(format_score(score, Path(args.log).name))
    fails = check_thresholds(score, args.max_distance, args.max_roll_saturation)
    if args.report:
        data = {"log": str(args.log), "read": log.report.describe(), **score.to_dict(),
                "thresholds": {"max_distance_m": args.max_distance,
                               "max_roll_saturation": args.max_roll_saturation},
                "failures": fails, "passed": not fails}
        write_json(args.report, data)
    if args.plot:
        from uavspline.logplot import plot_flight

        plot_flight(score, args.plot, title=Path(args.log).name, original=original,
                    max_distance_m=args.max_distance)
    for f in fails:
        print(f"FAIL: {f}")
    if not fails and (args.max_distance is not None or args.max_roll_saturation is not None):
        print("PASS")
    return 1 if fails else 0
