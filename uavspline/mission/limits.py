"""Vehicle limits and the curvature bounds they imply.

Turn physics (docs/fixed-wing-facts.md): a coordinated level turn at bank φ and ground speed V
has radius R = V²/(g·tan φ), so the horizontal bound is ``k_h = g·tan(bank_max)/(airspeed + wind)²``
(the worst-case ground speed is airspeed plus wind). Pulling up or pushing over with vertical
acceleration a gives ``k_v = a/airspeed²``. The sustained climb angle is ``asin(climb_rate/airspeed)``.

Defaults are ArduPlane's: ROLL_LIMIT_DEG 45°, TECS_VERT_ACC 7 m/s², TECS_CLMB_MAX and
TECS_SINK_MAX 5 m/s. The airspeed has no default: it comes from an argument or a parameter file.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Mapping

from uavspline.errors import InputError, ParamFormatError
from uavspline.mission.formats._io import read_text

#: Standard gravity, m/s².
G_M_S2 = 9.80665

#: For each Limits field, the parameters that give it, in order of preference:
#: (parameter name, scale to the field's unit).
PARAM_NAMES: dict[str, tuple[tuple[str, float], ...]] = {
    "airspeed_m_s": (("AIRSPEED_CRUISE", 1.0), ("TRIM_ARSPD_CM", 0.01), ("FW_AIRSPD_TRIM", 1.0)),
    "bank_max_deg": (("ROLL_LIMIT_DEG", 1.0), ("LIM_ROLL_CD", 0.01), ("FW_R_LIM", 1.0)),
    "climb_rate_m_s": (("TECS_CLMB_MAX", 1.0), ("FW_T_CLMB_MAX", 1.0)),
    "sink_rate_m_s": (("TECS_SINK_MAX", 1.0), ("FW_T_SINK_MAX", 1.0)),
    "vert_accel_m_s2": (("TECS_VERT_ACC", 1.0), ("FW_T_VERT_ACC", 1.0)),
    "navl1_period_s": (("NAVL1_PERIOD", 1.0),),
    "navl1_damping": (("NAVL1_DAMPING", 1.0),),
}

_UNITS = {"turn_efficiency": "", "turn_speed_ratio": "", "plan_bank_fraction": "", "airspeed_m_s": "m/s", "wind_m_s": "m/s", "bank_max_deg": "deg", "min_turn_radius_m": "m",
          "vert_accel_m_s2": "m/s^2", "climb_rate_m_s": "m/s", "sink_rate_m_s": "m/s",
          "navl1_period_s": "s", "navl1_damping": ""}


@dataclass(frozen=True)
class Limits:
    """What the aircraft can fly. Validated at construction.

    Parameters
    ----------
    airspeed_m_s : float
        Cruise airspeed (> 0).
    wind_m_s : float
        Wind speed to allow for (>= 0); turns are bounded at ground speed airspeed + wind.
    bank_max_deg : float
        Bank limit, in (0, 89].
    min_turn_radius_m : float or None
        When given (> 0), the horizontal bound is 1/min_turn_radius_m; it overrides the bank
        limit and the wind.
    vert_accel_m_s2 : float
        Vertical acceleration for pull-up/push-over (> 0).
    climb_rate_m_s, sink_rate_m_s : float
        Maximum climb and sink rates (> 0, below the airspeed).
    navl1_period_s, navl1_damping : float
        ArduPlane's L1 guidance, NAVL1_PERIOD (> 0) and NAVL1_DAMPING (in (0, 2]); they set
        the guidance lead (:attr:`guidance_lead_m`) written into the dense waypoints.
    turn_efficiency, turn_speed_ratio, plan_bank_fraction : float
        The airframe (:class:`uavspline.flight.airframe.Airframe`, :meth:`with_airframe`): the share
        of the coordinated turn rate it realises at the ground speed it flies, that ground speed
        over the airspeed in a turn, and the planned bank over ``bank_max_deg``. 1, 1, 1 (the
        default) is the ideal airframe of the formulas; the CLI plans with a fitted or the
        default airframe.
    sources : mapping, optional
        Where each value came from ("argument", "default", "param AIRSPEED_CRUISE", ...);
        filled in for fields it does not name. Not compared.

    Raises
    ------
    InputError
        Naming the value, where it came from, and the limit it breaks.
    """

    airspeed_m_s: float
    wind_m_s: float = 0.0
    bank_max_deg: float = 45.0
    min_turn_radius_m: float | None = None
    vert_accel_m_s2: float = 7.0
    climb_rate_m_s: float = 5.0
    sink_rate_m_s: float = 5.0
    navl1_period_s: float = 17.0
    navl1_damping: float = 0.75
    turn_efficiency: float = 1.0
    turn_speed_ratio: float = 1.0
    plan_bank_fraction: float = 1.0
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        sources = dict(self.sources)
        for f in fields(self):
            if f.name == "sources":
                continue
            v = getattr(self, f.name)
            if f.name not in sources:
                sources[f.name] = "default" if f.default is not MISSING and v == f.default else "argument"
            if v is None and f.name == "min_turn_radius_m":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise InputError(f"{self._label(f.name, v, sources)} must be a finite number")
            object.__setattr__(self, f.name, float(v))
        object.__setattr__(self, "sources", sources)

        def check(name: str, ok: bool, rule: str) -> None:
            if not ok:
                raise InputError(f"{self._label(name, getattr(self, name), sources)} {rule}")

        check("airspeed_m_s", self.airspeed_m_s > 0.0, "must be > 0")
        check("wind_m_s", self.wind_m_s >= 0.0, "must be >= 0")
        check("bank_max_deg", 0.0 < self.bank_max_deg <= 89.0, "must be in (0, 89] degrees")
        if self.min_turn_radius_m is not None:
            check("min_turn_radius_m", self.min_turn_radius_m > 0.0, "must be > 0")
        check("vert_accel_m_s2", self.vert_accel_m_s2 > 0.0, "must be > 0")
        for name in ("climb_rate_m_s", "sink_rate_m_s"):
            check(name, 0.0 < getattr(self, name) < self.airspeed_m_s,
                  f"must be > 0 and below the airspeed ({self.airspeed_m_s:g} m/s)")
        check("navl1_period_s", 0.0 < self.navl1_period_s <= 100.0, "must be in (0, 100] s")
        check("navl1_damping", 0.0 < self.navl1_damping <= 2.0, "must be in (0, 2]")
        check("turn_efficiency", 0.2 <= self.turn_efficiency <= 1.5, "must be in [0.2, 1.5]")
        check("turn_speed_ratio", 0.5 <= self.turn_speed_ratio <= 2.0, "must be in [0.5, 2]")
        check("plan_bank_fraction", 0.1 <= self.plan_bank_fraction <= 1.0, "must be in [0.1, 1]")

    @staticmethod
    def _label(name: str, v: Any, sources: Mapping[str, str]) -> str:
        src = sources.get(name, "argument")
        return f"{name} = {v!r}" + ("" if src == "argument" else f" (from {src})")

    # --- the bounds ----------------------------------------------------------------------------
    @property
    def ground_speed_m_s(self) -> float:
        """Worst-case ground speed in a turn: airspeed + wind."""
        return self.airspeed_m_s + self.wind_m_s

    @property
    def turn_ground_speed_m_s(self) -> float:
        """Worst-case ground speed the airframe flies a turn at: ``turn_speed_ratio`` × airspeed
        + wind (the true airspeed, and the autopilot's speed changes in a turn, plus the wind)."""
        return self.turn_speed_ratio * self.airspeed_m_s + self.wind_m_s

    @property
    def plan_bank_deg(self) -> float:
        """Bank the path is planned for: ``plan_bank_fraction`` × ``bank_max_deg``."""
        return self.plan_bank_fraction * self.bank_max_deg

    @property
    def k_h_1_m(self) -> float:
        """Horizontal curvature bound, 1/m: ``turn_efficiency``·g·tan(plan bank)/(turn ground
        speed)², or 1/min_turn_radius_m (the ideal airframe: g·tan(bank)/(airspeed + wind)²)."""
        if self.min_turn_radius_m is not None:
            return 1.0 / self.min_turn_radius_m
        return (self.turn_efficiency * G_M_S2 * math.tan(math.radians(self.plan_bank_deg))
                / self.turn_ground_speed_m_s ** 2)

    @property
    def turn_radius_source(self) -> str:
        """One line: how the planning radius was found and where its numbers came from."""
        if self.min_turn_radius_m is not None:
            return (f"min_turn_radius_m ({self.sources.get('min_turn_radius_m', 'argument')}), which "
                    "overrides the bank limit and the airframe")
        ideal = (self.turn_efficiency, self.turn_speed_ratio) == (1.0, 1.0)
        air = "ideal airframe (coordinated turn)" if ideal else \
            f"airframe {self.sources.get('turn_efficiency', 'argument')}"
        return (f"{self.plan_bank_deg:.1f} deg bank ({self.plan_bank_fraction:g} x {self.bank_max_deg:g} deg, "
                f"{self.sources.get('bank_max_deg', 'argument')}) at {self.turn_ground_speed_m_s:.1f} m/s, "
                f"turn efficiency {self.turn_efficiency:.3f}; {air}")

    def with_airframe(self, airframe) -> "Limits":
        """These limits planned for ``airframe`` (:class:`uavspline.flight.airframe.Airframe`)."""
        from dataclasses import replace

        sources = dict(self.sources)
        for name in ("turn_efficiency", "turn_speed_ratio", "plan_bank_fraction"):
            sources[name] = airframe.source
        return replace(self, turn_efficiency=airframe.turn_efficiency,
                       turn_speed_ratio=airframe.turn_speed_ratio,
                       plan_bank_fraction=airframe.plan_bank_fraction, sources=sources)

    @property
    def turn_radius_m(self) -> float:
        """Tightest turn radius the horizontal bound allows, metres."""
        return 1.0 / self.k_h_1_m

    @property
    def k_v_1_m(self) -> float:
        """Vertical curvature bound, 1/m: vert_accel/airspeed²."""
        return self.vert_accel_m_s2 / self.airspeed_m_s ** 2

    @property
    def l1_distance_m(self) -> float:
        """Look-ahead of ArduPlane's L1 guidance at cruise: damping · period · airspeed / pi."""
        return self.navl1_damping * self.navl1_period_s * self.airspeed_m_s / math.pi

    @property
    def guidance_lead_m(self) -> float:
        """How far ahead of the aircraft the active dense leg should be, metres.

        L1 steers onto the current straight leg and has no curvature feed-forward: on a chain
        of dense waypoints along an arc it only turns once it is outside the leg, and settles
        outside the arc by about ``(sqrt(R^2 + 4 L1^2/K) - R) / 2`` (K = 4 damping^2; 24 m at
        R = 85 m with the default period). When the leg it tracks is a chord ``a`` ahead
        instead (the dense waypoints' acceptance radius is ``a``: each completes ``a`` before
        the aircraft gets there), the heading error to that chord supplies the turn. On the
        arc, the lateral demand ``K V^2/L1 · sin(Nu1 + Nu2)`` with ``Nu2 = a/R`` and
        cross-track ``-a^2/(2R)``, of which the airframe makes ``turn_efficiency`` (eta),
        equals ``V^2/R`` when ``x - x^2/2 = 1/(K eta)``, ``x = a/L1`` (to first order in
        ``a/R``, so for every radius): ``a = L1 (1 - sqrt(1 - 2/(K eta)))``, 0.67 L1 for an
        ideal airframe at the default damping. When ``K eta <= 2`` there is no root, and the
        lead that supplies the most turn is the maximum of ``x - x^2/2``: ``a = L1``; the
        placement of the dense waypoints (:mod:`uavspline.geometry.placement`) makes up the
        rest. The ArduPlane SITL plane model (eta 0.74, K 2.25) is such an airframe: flown
        there with ``process`` (NAVL1_PERIOD 15, 22 m/s), the lead L1 instead of 0.67 L1 took
        the tracking p95 from 14.3 to 10.8 m (flaps), 14.0 to 12.8 m (survey-short-lanes),
        13.9 to 11.8 m (CMAC-grid), 10.7 to 9.8 m (circuit-sharp) and 5.3 to 4.9 m
        (climb-steps), and the roll peaks from 40.8-41.0 to 39.6-40.2 degrees; 1.35 L1
        rolled to 46 degrees.
        """
        K = 4.0 * self.navl1_damping ** 2 * self.turn_efficiency
        x = 1.0 - math.sqrt(1.0 - 2.0 / K) if K > 2.0 else 1.0
        return x * self.l1_distance_m

    @property
    def climb_angle_max_deg(self) -> float:
        """Steepest sustained climb, degrees: asin(climb_rate/airspeed)."""
        return math.degrees(math.asin(self.climb_rate_m_s / self.airspeed_m_s))

    @property
    def sink_angle_max_deg(self) -> float:
        """Steepest sustained descent (positive), degrees: asin(sink_rate/airspeed)."""
        return math.degrees(math.asin(self.sink_rate_m_s / self.airspeed_m_s))

    # --- construction from autopilot parameters --------------------------------------------------
    @classmethod
    def from_params(cls, params: Mapping[str, float], **overrides: Any) -> "Limits":
        """Limits from ArduPlane or PX4 parameters, overridden by arguments.

        For each field the first of: a non-None keyword argument ("argument"); the first
        parameter of :data:`PARAM_NAMES` present ("param AIRSPEED_CRUISE", "param
        LIM_ROLL_CD/100", ...); the default ("default").

        Parameters
        ----------
        params : mapping
            Parameter name (case-insensitive) to value, e.g. from :func:`read_param_file`.
        **overrides
            Any Limits field; None means "not given".

        Raises
        ------
        InputError
            Unknown override name, no airspeed anywhere, or a value out of range.
        """
        names = {f.name for f in fields(cls)} - {"sources"}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise InputError(f"unknown limit {unknown[0]!r}; expected one of {', '.join(sorted(names))}")
        upper = {str(k).upper(): v for k, v in params.items()}
        values: dict[str, Any] = {}
        sources: dict[str, str] = {}
        for name in sorted(names):
            if overrides.get(name) is not None:
                values[name], sources[name] = overrides[name], "argument"
                continue
            for pname, scale in PARAM_NAMES.get(name, ()):
                if pname in upper:
                    try:
                        values[name] = float(upper[pname]) * scale
                    except (TypeError, ValueError):
                        raise InputError(f"parameter {pname} = {upper[pname]!r} is not a number") from None
                    sources[name] = f"param {pname}" + ("" if scale == 1.0 else f"/{round(1 / scale):d}")
                    break
        if "airspeed_m_s" not in values:
            raise InputError("airspeed unknown: give it as an argument (--airspeed) or in a parameter file "
                             "(AIRSPEED_CRUISE, TRIM_ARSPD_CM or FW_AIRSPD_TRIM)")
        return cls(**values, sources=sources)

    def to_dict(self) -> dict:
        """Values, the bounds they imply and their sources (for reports)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "sources"}
        d.update(k_h_1_m=self.k_h_1_m, turn_radius_m=self.turn_radius_m, k_v_1_m=self.k_v_1_m,
                 climb_angle_max_deg=self.climb_angle_max_deg, sink_angle_max_deg=self.sink_angle_max_deg,
                 l1_distance_m=self.l1_distance_m, guidance_lead_m=self.guidance_lead_m,
                 plan_bank_deg=self.plan_bank_deg, turn_ground_speed_m_s=self.turn_ground_speed_m_s,
                 turn_radius_source=self.turn_radius_source, sources=dict(self.sources))
        return d

    def describe(self) -> list[str]:
        """One line per value with its unit and source, then the bounds (for the CLI to print)."""
        out = []
        airframe = ("turn_efficiency", "turn_speed_ratio", "plan_bank_fraction")
        for f in fields(self):
            if f.name == "sources" or f.name in airframe:
                continue
            v = getattr(self, f.name)
            if v is None:
                continue
            out.append(f"{f.name:<18} {v:g} {_UNITS[f.name]} ({self.sources.get(f.name, 'argument')})")
        out.append(f"airframe           turn efficiency {self.turn_efficiency:.3f}, speed ratio "
                   f"{self.turn_speed_ratio:.3f}, planned bank {self.plan_bank_fraction:g} x bank_max "
                   f"({self.sources.get('turn_efficiency', 'argument')})")
        out.append(f"planning radius    {self.turn_radius_m:.1f} m (k_h {self.k_h_1_m:.5g} 1/m): "
                   f"{self.turn_radius_source}")
        out.append(f"vertical bound     k_v {self.k_v_1_m:.5g} 1/m (radius {1 / self.k_v_1_m:.1f} m)")
        out.append(f"climb/sink angles  {self.climb_angle_max_deg:.1f} / {self.sink_angle_max_deg:.1f} deg")
        out.append(f"guidance lead      {self.guidance_lead_m:.1f} m (L1 distance {self.l1_distance_m:.1f} m; "
                   "the dense waypoints' acceptance radius, ArduPilot missions)")
        return out


_PARAM_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}")
_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf)", re.IGNORECASE)


def parse_params(text: str, path: str | None = None) -> dict[str, float]:
    """Parse an autopilot parameter file.

    Understood, line by line (``#`` starts a comment, blank lines are skipped):

    - Mission Planner: ``NAME,VALUE``
    - MAVProxy / ArduPilot defaults files: ``NAME VALUE`` (spaces or tabs)
    - QGroundControl: ``SYSID COMPID NAME VALUE TYPE`` (tab-separated)

    A name given twice keeps the last value, as loading the file onto a vehicle would.

    Raises
    ------
    ParamFormatError
        With the path and the 1-based line.
    """
    path = None if path is None else str(path)
    out: dict[str, float] = {}
    for lineno, raw in enumerate(text.split("\n"), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        toks = [t for t in re.split(r"[,\s]+", line) if t]
        if len(toks) == 5 and toks[0].isdigit() and toks[1].isdigit():
            toks = toks[2:4]  # QGC: sysid, compid, name, value, type
        if len(toks) != 2:
            raise ParamFormatError(f"expected 'NAME,VALUE' or 'NAME VALUE', got {len(toks)} fields: {line[:60]!r}",
                                   path=path, line=lineno)
        name, value = toks
        if not _PARAM_NAME.fullmatch(name):
            raise ParamFormatError(f"not a parameter name: {name!r}", path=path, line=lineno)
        if not _NUMBER.fullmatch(value):
            raise ParamFormatError(f"value of {name} is not a number: {value!r}", path=path, line=lineno)
        out[name.upper()] = float(value)
    if not out:
        raise ParamFormatError("no parameters in file", path=path, line=1)
    return out


def read_param_file(path: str | os.PathLike) -> dict[str, float]:
    """Read a ``.param``/``.parm`` file (see :func:`parse_params`) into ``{NAME: value}``."""
    return parse_params(read_text(path, error=ParamFormatError), path=str(path))


__all__ = ["G_M_S2", "Limits", "PARAM_NAMES", "parse_params", "read_param_file"]
