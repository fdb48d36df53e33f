"""The vehicle-limit arguments shared by every command that needs :class:`~uavspline.mission.limits.Limits`.

``add_limits_arguments(parser)`` adds ``--params --airspeed --wind --roll-limit --min-turn-radius
--vert-accel --climb-max --sink-max --navl1-period --navl1-damping --no-lead``;
``limits_from_args(args)`` builds the Limits: each value from its argument if given, else from the
parameter file, else ArduPlane's default (``Limits.sources`` records which).

The flag names are the CLI's one vocabulary for a limit, shared with ``fly`` and ``logcheck``;
:data:`PARAMS` gives the autopilot parameters beside each in every help (the same names
:data:`uavspline.mission.limits.PARAM_NAMES` reads; a test keeps the two in step). Kept as text here, not
imported from ``limits``, so that building the parser loads no numpy.

``--airframe FILE`` (how the airframe really turns, :mod:`uavspline.flight.airframe`): the Limits are
planned for it, else for :data:`uavspline.flight.airframe.DEFAULT_AIRFRAME`.
"""
from __future__ import annotations

import argparse

#: flag -> the autopilot parameters it stands for, as shown in the helps
PARAMS = {
    "--airspeed": "ArduPlane AIRSPEED_CRUISE, before 4.5 TRIM_ARSPD_CM/100; PX4 FW_AIRSPD_TRIM",
    "--roll-limit": "ArduPlane ROLL_LIMIT_DEG, before 4.5 LIM_ROLL_CD/100; PX4 FW_R_LIM",
    "--vert-accel": "ArduPlane TECS_VERT_ACC; PX4 FW_T_VERT_ACC",
    "--climb-max": "ArduPlane TECS_CLMB_MAX; PX4 FW_T_CLMB_MAX",
    "--sink-max": "ArduPlane TECS_SINK_MAX; PX4 FW_T_SINK_MAX",
    "--navl1-period": "ArduPlane NAVL1_PERIOD",
    "--navl1-damping": "ArduPlane NAVL1_DAMPING",
    "--wp-radius": "ArduPlane WP_RADIUS",
}

#: Old spellings still accepted, hidden from the helps, until release 0.2: old flag -> new flag.
#: (Command-specific ones sit beside their commands: fly --max-time, sitl --json / --wind-dir,
#: limits --cruise.)
HIDDEN_ALIASES = {"--bank-max": "--roll-limit", "--climb-rate": "--climb-max",
                  "--sink-rate": "--sink-max", "--wind-speed": "--wind"}

#: argument dest -> Limits field
_FIELDS = {
    "airspeed": "airspeed_m_s",
    "wind": "wind_m_s",
    "roll_limit": "bank_max_deg",
    "min_turn_radius": "min_turn_radius_m",
    "vert_accel": "vert_accel_m_s2",
    "climb_max": "climb_rate_m_s",
    "sink_max": "sink_rate_m_s",
    "navl1_period": "navl1_period_s",
    "navl1_damping": "navl1_damping",
}


def param_help(flag: str, text: str) -> str:
    """``text`` followed by the autopilot parameters of ``flag`` in brackets."""
    return f"{text} [{PARAMS[flag]}]"


def add_hidden_aliases(group, *flags: str) -> None:
    """Accept the old spelling of each of ``flags`` (:data:`HIDDEN_ALIASES`), not shown in any help.

    The alias stores into the new flag's destination; call this after adding ``flags``.
    """
    for old, new in HIDDEN_ALIASES.items():
        if new in flags:
            group.add_argument(old, dest=new.lstrip("-").replace("-", "_"), type=float,
                               help=argparse.SUPPRESS)


def add_limits_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the limit arguments to ``parser`` (in their own help group)."""
    g = parser.add_argument_group(
        "vehicle limits (autopilot parameters in brackets)",
        "each from its argument, else the --params file, else ArduPlane's default")
    g.add_argument("--params", metavar="FILE",
                   help="autopilot parameter file (.param/.parm: Mission Planner, MAVProxy or QGC "
                        "format; ArduPlane or PX4 names)")
    g.add_argument("--airspeed", type=float, metavar="M/S",
                   help=param_help("--airspeed", "cruise airspeed (required unless in --params)"))
    g.add_argument("--wind", type=float, metavar="M/S", help="wind speed to allow for in turns (default 0)")
    g.add_argument("--roll-limit", type=float, metavar="DEG",
                   help=param_help("--roll-limit", "bank limit the turns are planned for (default 45)"))
    g.add_argument("--min-turn-radius", type=float, metavar="M",
                   help="tightest turn radius; overrides --roll-limit and --wind")
    g.add_argument("--vert-accel", type=float, metavar="M/S2",
                   help=param_help("--vert-accel", "pull-up/push-over acceleration (default 7)"))
    g.add_argument("--climb-max", type=float, metavar="M/S",
                   help=param_help("--climb-max", "maximum climb rate (default 5)"))
    g.add_argument("--sink-max", type=float, metavar="M/S",
                   help=param_help("--sink-max", "maximum sink rate (default 5)"))
    g.add_argument("--navl1-period", type=float, metavar="S",
                   help=param_help("--navl1-period", "L1 period (default 17): sets the guidance lead"))
    g.add_argument("--navl1-damping", type=float, metavar="X",
                   help=param_help("--navl1-damping", "L1 damping (default 0.75)"))
    g.add_argument("--airframe", metavar="FILE",
                   help="how the airframe really turns, fitted on its logs by 'uavspline limits LOG -o FILE' "
                        "(default: the ArduPlane SITL plane model's factors, printed with the limits)")
    g.add_argument("--no-lead", dest="lead", action="store_false",
                   help="dense waypoints get half their spacing as acceptance radius instead of the "
                        "guidance lead (ArduPlane then flies outside curves, up to tens of metres)")
    add_hidden_aliases(g, "--roll-limit", "--climb-max", "--sink-max")


def limits_from_args(args: argparse.Namespace):
    """The :class:`~uavspline.mission.limits.Limits` the arguments describe.

    Raises
    ------
    InputError
        A value out of range, or no airspeed anywhere.
    ParamFormatError
        A malformed parameter file.
    """
    from uavspline.mission.limits import Limits, read_param_file

    params = read_param_file(args.params) if getattr(args, "params", None) else {}
    return Limits.from_params(params, **limit_overrides(args)).with_airframe(airframe_from_args(args))


def limit_overrides(args: argparse.Namespace) -> dict:
    """The Limits fields given as arguments (None where not given)."""
    return {field: getattr(args, dest, None) for dest, field in _FIELDS.items()}


def airframe_from_args(args: argparse.Namespace):
    """The :class:`~uavspline.flight.airframe.Airframe` of ``--airframe FILE``, else the default one.

    Raises
    ------
    AirframeFileError
        A malformed airframe file.
    """
    from uavspline.flight.airframe import DEFAULT_AIRFRAME, read_airframe

    path = getattr(args, "airframe", None)
    return read_airframe(path) if path else DEFAULT_AIRFRAME


def describe_limits(limits, args: argparse.Namespace | None = None) -> list[str]:
    """Lines describing the limits, where they came from, and the bounds they imply."""
    head = ["limits:"]
    if args is not None and getattr(args, "params", None):
        head = [f"limits (param values from {args.params}):"]
    return head + ["  " + line for line in limits.describe()]
