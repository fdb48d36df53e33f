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
from uavspline.commands._limits_args import add_limits_arguments, airframe_from_args, limit_overrides
from uavspline.commands.smooth import add_lane_order_argument, add_turns_argument
from uavspline.commands.upload import add_safety_args

HELP = "smooth the vehicle's mission in place: download, backup, smooth, upload, verify"

#: Items the vehicle can hold when the user gives no --max-items (docs/fixed-wing-facts.md).
CAPACITY = {"ardupilot": 700, "px4": 500, "generic": 700}
#: When the vehicle answers NO_SPACE to a budget it was not given (no --max-items), the mission
#: is smoothed again for this share of the items it refused, up to NO_SPACE_RETRIES times; the
#: vehicle holds its original mission (restored and verified) between the attempts.
NO_SPACE_SHRINK = 0.9
NO_SPACE_RETRIES = 3
MIN_ITEMS_BUDGET = 20


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("the whole job on the built-in simulated vehicle", "uavspline process --connect sim"),
    ("on a vehicle sending to UDP port 14550, planned at 30 deg, the result kept too",
     "uavspline process --connect udpin:0.0.0.0:14550 --roll-limit 30 -o smoothed.waypoints"),
    ("over a telemetry radio, changing nothing on the vehicle",
     "uavspline process --connect /dev/ttyUSB0 --baud 57600 --dry-run"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "process", help=HELP,
        description=HELP + ". Exit codes: 0 new mission verified; 20 failed, original restored and "
        "verified; 21 failed, vehicle state unknown (the backup path is printed).")
    add_link_args(p)
    add_limits_arguments(p)
    s = p.add_argument_group("smoothing")
    s.add_argument("--tolerance", type=float, default=1.0, metavar="M",
                   help="largest distance between a written leg and the curve (default 1 m)")
    s.add_argument("--max-items", type=int, default=None, metavar="N",
                   help="item budget (default: the vehicle's capacity, 700 ArduPilot / 500 PX4 / 700 other)")
    s.add_argument("--pin", type=int, action="append", default=[], metavar="SEQ",
                   help="keep this waypoint exactly (repeatable)")
    s.add_argument("--max-deviation", type=float, metavar="M",
                   help="fail (uploading nothing) if, at any corner, the path must leave the legs that "
                        "meet there by more than this")
    s.add_argument("--max-excursion", type=float, metavar="M",
                   help="fail (uploading nothing) if the smoothed mission leaves the drawn legs (the "
                        "nearest of any) by more than this")
    s.add_argument("--strict", action="store_true", help="climb/descent angles beyond the limits are an error")
    add_turns_argument(s)
    add_lane_order_argument(s)
    p.add_argument("-o", "--output", metavar="FILE", help="also save the smoothed mission here")
    p.add_argument("--dry-run", action="store_true",
                   help="download, backup and smooth, but upload nothing")
    add_safety_args(p)
    p.set_defaults(func=run)


def smooth_step(mission, limits, args, max_items, geofence=None):
    """The smoothing stage: one call to :func:`uavspline.smooth_mission`."""
    from uavspline import smooth_mission
    from uavspline.errors import UavsplineError

    try:
        return smooth_mission(mission, limits, tolerance_m=args.tolerance, max_items=max_items,
                              pins=args.pin, max_deviation_m=args.max_deviation, strict=args.strict,
                              lead=getattr(args, "lead", True),
                              turns=getattr(args, "turns", "fidelity"), geofence=geofence,
                              max_excursion_m=getattr(args, "max_excursion", None),
                              lane_order=getattr(args, "lane_order", "as-drawn"))
    except ImportError as exc:  # a partial build without the smoothing core
        raise UavsplineError(f"smoothing is not available in this build: {exc}") from None


