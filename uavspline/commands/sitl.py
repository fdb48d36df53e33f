"""``uavspline sitl MISSION``: fly a mission in real ArduPlane SITL and score the flight.

Thin: parses the arguments and calls :mod:`uavspline.flight.sitlflights` (which uses
:mod:`uavspline.flight.sitl`, the harness).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uavspline.commands._limits_args import add_hidden_aliases

HELP = "fly a mission in real ArduPlane SITL (as drawn, smoothed by process, or both) and score it"

#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("fly a mission as drawn in your ArduPlane SITL build and score the flight",
     "uavspline sitl missions/circuit-sharp.waypoints --binary ~/ardupilot/build/sitl/bin/arduplane"),
    ("the drawn and the smoothed mission side by side, with a plot and both logs kept",
     "uavspline sitl missions/circuit-sharp.waypoints --compare --plot circuit.png --tlog circuit.tlog"),
    ("a survey that loops forever, in a 6 m/s wind from the west, ten minutes of flight",
     "uavspline sitl survey.waypoints --smooth --time-limit 600 --wind 6 --wind-from 270"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sitl", help=HELP,
        description=HELP + ". Boots your ArduPlane SITL binary at the mission's home on a free "
        "instance in a temporary directory, uploads the mission, optionally runs 'uavspline "
        "process' against the live autopilot (--smooth), arms, flies AUTO to the end (or "
        "--time-limit), records a two-way .tlog and scores it: tracking against the mission the "
        "vehicle held, fidelity to the drawn mission. Exit codes: 0 flown; 3 bad mission or "
        "option; 30 SITL missing or will not boot; 31 the flight failed; process's own codes "
        "(20, 21) when its upload failed.")
    p.add_argument("mission", metavar="MISSION", help="mission file (.waypoints / .plan)")
    s = p.add_argument_group("simulator")
    s.add_argument("--binary", metavar="PATH",
                   help="the ArduPlane SITL executable (default $UAVSPLINE_SITL_BINARY)")
    s.add_argument("--defaults", metavar="PARM",
                   help="SITL --defaults parameter file (default $UAVSPLINE_SITL_DEFAULTS, else "
                        "plane.parm next to the binary)")
    s.add_argument("--params", metavar="FILE",
                   help="parameter file (.param/.parm) set before the flight, over the flight "
                        "defaults ROLL_LIMIT_DEG 45, RTL_AUTOLAND 1, LOG_BITMASK 0")
    s.add_argument("--speedup", type=float, default=20.0, metavar="N",
                   help="simulation speed over real time (default 20)")
    s.add_argument("--wind", type=float, default=0.0, metavar="M/S",
                   help="simulated wind speed (default 0) [SIM_WIND_SPD]")
    s.add_argument("--wind-from", type=float, default=0.0, metavar="DEG",
                   help="direction the wind blows from, degrees true [SIM_WIND_DIR]")
    add_hidden_aliases(s, "--wind")
    s.add_argument("--wind-dir", dest="wind_from", type=float, help=argparse.SUPPRESS)
    s.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="stop after S seconds of flight time in AUTO (needed for missions that loop "
                        "forever)")
    f = p.add_argument_group("what to fly")
    f.add_argument("--smooth", action="store_true",
                   help="run 'uavspline process' over the vehicle's SERIAL1 (its own limits) and fly "
                        "the smoothed mission")
    f.add_argument("--compare", action="store_true",
                   help="fly the drawn and the smoothed mission (in parallel on 2+ cores) and print "
                        "them side by side")
    f.add_argument("--process-args", metavar="ARGS",
                   help="extra options for process, one quoted string (e.g. \"--tolerance 2\")")
    f.add_argument("--no-verify", action="store_true",
                   help="upload without the read-back verification (also passed to process)")
    o = p.add_argument_group("output")
    o.add_argument("--tlog", metavar="FILE.tlog",
                   help="keep the flight's telemetry log (with --compare: FILE-drawn.tlog and "
                        "FILE-smoothed.tlog); the smoothed mission is saved beside it")
    o.add_argument("--plot", metavar="FILE.png", help="plot the flown track(s) over the drawn legs")
    o.add_argument("--report", dest="json", metavar="FILE.json", help="write the scores as JSON")
    o.add_argument("--json", dest="json", help=argparse.SUPPRESS)  # the first spelling, until 0.2
    o.add_argument("-q", "--quiet", action="store_true", help="no progress bar or step messages")
    o.add_argument("-v", "--verbose", action="store_true",
                   help="print the simulator's steps and the autopilot's messages")
    p.set_defaults(func=run)


def run(args) -> int:
    import tempfile

    from uavspline.commands._link import log_for
    from uavspline.commands.logcheck import write_json
    from uavspline.mission.formats import read_mission
    from uavspline.mission.limits import read_param_file
    from uavspline.progress import Progress
    from uavspline.flight.sitl import find_binary
    from uavspline.flight.sitlflights import (
        FlightOptions,
        check_flight_ends,
        comparison_lines,
        fly_and_score,
        plot_comparison,
        split_process_args,
        tlog_paths,
    )

    log = log_for(args)
    find_binary(args.binary)  # before anything else: the one line a user without SITL sees
    mission = read_mission(args.mission)
    check_flight_ends(mission, args.time_limit, args.mission)
    params = read_param_file(args.params) if args.params else None
    labels = ["drawn", "smoothed"] if args.compare else (["smoothed"] if args.smooth else ["drawn"])
    options = FlightOptions(binary=args.binary, defaults=args.defaults, speedup=args.speedup,
                            params=params, wind_speed_m_s=args.wind, wind_dir_deg=args.wind_from,
                            time_limit_s=args.time_limit, verify=not args.no_verify,
                            process_args=split_process_args(args.process_args), quiet=args.quiet,
                            cli_parser=args.root_parser)
    name = Path(args.mission).name
    with tempfile.TemporaryDirectory(prefix="uavspline-sitl-") as tmp:
        tlogs = tlog_paths(args.tlog, tmp, labels)
        bar = Progress(0, "flight time (s)", quiet=args.quiet)
        try:
            cards = fly_and_score(mission, options, labels, tlogs,
                                  progress=lambda done, total: bar.update(int(done), int(total)),
                                  log=log if args.verbose else None)
        finally:
            bar.close()
        for line in comparison_lines(cards):
            print(line)
        for c in cards:
            log(f"{c.label}: flown track vs drawn mission: {c.track_fidelity.summary()}")
        if args.tlog:
            for c in cards:
                log(f"{c.label}: telemetry log {c.flight.tlog_path}"
                    + (f", smoothed mission {c.flight.prepared.saved_path}" if c.flight.prepared else ""))
        if args.json:
            write_json(args.json, {"mission": str(args.mission), "flights": [c.to_dict() for c in cards]})
        if args.plot:
            plot_comparison(cards, mission, args.plot, title=f"{name} in ArduPlane SITL")
    if args.tlog is None and not args.quiet:
        print("(telemetry logs not kept: --tlog FILE.tlog keeps them)", file=sys.stderr)
    return 0
