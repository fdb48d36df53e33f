"""``uavspline fly MISSION``: fly a mission with the kinematic fixed-wing model and score it."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from uavspline.commands._limits_args import add_hidden_aliases, param_help

HELP = "fly a mission with the kinematic ArduPlane model and score it like logcheck"


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("fly a sample mission with the model at ArduPlane's defaults",
     "uavspline fly missions/circuit-sharp.waypoints --airspeed 22"),
    ("the SITL airframe with the parameters of sitl_logs/, gated like logcheck",
     "uavspline fly sitl_logs/CMAC-grid.waypoints --sitl --wp-radius 50 --navl1-period 15 "
     "--time-limit 1000 --max-distance 60"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fly", help=HELP, description=HELP + ". The model: coordinated turns under bank and "
        "roll-rate limits, L1 guidance and ArduPlane's waypoint switching (README 'fly').")
    p.add_argument("mission", metavar="MISSION", help="mission file (.waypoints / .plan)")
    g = p.add_argument_group("aircraft and autopilot (autopilot parameters in brackets)",
                             "each from its argument, else the --params file, else the default")
    g.add_argument("--params", metavar="FILE",
                   help="autopilot parameter file (.param/.parm) with any of the names in brackets")
    g.add_argument("--airspeed", type=float, default=None, metavar="M/S",
                   help=param_help("--airspeed", "cruise airspeed, EAS (default 22)"))
    g.add_argument("--roll-limit", type=float, default=None, metavar="DEG",
                   help=param_help("--roll-limit", "bank limit (default 45)"))
    g.add_argument("--roll-rate", type=float, default=None, metavar="DEG/S",
                   help="roll-rate limit (default 90)")
    g.add_argument("--wp-radius", type=float, default=None, metavar="M",
                   help=param_help("--wp-radius", "waypoint acceptance radius (default 90)"))
    g.add_argument("--navl1-period", type=float, default=None, metavar="S",
                   help=param_help("--navl1-period", "L1 period (default 17)"))
    g.add_argument("--navl1-damping", type=float, default=None, metavar="X",
                   help=param_help("--navl1-damping", "L1 damping (default 0.75)"))
    g.add_argument("--climb-max", type=float, default=None, metavar="M/S",
                   help=param_help("--climb-max", "maximum climb rate (default 5)"))
    g.add_argument("--sink-max", type=float, default=None, metavar="M/S",
                   help=param_help("--sink-max", "maximum sink rate (default 5)"))
    g.add_argument("--wind", type=float, default=0.0, metavar="M/S", help="wind speed (default 0)")
    g.add_argument("--wind-from", type=float, default=0.0, metavar="DEG",
                   help="direction the wind blows from, degrees true")
    add_hidden_aliases(g, "--wind")
    g.add_argument("--turn-efficiency", type=float, default=None, metavar="K",
                   help="fraction of the coordinated turn rate the airframe realises "
                        "(default 1; --sitl sets 0.74)")
    g.add_argument("--sitl", action="store_true",
                   help="the ArduPilot SITL 'plane' airframe, fitted to SITL flights (turn efficiency "
                        "0.74, ground speed 1.08 x cruise)")
    g.add_argument("--time-limit", dest="max_time", type=float, default=3600.0, metavar="S",
                   help="stop the flight after S seconds of flight time (missions that loop forever; "
                        "default 3600)")
    g.add_argument("--max-time", dest="max_time", type=float, help=argparse.SUPPRESS)  # until 0.2
    p.add_argument("--max-distance", type=float, metavar="M",
                   help="fail (exit 1) when the p95 distance to the path exceeds M metres")
    p.add_argument("--max-roll-saturation", type=float, metavar="F",
                   help="fail (exit 1) when the share of time at >= 95%% of the roll limit exceeds F")
    p.add_argument("--original", metavar="FILE", help="unsmoothed mission to draw in the plot")
    p.add_argument("--report", metavar="FILE.json", help="write the scores as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write a plot of the simulated flight")
    p.set_defaults(func=run)


def run(args) -> int:
    from uavspline.commands.logcheck import check_thresholds, format_score, write_json
    from uavspline.flight.flysim import (SITL_FIT_NOTE, SITL_PLANE_SPEED_RATIO, SITL_PLANE_TURN_EFFICIENCY,
                                  FlyParams, fly)
    from uavspline.mission.formats import read_mission
    from uavspline.flight.score import score_flight

    mission = read_mission(args.mission)
    eff = args.turn_efficiency
    if eff is None:
        eff = SITL_PLANE_TURN_EFFICIENCY if args.sitl else 1.0
    # wind "from" a direction blows towards the opposite one
    to = math.radians(args.wind_from + 180.0)
    base = {}
    if args.params:
        from uavspline.mission.limits import read_param_file

        base = FlyParams.from_autopilot(read_param_file(args.params)).__dict__
    explicit = {"airspeed_m_s": args.airspeed, "roll_limit_deg": args.roll_limit,
                "roll_rate_max_deg_s": args.roll_rate, "wp_radius_m": args.wp_radius,
                "navl1_period_s": args.navl1_period, "navl1_damping": args.navl1_damping,
                "climb_max_m_s": args.climb_max, "sink_max_m_s": args.sink_max}
    kw = {k: v for k, v in base.items() if k in explicit}
    kw.update({k: v for k, v in explicit.items() if v is not None})
    if args.sitl:
        kw.setdefault("eas2tas", SITL_PLANE_SPEED_RATIO)
        print(f"model: --sitl settings {SITL_FIT_NOTE}")
    params = FlyParams(
        **kw, wind_e_m_s=args.wind * math.sin(to), wind_n_m_s=args.wind * math.cos(to),
        turn_efficiency=eff, max_time_s=args.max_time)
    flight = fly(mission, params)
    score = score_flight(flight)
    name = Path(args.mission).name
    print(format_score(score, f"{name} (simulated, {flight.ended} at "
                              f"t = {flight.track.t_s[-1]:.0f} s)"))
    fails = check_thresholds(score, args.max_distance, args.max_roll_saturation)
    if args.report:
        write_json(args.report, {"mission": str(args.mission), "simulated": True,
                                 "ended": flight.ended, **score.to_dict(),
                                 "failures": fails, "passed": not fails})
    if args.plot:
        from uavspline.flight.logplot import plot_flight

        original = read_mission(args.original) if args.original else None
        plot_flight(score, args.plot, title=f"{name} flown by the model", original=original,
                    max_distance_m=args.max_distance)
    for f in fails:
        print(f"FAIL: {f}")
    if not fails and (args.max_distance is not None or args.max_roll_saturation is not None):
        print("PASS")
    return 1 if fails else 0
