"""``uavspline upload FILE --connect URL``: backup, upload, verify; restore on any failure."""
from __future__ import annotations

import argparse

from uavspline.commands._link import (
    add_link_args,
    log_for,
    open_link,
    print_outcome_banner,
    progress_factory,
)

HELP = "upload a mission file to the vehicle: backup, upload, verify, restore on failure"


def add_safety_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backup", metavar="FILE", default=None,
                   help="where to save the vehicle's current mission first (default: a timestamped "
                        "vehicle-backup-*.waypoints next to the mission file)")
    p.add_argument("--force", action="store_true",
                   help="upload even while the vehicle flies in AUTO (an ArduPilot upload is not atomic)")
    p.add_argument("--no-verify", action="store_true",
                   help="skip the read-back check after the upload (not recommended)")


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("upload to the built-in simulated vehicle: backup, upload, verify",
     "uavspline upload missions/climb-steps.waypoints --connect sim"),
    ("to ArduPlane SITL's second serial port, backup saved where you say",
     "uavspline upload circuit-dense.waypoints --connect tcp:127.0.0.1:5762 --backup before.waypoints"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "upload", help=HELP,
        description=HELP + ". Exit codes: 0 new mission verified; 20 failed, original restored and "
        "verified; 21 failed, vehicle state unknown (the backup path is printed).")
    p.add_argument("mission", metavar="FILE", help="mission file (.waypoints, .txt, .plan)")
    add_link_args(p)
    add_safety_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from uavspline.mission.formats import read_mission
    from uavspline.mavlink.safeupload import default_backup_path, raise_for_outcome, safe_upload

    mission = read_mission(args.mission)  # bad file: error before touching the link
    backup = args.backup or default_backup_path(Path(args.mission).resolve().parent)
    with open_link(args) as (link, cfg):
        outcome = safe_upload(link, mission, backup, cfg, verify=not args.no_verify, force=args.force,
                              progress_factory=progress_factory(args), log=log_for(args))
    print_outcome_banner(outcome)
    raise_for_outcome(outcome)
    log_for(args)(f"done: {args.mission} ({len(mission)} items) is on the vehicle, verified"
                  + ("" if not args.no_verify else " (ACK only)") + f"; backup {outcome.backup_path}")
    return 0
