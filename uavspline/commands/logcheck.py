"""``uavspline logcheck FLIGHT.tlog``: score a flight log; exit 1 when a threshold is exceeded.

Every AUTO segment is scored against the mission the vehicle held while flying it
(:func:`uavspline.flight.score.score_log`); exit 23 (one line) when the log holds nothing to score.
"""
from __future__ import annotations

import json
import os
import sys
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
        "logcheck", help=HELP, description=HELP + ". Each AUTO segment of the flight is scored "
        "against the mission the vehicle held while flying it (the last mission accepted by or "
        "read back from the vehicle before it): horizontal distance from the flown track to "
        "that mission's legs (p50/p95/max), altitude error, share of time at >= 95%% of the roll "
        "limit, per-corner overshoot. Exit 23 when the log holds no flight in AUTO or no usable "
        "mission. See docs/flight.md 'Log scoring'.")
    p.add_argument("log", metavar="FLIGHT.tlog", help="telemetry log (.tlog or DataFlash .bin)")
    p.add_argument("--plan", metavar="FILE",
                   help="score every AUTO segment against this mission (.waypoints/.plan) "
                        "instead of the one the vehicle held per the log")
    p.add_argument("--original", metavar="FILE",
                   help="the mission as drawn (unsmoothed): each segment's fidelity to it "
                        "(closest approach to each drawn waypoint, share of each leg >= 200 m "
                        "flown along its line, excursion) and its legs in the plot; default the "
                        "first mission in the log")
    p.add_argument("--max-distance", type=float, metavar="M",
                   help="fail (exit 1) when the p95 distance to the path exceeds M metres in "
                        "any scored segment")
    p.add_argument("--max-roll-saturation", type=float, metavar="F",
                   help="fail (exit 1) when the share of time at >= 95%% of the roll limit "
                        "exceeds F (0..1) in any scored segment")
    p.add_argument("--roll-limit", type=float, metavar="DEG",
                   help="roll limit when the log carries none (default 45) [ArduPlane ROLL_LIMIT_DEG, "
                        "before 4.5 LIM_ROLL_CD/100, read from the log's parameters]")
    p.add_argument("--auto-mode", type=int, metavar="N", default=None,
                   help="the autopilot's AUTO mode number in HEARTBEAT.custom_mode "
                        "(default 10, ArduPlane)")
    p.add_argument("--report", metavar="FILE.json", help="write the scores as JSON")
    p.add_argument("--plot", metavar="FILE.png",
                   help="write a plot of the flight (the scored segment with the most samples)")
    p.set_defaults(func=run)


def check_thresholds(score, max_distance=None, max_roll_saturation=None) -> list[str]:
    """The threshold failures of one score, one line each (empty when it passes)."""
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
    """Write JSON atomically (:func:`uavspline.mission.formats._io.atomic_write_text`); a path
    that cannot be written is one InputError line."""
    from uavspline.errors import MissionFormatError
    from uavspline.mission.formats._io import atomic_write_text

    try:
        atomic_write_text(path, json.dumps(data, indent=2) + "\n")
    except MissionFormatError as exc:
        raise InputError(f"{path}: cannot write report: {exc.message}") from None


def format_segment(seg_score) -> str:
    """The block logcheck prints for one AUTO segment: the held mission, the samples scored,
    the scores (or why the segment was not scored)."""
    seg, score = seg_score.segment, seg_score.score
    where = (f"AUTO segment {seg.index}, t = {seg.t_start_s:.1f}-{seg.t_end_s:.1f} s"
             if seg.from_modes else
             f"whole log (no flight modes in it), t = {seg.t_start_s:.1f}-{seg.t_end_s:.1f} s")
    lines = [f"{where}: {seg_score.segment_samples} track samples"]
    if seg.held is not None:
        lines.append(f"  held mission       {seg.held.describe()}")
    if score is None:
        lines.append(f"  not scored: {seg_score.note}")
    else:
        lines.append(f"  scored             {score.samples} of {seg_score.segment_samples} "
                     f"samples, t = {score.t_start_s:.1f}-{score.t_end_s:.1f} s (frame centred "
                     f"on {score.origin_lat_deg:.7f}, {score.origin_lon_deg:.7f})")
        lines.extend(format_score(score, "").splitlines()[1:])
    lines.extend(format_fidelity(seg_score))
    return "\n".join(lines)


#: Drawn waypoints listed one by one up to this many (the worst ones beyond).
_LIST_WAYPOINTS = 24


