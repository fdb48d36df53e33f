"""Reading the vehicle parameters that shape smoothing (PARAM_REQUEST_READ by name).

Names (ArduPlane since 4.5, the older ArduPlane names, PX4):

=====================  ==================  ==========================  =================
quantity               ArduPlane           ArduPlane (old, scaled)     PX4
=====================  ==================  ==========================  =================
cruise airspeed        AIRSPEED_CRUISE     TRIM_ARSPD_CM (cm/s)        FW_AIRSPD_TRIM
bank limit             ROLL_LIMIT_DEG      LIM_ROLL_CD (centideg)      FW_R_LIM
max climb rate         TECS_CLMB_MAX                                   FW_T_CLMB_MAX
max sink rate          TECS_SINK_MAX                                   FW_T_SINK_MAX
vertical acceleration  TECS_VERT_ACC                                   FW_T_VERT_ACC
waypoint radius        WP_RADIUS                                       NAV_ACC_RAD
L1 guidance            NAVL1_PERIOD,
                       NAVL1_DAMPING
=====================  ==================  ==========================  =================

:func:`read_params` asks for every name at once, collects the ``PARAM_VALUE`` answers, and
re-asks the unanswered names up to ``retries`` times (a vehicle does not answer for a name it
does not have, so a missing name costs ``(retries + 1) * timeout_s``). The values are returned
raw, by name; turning them into limits (units, which name wins) is
``uavspline.mission.limits.Limits.from_params``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

#: One tuple per quantity, its names in order of preference (ArduPlane, old ArduPlane, PX4).
PARAM_GROUPS: tuple[tuple[str, ...], ...] = (
    ("AIRSPEED_CRUISE", "TRIM_ARSPD_CM", "FW_AIRSPD_TRIM"),
    ("ROLL_LIMIT_DEG", "LIM_ROLL_CD", "FW_R_LIM"),
    ("TECS_CLMB_MAX", "FW_T_CLMB_MAX"),
    ("TECS_SINK_MAX", "FW_T_SINK_MAX"),
    ("TECS_VERT_ACC", "FW_T_VERT_ACC"),
    ("WP_RADIUS", "NAV_ACC_RAD"),
    ("AIRSPEED_MIN", "ARSPD_FBW_MIN", "FW_AIRSPD_MIN"),
    ("AIRSPEED_MAX", "ARSPD_FBW_MAX", "FW_AIRSPD_MAX"),
    ("PTCH_LIM_MAX_DEG", "LIM_PITCH_MAX", "FW_P_LIM_MAX"),
    ("PTCH_LIM_MIN_DEG", "LIM_PITCH_MIN", "FW_P_LIM_MIN"),
    ("NAVL1_PERIOD",),
    ("NAVL1_DAMPING",),
)
_PX4 = {"FW_AIRSPD_TRIM", "FW_R_LIM", "FW_T_CLMB_MAX", "FW_T_SINK_MAX", "FW_T_VERT_ACC", "NAV_ACC_RAD",
        "FW_AIRSPD_MIN", "FW_AIRSPD_MAX", "FW_P_LIM_MAX", "FW_P_LIM_MIN"}
ARDUPLANE_PARAMS = tuple(n for g in PARAM_GROUPS for n in g if n not in _PX4)
PX4_PARAMS = tuple(n for g in PARAM_GROUPS for n in g if n in _PX4)


def limit_param_groups(flavour: str = "generic") -> tuple[tuple[str, ...], ...]:
    """The name groups worth asking a vehicle of this flavour for."""
    if flavour == "ardupilot":
        return tuple(tuple(n for n in g if n not in _PX4) for g in PARAM_GROUPS)
    if flavour == "px4":
        return tuple(tuple(n for n in g if n in _PX4) for g in PARAM_GROUPS)
    return PARAM_GROUPS


def limit_param_names(flavour: str = "generic") -> tuple[str, ...]:
    """The names worth asking a vehicle of this flavour for."""
    return tuple(n for g in limit_param_groups(flavour) for n in g)


@dataclass(frozen=True)
class ParamsResult:
    values: dict  # name -> float, only the names the vehicle answered
    missing: tuple  # names asked for and never answered


def _name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def read_params(link, names=None, timeout_s: float = 1.0, retries: int = 2,
                groups=None) -> ParamsResult:
    """Read parameters by name.

    Parameters
    ----------
    link : any object with ``recv_match``, ``mav``, ``target_system``, ``target_component``
        (see :mod:`uavspline.mavlink.transfer`).
    names : iterable of str or None
        Names to read, each needed on its own. Default: the :data:`PARAM_GROUPS` for
        ``link.flavour``, where one answered name satisfies its group (the alternatives of a
        name the vehicle has are not waited for, nor asked again).
    timeout_s : float
        How long one round waits for answers.
    retries : int
        Extra rounds for the groups still unanswered.
    groups : iterable of tuples of str, optional
        Explicit groups (instead of ``names``).
    """
    if groups is None:
        groups = ([(str(n),) for n in names] if names is not None
                  else limit_param_groups(getattr(link, "flavour", "generic")))
    groups = [tuple(str(n) for n in g) for g in groups if g]
    wanted = list(dict.fromkeys(n for g in groups for n in g))
    got: dict[str, float] = {}
    ts, tc = int(link.target_system), int(link.target_component)

    def open_groups():
        return [g for g in groups if not any(n in got for n in g)]

    for _round in range(retries + 1):
        todo = [n for g in open_groups() for n in g]
        if not todo:
            break
        for n in todo:
            link.mav.param_request_read_send(ts, tc, n.encode("ascii"), -1)
        deadline = time.monotonic() + timeout_s
        while open_groups():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            msg = link.recv_match(blocking=True, timeout=left)
            if msg is None or msg.get_type() != "PARAM_VALUE":
                continue
            if msg.get_srcSystem() != ts or msg.get_srcComponent() != tc:
                continue
            name = _name(msg.param_id)
            if name in wanted:
                got[name] = float(msg.param_value)
    return ParamsResult({n: got[n] for n in wanted if n in got},
                        tuple(n for n in wanted if n not in got))
