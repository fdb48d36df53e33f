"""``uavspline convert IN OUT``: rewrite a mission in another format (by extension)."""
from __future__ import annotations

import argparse

HELP = "convert a mission between .waypoints/.txt and .plan, or export it to .kml/.geojson"


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("a QGroundControl plan to Mission Planner's format", "uavspline convert survey.plan survey.waypoints"),
    ("a .waypoints file QGroundControl accepts (no comment lines)",
     "uavspline convert survey.waypoints for-qgc.waypoints --no-comments"),
    ("for viewing", "uavspline convert missions/climb-steps.waypoints climb-steps.geojson"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "convert", help=HELP,
        description=HELP + ". The input is validated; the output is written through a temporary "
        "file, so a failure leaves OUT as it was.")
    p.add_argument("input", metavar="IN", help="mission file (.waypoints, .txt, .plan)")
    p.add_argument("output", metavar="OUT", help="output file (.waypoints, .txt, .plan, .kml, .geojson)")
    p.add_argument("--no-comments", action="store_true",
                   help="leave out '#' comment lines in .waypoints output (QGroundControl refuses them)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from uavspline.mission.formats import read_mission, write_mission
    from uavspline.mission.formats.wpl import write_wpl

    mission = read_mission(args.input)
    if args.no_comments and Path(args.output).suffix.lower() in (".waypoints", ".txt"):
        write_wpl(mission, args.output, comments=False)
    else:
        write_mission(mission, args.output)
    if not args.quiet:
        home = "with home at seq 0" if mission.has_home else "without home (PX4-style)"
        print(f"{args.input} -> {args.output}: {len(mission)} items, {home}")
    return 0
