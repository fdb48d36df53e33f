"""Shared options and set-up of the MAVLink subcommands (download, upload, process, params)."""
from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from pathlib import Path

CONNECT_HELP = ("MAVLink connection: udpin:0.0.0.0:14550 (listen), udpout:HOST:PORT, tcp:HOST:PORT, "
                "a serial device such as /dev/ttyUSB0 (with --baud), or 'sim' for the built-in "
                "simulated vehicle started in-process")

#: Bundled mission the in-process sim is preloaded with (first one found).
SIM_MISSIONS = ("circuit-sharp.waypoints", "survey-short-lanes.waypoints")


def add_link_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("link")
    g.add_argument("--connect", metavar="URL", required=True, help=CONNECT_HELP)
    g.add_argument("--baud", type=int, default=57600, help="serial baud rate (default 57600)")
    g.add_argument("--source-system", type=int, default=255, metavar="ID",
                   help="our MAVLink system id (default 255)")
    g.add_argument("--source-component", type=int, default=190, metavar="ID",
                   help="our MAVLink component id (default 190, a ground station)")
    g.add_argument("--target-system", type=int, default=None, metavar="ID",
                   help="talk to this system id (default: the first autopilot heard)")
    g.add_argument("--heartbeat-timeout", type=float, default=10.0, metavar="S",
                   help="wait this long for the vehicle's heartbeat (default 10 s)")
    g.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="reply timeout of the mission protocol (default 1.5 s; 0.3 s with 'sim')")
    g.add_argument("--retries", type=int, default=5, help="resends before giving up (default 5)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars, only errors")


def log_for(args):
    def log(text: str) -> None:
        if not getattr(args, "quiet", False):
            print(text, flush=True)
    return log


def progress_factory(args):
    from uavspline.progress import Progress

    return lambda label, total: Progress(total, label, quiet=getattr(args, "quiet", False))


def transfer_config(args, is_sim: bool):
    from uavspline.mavlink.transfer import TransferConfig

    base = TransferConfig.fast() if is_sim else TransferConfig()
    timeout = args.timeout if args.timeout is not None else base.reply_timeout_s
    return TransferConfig(reply_timeout_s=timeout, item_timeout_s=min(base.item_timeout_s, timeout),
                          retries=args.retries, final_ack_timeout_s=max(base.final_ack_timeout_s, 3 * timeout))


def bundled_sim_mission():
    """The sample mission ``--connect sim`` starts with, or None.

    From the repository's ``missions/`` in a checkout, else the copy shipped inside the package
    (``uavspline/data/``), so a plain (non-editable) install has it too.
    """
    from uavspline.mission.formats import read_mission

    pkg = Path(__file__).resolve().parents[1]
    for here in (pkg.parent / "missions", pkg / "data"):
        for name in SIM_MISSIONS:
            if (here / name).exists():
                return read_mission(here / name), str(here / name)
    return None, None


@contextmanager
def open_link(args, sim_mission=None, sim_mission_name: str | None = None):
    """Yield ``(link, transfer_config)``; with ``--connect sim`` run the simulator meanwhile."""
    from uavspline.mavlink.link import connect

    log = log_for(args)
    sim = None
    url = args.connect
    is_sim = url == "sim"
    if is_sim:
        from uavspline.mavlink.sim import SimVehicle

        if sim_mission is None:
            sim_mission, sim_mission_name = bundled_sim_mission()
        sim = SimVehicle(mission=sim_mission)
        log(f"sim: starting the built-in MAVSDK vehicle on udp 127.0.0.1:{sim.port}"
            + (f", preloaded with {sim_mission_name} ({len(sim_mission)} items)" if sim_mission else ""))
        sim.start()
        url = sim.client_url
    try:
        link = connect(url, baud=args.baud, source_system=args.source_system,
                       source_component=args.source_component, target_system=args.target_system,
                       heartbeat_timeout_s=args.heartbeat_timeout)
        try:
            log(f"link: {args.connect}: vehicle system {link.target_system} component "
                f"{link.target_component}, autopilot {link.flavour}")
            yield link, transfer_config(args, is_sim)
        finally:
            link.close()
    finally:
        if sim is not None:
            sim.stop()


def print_outcome_banner(outcome) -> None:
    """The loud message for an unknown vehicle state (stderr), before the one-line error."""
    if outcome.status != "unknown":
        return
    bar = "!" * 72
    print(f"{bar}\n!! VEHICLE MISSION STATE UNKNOWN: it may hold a MIX of old and new items.\n"
          f"!! Do NOT fly AUTO. Re-upload the backup when the link is back:\n"
          f"!!     uavspline upload {outcome.backup_path} --connect URL\n{bar}",
          file=sys.stderr, flush=True)
