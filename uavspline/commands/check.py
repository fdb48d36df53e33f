"""``uavspline check IN``: what the aircraft cannot fly as drawn, per corner and per leg."""
from __future__ import annotations

import argparse

from uavspline.commands._limits_args import add_limits_arguments, describe_limits, limits_from_args
from uavspline.commands.smooth import fidelity_lines


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("what a 22 m/s aircraft cannot fly as drawn (exit 1 if anything)",
     "uavspline check missions/circuit-sharp.waypoints --airspeed 22"),
    ("with the aircraft's own parameters, findings only",
     "uavspline check survey.plan --params plane.param -q"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check", help="report corners and legs the aircraft cannot fly as drawn (exit 1 if any)",
        description="Check a mission against the vehicle limits without changing it: turns that do not "
                    "fit between their legs at the tightest turn radius, pull-ups/push-overs that do not "
                    "fit at the vertical radius, and climbs/descents steeper than the aircraft can hold. "
                    "Exit status 1 when anything is found.")
    p.add_argument("input", metavar="IN", help="mission file (.waypoints, .txt, .plan)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the findings")
    p.add_argument("--report", metavar="FILE.json",
                   help="write the findings and the fidelity of the smoothed mission as JSON")
    add_limits_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from uavspline.mission.feasibility import check_mission
    from uavspline.mission.formats import read_mission

    mission = read_mission(args.input)
    limits = limits_from_args(args)
    findings = check_mission(mission, limits)
    # what `smooth` with its defaults would make of it, scored against the drawn mission
    fid, why_not = smoothed_fidelity(mission, limits) if (args.report or not args.quiet) else (None, None)
    if args.report:
        from uavspline.commands.logcheck import write_json
        from uavspline.commands.smooth import _finite

        write_json(args.report, _finite({
            "schema": "uavspline.check/1", "input": str(args.input),
            "findings": [{"seq": f.seq, "to_seq": f.to_seq, "kind": f.kind, "value": f.value,
                          "limit": f.limit, "message": f.message} for f in findings],
            "fidelity": None if fid is None else fid.to_dict(), "fidelity_unavailable": why_not}))
    if not args.quiet:
        for line in describe_limits(limits, args):
            print(line)
    for f in findings:
        print(f.message)
    if not args.quiet:
        corners = sum(1 for f in findings if f.to_seq is None)
        print(f"{args.input}: {corners} corner(s) and {len(findings) - corners} leg(s) cannot be flown as drawn"
              if findings else f"{args.input}: every corner and leg can be flown as drawn")
        if why_not:
            print(f"fidelity: not available, {why_not}")
        for line in fidelity_lines(fid, prefix="fidelity after `smooth` (defaults)"):
            print(line)
    return 1 if findings else 0


def smoothed_fidelity(mission, limits):
    """(FidelityReport or None, reason or None) of ``mission`` smoothed with ``smooth``'s defaults."""
    from uavspline.errors import InfeasibleError
    from uavspline.mission.pipeline import smooth_mission

    try:
        return smooth_mission(mission, limits).fidelity, None
    except InfeasibleError as exc:
        return None, f"smoothing with the defaults fails: {exc}"