def vehicle_fence(link, cfg, log):
    """The vehicle's fence (:func:`uavspline.mavlink.transfer.download_fence`), an empty one when it
    serves none; a vehicle that cannot be asked leaves the path unchecked, said in one line."""
    from uavspline.errors import TransferError
    from uavspline.mission.fence import Geofence
    from uavspline.mavlink.transfer import download_fence

    try:
        fence = download_fence(link, cfg)
    except TransferError as exc:
        log(f"      fence: not read ({exc.message}); the path is not checked against a fence")
        return Geofence(())
    kinds = ", ".join(z.name for z in fence.zones) if fence else "none"
    log(f"      fence on the vehicle: {kinds}")
    return fence


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from uavspline.mission.formats import write_mission
    from uavspline.commands.smooth import summary_lines
    from uavspline.mission.limits import Limits, read_param_file
    from uavspline.errors import InfeasibleError
    from uavspline.mavlink.params import read_params
    from uavspline.mission.precision import mission_to_vehicle_precision
    from uavspline.mavlink.safeupload import (
        check_not_flying_auto,
        default_backup_path,
        raise_for_outcome,
        safe_upload,
        take_backup,
    )

    log = log_for(args)
    overrides = limit_overrides(args)
    file_params = read_param_file(args.params) if args.params else {}
    if args.output:
        out_dir = Path(args.output).resolve().parent
    elif args.connect == "sim":  # the in-process vehicle's mission dies with it: no clutter in cwd
        import tempfile
        out_dir = Path(tempfile.gettempdir())
    else:
        out_dir = Path.cwd()
    backup_path = args.backup or default_backup_path(out_dir)
    with open_link(args) as (link, cfg):
        if not args.dry_run:
            check_not_flying_auto(link, args.force)  # refuse before anything is sent
        log("1/5 params: reading the vehicle's limit parameters")
        params = read_params(link, timeout_s=max(0.5, cfg.reply_timeout_s), retries=2)
        if file_params:
            log(f"      {args.params} overrides the vehicle's values for {len(file_params)} parameters")
        limits = Limits.from_params({**params.values, **file_params}, **overrides).with_airframe(
            airframe_from_args(args))
        for line in limits.describe():
            log("      " + line)
        log("2/5 download + 3/5 backup")
        bar = progress_factory(args)("download", 0)
        try:
            original = take_backup(link, backup_path, cfg, bar.update, log)
        finally:
            bar.close()
        log(f"      {len(original)} items on the vehicle")
        fence = vehicle_fence(link, cfg, log)
        max_items = args.max_items if args.max_items is not None else CAPACITY.get(link.flavour)

        def smoothed_for(budget):
            """Smooth for at most ``budget`` items; what is saved, uploaded and verified is what
            this vehicle will hold (ArduPilot: whole centimetres, one-byte radii), so -o equals
            the held mission item for item."""
            result = smooth_step(original, limits, args, budget, fence)
            out = mission_to_vehicle_precision(result.mission, link.flavour)
            for line in summary_lines(result):
                log("      " + line)
            if args.output:
                write_mission(out, args.output)
                log(f"      saved to {args.output}")
            return out

        def upload(mission):
            return safe_upload(link, mission, None, cfg, verify=not args.no_verify, force=args.force,
                               backup=original, progress_factory=progress_factory(args), log=log)

        log("4/5 smooth")
        smoothed = smoothed_for(max_items)
        if args.dry_run:
            log("dry run: nothing uploaded; the vehicle still holds its original mission")
            return 0
        log("5/5 upload + verify")
        outcome = upload(smoothed)
        tries = 0
        # the capacity was assumed (ArduPilot's depends on the board's storage: this SITL holds
        # 625): a NO_SPACE answer to an assumed budget means smoothing for fewer items
        while (outcome.status == "restored" and outcome.error_code == 4 and args.max_items is None
               and tries < NO_SPACE_RETRIES and len(smoothed) > MIN_ITEMS_BUDGET):
            tries += 1
            budget = max(MIN_ITEMS_BUDGET, int(len(smoothed) * NO_SPACE_SHRINK))
            log(f"      the vehicle has no room for {len(smoothed)} items (NO_SPACE; its original mission "
                f"is back and verified): smoothing again for at most {budget}")
            try:
                fewer = smoothed_for(budget)
            except InfeasibleError as exc:
                # not possible in fewer items: the refusal stands (exit 20, original restored)
                log(f"      cannot smooth for {budget} items: {exc}")
                break
            smoothed = fewer
            outcome = upload(smoothed)
    outcome = type(outcome)(**{**outcome.__dict__, "backup_path": str(backup_path)})
    print_outcome_banner(outcome)
    raise_for_outcome(outcome)
    log(f"done: the vehicle flies the smoothed mission ({len(smoothed)} items, verified); "
        f"original saved in {backup_path}")
    return 0
