"""The vehicle-limit arguments shared by every command that needs :class:`~uavspline.limits.Limits`.

``add_limits_arguments(parser)`` adds ``--params --airspeed --wind --bank-max --min-turn-radius
--vert-accel --climb-rate --sink-rate --airframe``; ``limits_from_args(args)`` builds the Limits:
each value from its argument if given, else from the parameter file, else ArduPlane's default
(``Limits.sources`` records which), planned for the airframe of ``--airframe`` (else the default
airframe, :data:`uavspline.airframe.DEFAULT_AIRFRAME`).
"""
from __future__ import annotations

import argparse

#: argument dest -> Limits field
_FIELDS = {
    "airspeed": "airspeed_m_s",
    "wind": "wind_m_s",
    "bank_max": "bank_max_deg",
    "min_turn_radius": "min_turn_radius_m",
    "vert_accel": "vert_accel_m_s2",
    "climb_rate": "climb_rate_m_s",
    "sink_rate": "sink_rate_m_s",
    "navl1_period": "navl1_period_s",
    "navl1_damping": "navl1_damping",
}


def add_limits_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the limit arguments to ``parser`` (in their own help group)."""
    g = parser.add_argument_group(
        "vehicle limits", "each from its argument, else the --params file, else ArduPlane's default")
    g.add_argument("--params", metavar="FILE",
                   help="autopilot parameter file (.param/.parm: Mission Planner, MAVProxy or QGC format)")
    g.add_argument("--airspeed", type=float, metavar="M/S",
                   help="cruise airspeed (required unless AIRSPEED_CRUISE/TRIM_ARSPD_CM is in --params)")
    g.add_argument("--wind", type=float, metavar="M/S", help="wind to allow for in turns (default 0)")
    g.add_argument("--bank-max", type=float, metavar="DEG", help="bank limit (default 45, ROLL_LIMIT_DEG)")
    g.add_argument("--min-turn-radius", type=float, metavar="M",
                   help="tightest turn radius; overrides --bank-max and --wind")
    g.add_argument("--vert-accel", type=float, metavar="M/S2",
                   help="pull-up/push-over acceleration (default 7, TECS_VERT_ACC)")
    g.add_argument("--climb-rate", type=float, metavar="M/S", help="maximum climb rate (default 5, TECS_CLMB_MAX)")
    g.add_argument("--sink-rate", type=float, metavar="M/S", help="maximum sink rate (default 5, TECS_SINK_MAX)")
    g.add_argument("--navl1-period", type=float, metavar="S",
                   help="ArduPlane L1 period (default 17, NAVL1_PERIOD): sets the guidance lead")
    g.add_argument("--navl1-damping", type=float, metavar="X",
                   help="ArduPlane L1 damping (default 0.75, NAVL1_DAMPING)")
    g.add_argument("--airframe", metavar="FILE",
                   help="how the airframe really turns, fitted on its logs by 'uavspline limits LOG -o FILE' "
                        "(default: the ArduPlane SITL plane model's factors, printed with the limits)")
    g.add_argument("--no-lead", dest="lead", action="store_false",
                   help="dense waypoints get half their spacing as acceptance radius instead of the "
                        "guidance lead (ArduPlane then flies outside curves, up to tens of metres)")


def limits_from_args(args: argparse.Namespace):
    """The :class:`~uavspline.limits.Limits` the arguments describe.

    Raises
    ------
    InputError
        A value out of range, or no airspeed anywhere.
    ParamFormatError
        A malformed parameter file.
    """
    from uavspline.limits import Limits, read_param_file

    params = read_param_file(args.params) if getattr(args, "params", None) else {}
    overrides = {field: getattr(args, dest, None) for dest, field in _FIELDS.items()}
    return Limits.from_params(params, **overrides).with_airframe(airframe_from_args(args))


def airframe_from_args(args: argparse.Namespace):
    """The :class:`~uavspline.airframe.Airframe` of ``--airframe FILE``, else the default one.

    Raises
    ------
    AirframeFileError
        A malformed airframe file.
    """
    from uavspline.airframe import DEFAULT_AIRFRAME, read_airframe

    path = getattr(args, "airframe", None)
    return read_airframe(path) if path else DEFAULT_AIRFRAME


def describe_limits(limits, args: argparse.Namespace | None = None) -> list[str]:
    """Lines describing the limits, where they came from, and the bounds they imply."""
    head = ["limits:"]
    if args is not None and getattr(args, "params", None):
        head = [f"limits (param values from {args.params}):"]
    return head + ["  " + line for line in limits.describe()]
