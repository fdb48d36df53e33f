"""``uavspline sim``: run the built-in simulated vehicle (MAVSDK as an autopilot) until Ctrl-C."""
from __future__ import annotations

import argparse

HELP = "run the built-in simulated vehicle (MAVSDK autopilot: missions, parameters, heartbeats)"


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("a vehicle to talk to; then: uavspline process --connect udpout:127.0.0.1:14551", "uavspline sim"),
    ("a vehicle QGroundControl sees (it listens on UDP 14550)",
     "uavspline sim --listen udpout:127.0.0.1:14550 --mission missions/survey-short-lanes.waypoints"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim", help=HELP,
        description=HELP + ". Ground stations connect with udpout:HOST:PORT (it listens).")
    p.add_argument("--listen", metavar="URL", default="udpin:127.0.0.1:14551",
                   help="where the vehicle listens: udpin:HOST:PORT (default udpin:127.0.0.1:14551), "
                        "or udpout:HOST:PORT to send to a ground station listening there (QGC: 14550)")
    p.add_argument("--mission", metavar="FILE", help="mission to preload (.waypoints, .plan)")
    p.add_argument("--params", metavar="FILE",
                   help="parameter file (ArduPilot .param/.parm: NAME VALUE per line) replacing the "
                        "built-in plausible ArduPlane values")
    p.add_argument("--system-id", type=int, default=1, help="the vehicle's system id (default 1)")
    p.set_defaults(func=run)


def _mavsdk_url(url: str) -> tuple[str, str, int]:
    from uavspline.errors import InputError

    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in ("udpin", "udpout") or not host or not port.isdigit():
        raise InputError(f"--listen {url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    return f"{scheme}://{host}:{port}", host, int(port)


def run(args: argparse.Namespace) -> int:
    from uavspline.mission.formats import read_mission
    from uavspline.mission.limits import read_param_file
    from uavspline.mavlink.sim import DEFAULT_PARAMS, SimVehicle

    mission = read_mission(args.mission) if args.mission else None
    if mission is None:
        from uavspline.commands._link import bundled_sim_mission

        mission, _ = bundled_sim_mission()
    params = read_param_file(args.params) if args.params else dict(DEFAULT_PARAMS)
    url, host, port = _mavsdk_url(args.listen)
    sim = SimVehicle(port=port, host=host, mission=mission,
                     params=params, system_id=args.system_id, listen_url=url)
    sim.start()
    try:
        n = len(mission) if mission is not None else 0
        print(f"sim: MAVSDK vehicle (system {args.system_id}) on {args.listen}, {n} mission items, "
              f"{len(params)} parameters; "
              + (f"connect with --connect udpout:{host}:{port}; " if url.startswith("udpin") else "")
              + "Ctrl-C to stop",
              flush=True)
        sim.run_forever()
    finally:
        sim.stop()
    return 0
