"""``uavspline params --connect URL``: the vehicle parameters smoothing uses, and the limits."""
from __future__ import annotations

import argparse

from uavspline.commands._link import add_link_args, open_link

HELP = "print the vehicle parameters the smoothing uses and the limits they give"


#: (what it does, command line) shown under 'examples:' in the help; tests parse each one
EXAMPLES = (
    ("the built-in simulated vehicle's parameters and the limits they give",
     "uavspline params --connect sim"),
    ("ArduPlane SITL's", "uavspline params --connect tcp:127.0.0.1:5762"),
)


def register(subparsers) -> None:
    p = subparsers.add_parser("params", help=HELP, description=HELP + ".")
    add_link_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from uavspline.errors import InputError
    from uavspline.mission.limits import Limits
    from uavspline.mavlink.params import read_params

    with open_link(args) as (link, cfg):
        res = read_params(link, timeout_s=max(0.5, cfg.reply_timeout_s), retries=2)
    for name, value in res.values.items():
        print(f"{name:<18} {value:g}")
    if not res.values:
        print("(the vehicle answered none of the parameters asked for)")
    try:
        limits = Limits.from_params(res.values)
    except InputError as exc:
        print(f"limits: {exc}")
        return 0
    print("limits:")
    for line in limits.describe():
        print("  " + line)
    return 0
