"""``uavspline limits [LOG.tlog ...] -o AIRFRAME.json``: learn how the airframe really turns.

Its own command rather than a ``logcheck`` option: logcheck scores one flight against the
mission it flew; this fits one airframe on any number of flights and needs no mission.
"""
from __future__ import annotations

import argparse

from uavspline.commands._limits_args import param_help

#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("fit the airframe on its own flights; smooth and process read the file",
     "uavspline limits sitl_logs/flaps-original.tlog sitl_logs/CMAC-grid-original.tlog -o airframe.json"),
    ("the default airframe (no log) and the radius it plans at 22 m/s and a 45 deg limit",
     "uavspline limits --airspeed 22 --roll-limit 45"),
)

HELP = "fit the airframe's real turn rate on its flight logs (the file smooth/process read with --airframe)"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "limits", help=HELP, description=HELP + ". Radius flown against roll and speed in the steady "
        "turns of .tlog logs (GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD). Without a log: the default "
        "airframe every plan uses when no --airframe is given, and where it comes from.")
    p.add_argument("logs", nargs="*", metavar="LOG.tlog", help="telemetry logs of this airframe flying turns")
    p.add_argument("-o", "--output", metavar="FILE",
                   help="write the fitted airframe here (JSON; smooth/process/check --airframe FILE)")
    p.add_argument("--airspeed", type=float, metavar="M/S",
                   help=param_help("--airspeed", "cruise airspeed: the one flown in the logs (default: the "
                                                 "log's parameter, else VFR_HUD), and the one the planning "
                                                 "radius is printed for (default 22)"))
    p.add_argument("--plan-bank-fraction", type=float, metavar="F", default=None,
                   help="bank to plan at, as a fraction of the roll limit (default 0.8: flown roll stays "
                        "<= 0.9 x ROLL_LIMIT_DEG)")
    p.add_argument("--roll-limit", type=float, metavar="DEG", default=45.0,
                   help=param_help("--roll-limit", "roll limit to print the planning radius for (default 45)"))
    # the first spelling of the printed radius's airspeed (until 0.2): --airspeed, as everywhere
    p.add_argument("--cruise", type=float, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from uavspline.flight.airframe import DEFAULT_AIRFRAME, PLAN_BANK_FRACTION, fit_airframe, write_airframe
    from uavspline.errors import InputError

    frac = PLAN_BANK_FRACTION if args.plan_bank_fraction is None else args.plan_bank_fraction
    if args.logs:
        air = fit_airframe(args.logs, airspeed_m_s=args.airspeed, plan_bank_fraction=frac)
    else:
        if args.output:
            raise InputError("--output needs at least one log to fit on")
        air = replace(DEFAULT_AIRFRAME, plan_bank_fraction=frac)
    print(f"airframe: {air.source}")
    print(f"  turn efficiency  {air.turn_efficiency:.3f} of g*tan(roll)/V at the ground speed flown")
    print(f"  speed ratio      {air.turn_speed_ratio:.3f} (ground speed in turns / cruise airspeed)")
    print(f"  turn factor      {air.turn_factor:.3f} of g*tan(roll)/V_cruise")
    fit = air.fit
    if fit:
        for lg in fit["logs"]:
            print(f"  {lg['log']}: {lg['turns']} turns, {lg['samples']} samples, efficiency "
                  f"{lg['turn_efficiency']:.3f}, speed ratio {lg['turn_speed_ratio']:.3f} (cruise "
                  f"{lg['cruise_airspeed_m_s']:.1f} m/s, {lg['cruise_airspeed_source']}); roll up to "
                  f"{lg['roll_max_deg']:.1f} deg" + (f" of a {lg['roll_limit_deg']:g} deg limit"
                                                     if lg["roll_limit_deg"] else ""))
        for note in fit.get("skipped", ()):
            print(f"  skipped {note}")
        lo, hi = fit["roll_range_deg"]
        print(f"  fitted on roll {lo:.0f}-{hi:.0f} deg; radius predicted within "
              f"{100 * fit['radius_error_p50']:.1f} % (p50), {100 * fit['radius_error_p95']:.1f} % (p95)")
    cruise = args.cruise if args.cruise is not None else (args.airspeed if args.airspeed is not None else 22.0)
    plan = air.plan_bank_fraction * args.roll_limit
    print(f"  planning radius  {air.radius_m(cruise, plan):.1f} m at {cruise:g} m/s: "
          f"{plan:.1f} deg bank ({air.plan_bank_fraction:g} x {args.roll_limit:g} deg); "
          f"at the full {args.roll_limit:g} deg it turns {air.radius_m(cruise, args.roll_limit):.1f} m")
    if args.output:
        write_airframe(air, args.output)
        print(f"wrote {args.output} (use: uavspline smooth/process/check --airframe {args.output})")
    return 0
