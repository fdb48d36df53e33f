"""``uavspline download --connect URL -o FILE``: save the vehicle's mission to a file."""
from __future__ import annotations

import argparse

from uavspline.commands._link import add_link_args, log_for, open_link, progress_factory

HELP = "download the vehicle's mission to a file (.waypoints, .plan)"


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("save the built-in simulated vehicle's mission", "uavspline download --connect sim -o vehicle.waypoints"),
    ("from a vehicle (or SITL) sending to UDP port 14550",
     "uavspline download --connect udpin:0.0.0.0:14550 -o vehicle.plan"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser("download", help=HELP, description=HELP + ". Written atomically.")
    add_link_args(p)
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="mission file to write")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from uavspline.mission.formats import write_mission
    from uavspline.mavlink.safeupload import write_backup
    from uavspline.mavlink.transfer import download_mission

    log = log_for(args)
    with open_link(args) as (link, cfg):
        bar = progress_factory(args)("download", 0)
        try:
            res = download_mission(link, cfg, bar.update)
        finally:
            bar.close()
    if len(res.mission) == 0:
        write_backup(res.mission, args.output)  # a header-only file: the vehicle had no mission
    else:
        write_mission(res.mission, args.output)
    log(f"download: {len(res.mission)} items in {res.seconds:.2f} s -> {args.output}")
    return 0
