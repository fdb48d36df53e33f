"""``uavspline process --connect URL``: download → backup → smooth → upload → verify.

The whole job on a vehicle: read its limit parameters, download its mission and save it as a
backup, smooth it (``uavspline.smooth_mission``), upload the result and verify it by read-back;
on any failure re-upload the backup and verify that. ``--connect sim`` runs the built-in
simulated vehicle in-process, preloaded with a bundled sample mission.
"""
from __future__ import annotations

import argparse

from uavspline.commands._link import (
    add_link_args,
    log_for,
    open_link,
    print_outcome_banner,
    progress_factory,
)
from uavspline.commands.upload import add_safety_args

HELP = "smooth the vehicle's mission in place: download, backup, smooth, upload, verify"

#: CLI option -> Limits field (command-line values override the vehicle's parameters).
LIMIT_OPTIONS = {
    "airspeed": "airspeed_m_s",
    "wind": "wind_m_s",
    "bank_max": "bank_max_deg",
    "min_turn_radius": "min_turn_radius_m",
    "vert_accel": "vert_accel_m_s2",
    "climb_rate": "climb_rate_m_s",
    "sink_rate": "sink_rate_m_s",
}

#: Items the vehicle can hold when the user gives no --max-items (docs/fixed-wing-facts.md).
CAPACITY = {"ardupilot": 700, "px4": 500}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "process", help=HELP,
        description=HELP + ". Exit codes: 0 new mission verified; 20 failed, original restored and "
        "verified; 21 failed, vehicle state unknown (the backup path is printed).")
    add_link_args(p)
    s = p.add_argument_group("smoothing (defaults from the vehicle's parameters)")
    s.add_argument("--airspeed", type=float, metavar="M_S", help="cruise airspeed, m/s")
    s.add_argument("--wind", type=float, metavar="M_S", help="wind to allow for, m/s (default 0)")
    s.add_argument("--bank-max", type=float, metavar="DEG", help="bank limit, degrees")
    s.add_argument("--min-turn-radius", type=float, metavar="M", help="overrides bank and wind")
    s.add_argument("--vert-accel", type=float, metavar="M_S2", help="pull-up/push-over acceleration")
    s.add_argument("--climb-rate", type=float, metavar="M_S", help="max climb rate, m/s")
    s.add_argument("--sink-rate", type=float, metavar="M_S", help="max sink rate, m/s")
    s.add_argument("--tolerance", type=float, default=None, metavar="M",
                   help="max distance between the smoothed path and the dense waypoints")
    s.add_argument("--max-items", type=int, default=None, metavar="N",
                   help="item budget (default: the vehicle's capacity, 700 ArduPilot / 500 PX4)")
    p.add_argument("-o", "--output", metavar="FILE", help="also save the smoothed mission here")
    p.add_argument("--dry-run", action="store_true",
                   help="download, backup and smooth, but upload nothing")
    add_safety_args(p)
    p.set_defaults(func=run)


def smooth_step(mission, limits, tolerance_m, max_items):
    """The smoothing stage: one call to ``uavspline.smooth_mission``; returns a Mission."""
    from uavspline.errors import UavsplineError

    try:
        from uavspline import smooth_mission
    except ImportError:
        raise UavsplineError("this uavspline build has no smoothing stage (uavspline.smooth_mission)") from None
    kwargs = {}
    if tolerance_m is not None:
        kwargs["tolerance_m"] = tolerance_m
    if max_items is not None:
        kwargs["max_items"] = max_items
    result = smooth_mission(mission, limits, **kwargs)
    return getattr(result, "mission", result)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from uavspline.formats import write_mission
    from uavspline.limits import Limits
    from uavspline.params import read_params
    from uavspline.safeupload import (
        check_not_flying_auto,
        default_backup_path,
        raise_for_outcome,
        safe_upload,
        take_backup,
    )

    log = log_for(args)
    overrides = {field: getattr(args, opt) for opt, field in LIMIT_OPTIONS.items()}
    out_dir = Path(args.output).resolve().parent if args.output else Path.cwd()
    backup_path = args.backup or default_backup_path(out_dir)
    with open_link(args) as (link, cfg):
        if not args.dry_run:
            check_not_flying_auto(link, args.force)  # refuse before anything is sent
        log("1/5 params: reading the vehicle's limit parameters")
        params = read_params(link, timeout_s=max(0.5, cfg.reply_timeout_s), retries=2)
        limits = Limits.from_params(params.values, **overrides)
        for line in limits.describe():
            log("      " + line)
        log("2/5 download + 3/5 backup")
        bar = progress_factory(args)("download", 0)
        try:
            original = take_backup(link, backup_path, cfg, bar.update, log)
        finally:
            bar.close()
        log(f"      {len(original)} items on the vehicle")
        max_items = args.max_items if args.max_items is not None else CAPACITY.get(link.flavour)
        log("4/5 smooth")
        smoothed = smooth_step(original, limits, args.tolerance, max_items)
        log(f"      {len(original)} -> {len(smoothed)} items")
        if args.output:
            write_mission(smoothed, args.output)
            log(f"      saved to {args.output}")
        if args.dry_run:
            log("dry run: nothing uploaded; the vehicle still holds its original mission")
            return 0
        log("5/5 upload + verify")
        outcome = safe_upload(link, smoothed, None, cfg, verify=not args.no_verify, force=args.force,
                              backup=original, progress_factory=progress_factory(args), log=log)
    outcome = type(outcome)(**{**outcome.__dict__, "backup_path": str(backup_path)})
    print_outcome_banner(outcome)
    raise_for_outcome(outcome)
    log(f"done: the vehicle flies the smoothed mission ({len(smoothed)} items, verified); "
        f"original saved in {backup_path}")
    return 0
