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
=====================  ==================  ==========================  =================

:func:`read_params` asks for every name at once, collects the ``PARAM_VALUE`` answers, and
re-asks the unanswered names up to ``retries`` times (a vehicle does not answer for a name it
does not have, so a missing name costs ``(retries + 1) * timeout_s``). The values are returned
raw, by name; turning them into limits (units, which name wins) is
``uavspline.limits.Limits.from_params``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

ARDUPLANE_PARAMS = ("AIRSPEED_CRUISE", "TRIM_ARSPD_CM", "ROLL_LIMIT_DEG", "LIM_ROLL_CD",
                    "TECS_CLMB_MAX", "TECS_SINK_MAX", "TECS_VERT_ACC", "WP_RADIUS",
                    "AIRSPEED_MIN", "AIRSPEED_MAX", "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG")
PX4_PARAMS = ("FW_AIRSPD_TRIM", "FW_R_LIM", "FW_T_CLMB_MAX", "FW_T_SINK_MAX", "FW_T_VERT_ACC", "NAV_ACC_RAD",
              "FW_AIRSPD_MIN", "FW_AIRSPD_MAX", "FW_P_LIM_MAX", "FW_P_LIM_MIN")


def limit_param_names(flavour: str = "generic") -> tuple[str, ...]:
    """The names worth asking a vehicle of this flavour for."""
    if flavour == "ardupilot":
        return ARDUPLANE_PARAMS
    if flavour == "px4":
        return PX4_PARAMS
    return ARDUPLANE_PARAMS + PX4_PARAMS


@dataclass(frozen=True)
class ParamsResult:
    values: dict  # name -> float, only the names the vehicle answered
    missing: tuple  # names asked for and never answered


def _name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def read_params(link, names=None, timeout_s: float = 1.0, retries: int = 2) -> ParamsResult:
    """Read parameters by name.

    Parameters
    ----------
    link : any object with ``recv_match``, ``mav``, ``target_system``, ``target_component``
        (see :mod:`uavspline.transfer`).
    names : iterable of str or None
        Default :func:`limit_param_names` for ``link.flavour``.
    timeout_s : float
        How long one round waits for answers.
    retries : int
        Extra rounds for the names still unanswered.
    """
    if names is None:
        names = limit_param_names(getattr(link, "flavour", "generic"))
    wanted = list(dict.fromkeys(str(n) for n in names))
    got: dict[str, float] = {}
    ts, tc = int(link.target_system), int(link.target_component)
    for _round in range(retries + 1):
        todo = [n for n in wanted if n not in got]
        if not todo:
            break
        for n in todo:
            link.mav.param_request_read_send(ts, tc, n.encode("ascii"), -1)
        deadline = time.monotonic() + timeout_s
        while any(n not in got for n in todo):
            left = deadline - time.monotonic()
            if left <= 0:
                break
            msg = link.recv_match(blocking=True, timeout=left)
            if msg is None or msg.get_type() != "PARAM_VALUE":
                continue
            if msg.get_srcSystem() != ts:
                continue
            name = _name(msg.param_id)
            if name in wanted:
                got[name] = float(msg.param_value)
    return ParamsResult({n: got[n] for n in wanted if n in got},
                        tuple(n for n in wanted if n not in got))