def format_fidelity(seg_score) -> list[str]:
    """The fidelity lines of one segment (fidelity.md, against the drawn mission)."""
    f = seg_score.fidelity
    if f is None:
        return [f"  fidelity           not measured: {seg_score.fidelity_note}"] \
            if seg_score.fidelity_note else []
    lines = [f"  fidelity           on all {seg_score.segment_samples} fixes of the segment: "
             f"excursion {f.excursion_m:.0f} m from the drawn legs"]
    w = f.worst_waypoint
    if w is not None:
        shown = sorted(f.waypoints, key=lambda x: x.seq)
        more = ""
        if len(shown) > _LIST_WAYPOINTS:
            shown = sorted(sorted(f.waypoints, key=lambda x: -x.distance_m)[:_LIST_WAYPOINTS],
                           key=lambda x: x.seq)
            more = f" (the worst {_LIST_WAYPOINTS} of {len(f.waypoints)})"
        each = ", ".join(f"{x.seq}: {x.distance_m:.0f}" for x in shown)
        lines.append(f"  drawn waypoints    passed within {w.distance_m:.1f} m at worst (seq "
                     f"{w.seq}); by seq{more}, m: {each}")
    if f.legs:
        g = f.worst_leg
        each = ", ".join(f"{x.from_seq}-{x.to_seq}: {100 * x.share:.0f}" for x in f.legs)
        lines.append(f"  legs >= {f.min_leg_m:.0f} m      flown along their line "
                     f"{100 * f.leg_share_mean:.0f} % on average, worst {100 * g.share:.0f} % "
                     f"({g.from_seq}-{g.to_seq}); by leg, %: {each}")
    else:
        lines.append(f"  legs >= {f.min_leg_m:.0f} m      none in the drawn mission")
    return lines


def run(args) -> int:
    from uavspline.mission.formats import read_mission
    from uavspline.mavlink.logs import read_log
    from uavspline.flight.score import score_log

    log = read_log(args.log)
    if not log.report.clean:
        print(f"warning: {log.report.describe()}", file=sys.stderr)
    plan = read_mission(args.plan) if args.plan else None
    original = read_mission(args.original) if args.original else None
    scores = score_log(log, plan=plan, roll_limit_deg=args.roll_limit, auto_mode=args.auto_mode,
                       plan_name=str(args.plan), original=original,
                       original_name=str(args.original))
    name = Path(args.log).name
    n_auto = sum(1 for s in scores if s.segment.from_modes)
    head = f"{name}: " + (f"{n_auto} AUTO segment(s)" if n_auto else "no flight-mode information")
    if getattr(log, "vehicle_sysid", None) is not None:
        head += f", vehicle system {log.vehicle_sysid}"
    print(head)
    drawn = scores.drawn
    print("drawn mission: " + (drawn.describe() if drawn is not None else
                               "none in the log (give it with --original): no fidelity measures"))
    fails = []
    for s in scores:
        print(format_segment(s))
        if s.score is not None:
            label = f"AUTO segment {s.segment.index}: " if s.segment.from_modes else ""
            fails.extend(label + f for f in check_thresholds(s.score, args.max_distance,
                                                             args.max_roll_saturation))
    if args.report:
        data = {"log": str(args.log), "read": log.report.describe(),
                "vehicle_sysid": getattr(log, "vehicle_sysid", None),
                "roll_limit_deg": scores.roll_limit_deg,
                "roll_limit_source": scores.roll_limit_source,
                "drawn_mission": None if drawn is None else {
                    "items": drawn.count, "source": drawn.source, "describe": drawn.describe()},
                "segments": [s.to_dict() for s in scores],
                "thresholds": {"max_distance_m": args.max_distance,
                               "max_roll_saturation": args.max_roll_saturation},
                "failures": fails, "passed": not fails}
        write_json(args.report, data)
    if args.plot:
        from uavspline.flight.logplot import plot_flight

        best = max((s for s in scores if s.score is not None), key=lambda s: s.score.samples)
        title = name + (f", AUTO segment {best.segment.index}" if best.segment.from_modes else "")
        plot_flight(best.score, args.plot, title=title,
                    original=drawn.mission if drawn is not None else None,
                    max_distance_m=args.max_distance)
    for f in fails:
        print(f"FAIL: {f}")
    if not fails and (args.max_distance is not None or args.max_roll_saturation is not None):
        print("PASS")
    return 1 if fails else 0
