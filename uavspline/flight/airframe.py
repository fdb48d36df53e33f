"""The airframe's real turn rate, learnt from its own flight logs.

A coordinated level turn at bank φ and speed V has the heading rate ``g·tan(φ)/V``. Real
airframes (and ArduPilot's SITL ``plane`` model) turn slower: sideslip, the altitude kept with
pitch, the roll controller's own lag. Measured on ``sitl_logs/`` (ArduPlane SITL, ROLL_LIMIT_DEG
45, AIRSPEED_CRUISE 22): the aircraft turns at 0.74 of that rate at the ground speed it flies
(23.8 m/s in the turns: the true airspeed, 1.08 × the cruise airspeed), so a 45° bank gives a
78 m radius where the formula promises 49 m. Planned at the cruise airspeed the two factors
combine to ``turn_factor = 0.74 / 1.08² = 0.63`` of ``g·tan(φ)/V_cruise``.

:class:`Airframe` holds the two factors and where they came from; :func:`fit_airframe` fits
them on the steady turns of ``.tlog`` flight logs; :func:`read_airframe` / :func:`write_airframe`
keep them in a small JSON file that ``smooth`` / ``process`` / ``check`` read (``--airframe``).
An airframe without a log gets :data:`DEFAULT_AIRFRAME`, the factors measured here.

Planning margin: the planner turns at ``plan_bank_fraction`` × ROLL_LIMIT_DEG (0.8: 36° of 45°),
so the guidance keeps room for its corrections and the flown roll stays at or under
0.9 × ROLL_LIMIT_DEG (measured in SITL: ``docs/flight.md``).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from uavspline.errors import InputError, MissionFormatError

G_M_S2 = 9.80665
#: File format tag of an airframe file.
FORMAT = "uavspline-airframe"
FORMAT_VERSION = 1
#: Planned bank as a fraction of the roll limit (see the module docstring).
PLAN_BANK_FRACTION = 0.8
#: The flown roll the planning margin is for, as a fraction of the roll limit.
FLOWN_ROLL_FRACTION_MAX = 0.9

#: Steady-turn detection: roll at least this much, varying by less than STEADY_ROLL_SPAN_DEG
#: over a window of +-STEADY_HALF_WINDOW_S, for at least MIN_TURN_S.
STEADY_ROLL_MIN_DEG = 8.0
STEADY_ROLL_SPAN_DEG = 3.0
STEADY_HALF_WINDOW_S = 1.5
MIN_TURN_S = 3.0
#: A fit needs at least this much steady turning in total.
MIN_FIT_TURN_S = 10.0


class AirframeFileError(MissionFormatError):
    """An airframe file (``--airframe``) is malformed; the path (and the field) named."""

    exit_code = 8


@dataclass(frozen=True)
class Airframe:
    """How the airframe really turns.

    Attributes
    ----------
    turn_efficiency : float
        Heading rate flown over ``g·tan(roll)/V`` at the ground speed V flown (1 = ideal).
    turn_speed_ratio : float
        Ground speed flown in steady turns over the cruise airspeed asked for (no wind): the
        true airspeed and the autopilot's own speed changes in a turn.
    plan_bank_fraction : float
        Bank the planner uses, as a fraction of the roll limit.
    source : str
        Where the numbers came from (printed next to the planning radius).
    fit : dict
        The fit's details (logs, turns, samples, residuals), empty for the default.
    """

    turn_efficiency: float
    turn_speed_ratio: float = 1.0
    plan_bank_fraction: float = PLAN_BANK_FRACTION
    source: str = "argument"
    fit: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        for name, lo, hi in (("turn_efficiency", 0.2, 1.5), ("turn_speed_ratio", 0.5, 2.0),
                             ("plan_bank_fraction", 0.1, 1.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise InputError(f"airframe {name} = {v!r} ({self.source}) must be in [{lo:g}, {hi:g}]")
            object.__setattr__(self, name, float(v))

    @property
    def turn_factor(self) -> float:
        """Heading rate over ``g·tan(roll)/V_cruise`` at the cruise airspeed:
        ``turn_efficiency / turn_speed_ratio²`` (what the planner's radius formula needs)."""
        return self.turn_efficiency / self.turn_speed_ratio ** 2

    def radius_m(self, airspeed_m_s: float, roll_deg: float, wind_m_s: float = 0.0) -> float:
        """Radius the airframe turns at a steady roll, ground speed ``ratio·airspeed + wind``."""
        v = self.turn_speed_ratio * airspeed_m_s + wind_m_s
        return v * v / (self.turn_efficiency * G_M_S2 * math.tan(math.radians(roll_deg)))

    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": FORMAT_VERSION,
                "turn_efficiency": self.turn_efficiency, "turn_speed_ratio": self.turn_speed_ratio,
                "turn_factor": self.turn_factor, "plan_bank_fraction": self.plan_bank_fraction,
                "source": self.source, "fit": dict(self.fit)}


#: No log: the factors measured on ArduPilot's SITL ``plane`` model (``sitl_logs/``, 2,600
#: samples of steady turns at 10-50° of roll; both logs agree to 0.003), a conservative
#: stand-in for a small fixed wing (an ideal airframe has 1 and 1).
DEFAULT_AIRFRAME = Airframe(turn_efficiency=0.74, turn_speed_ratio=1.08,
                            source="default: ArduPlane SITL plane model (sitl_logs/), no log of this airframe")


@dataclass(frozen=True)
class TurnSamples:
    """Steady-turn samples of one log (arrays of equal length)."""

    t_s: np.ndarray
    roll_rad: np.ndarray
    ground_speed_m_s: np.ndarray
    course_rate_rad_s: np.ndarray
    segment: np.ndarray  # index of the steady turn each sample belongs to
    turns: int
    roll_limit_deg: float | None
    roll_max_deg: float


def _window_span(x: np.ndarray, t: np.ndarray, half_s: float) -> np.ndarray:
    """max - min of x over [t - half_s, t + half_s] for every sample (x sorted by t)."""
    lo = np.searchsorted(t, t - half_s, side="left")
    hi = np.searchsorted(t, t + half_s, side="right")
    # windows hold a few dozen samples at 10 Hz: one vectorised pass per offset in the window
    width = int((hi - lo).max()) if x.size else 0
    mx = np.full(x.size, -np.inf)
    mn = np.full(x.size, np.inf)
    for k in range(width):
        j = lo + k
        ok = j < hi
        jj = np.minimum(j, x.size - 1)
        mx = np.where(ok, np.maximum(mx, x[jj]), mx)
        mn = np.where(ok, np.minimum(mn, x[jj]), mn)
    return mx - mn


def turn_samples(log) -> TurnSamples:
    """The steady-turn samples of a flight log (:class:`uavspline.mavlink.logs.FlightLog`).

    Course and ground speed from GLOBAL_POSITION_INT's velocity, roll from ATTITUDE
    (interpolated to the position samples). A sample is in a steady turn when its roll is at
    least :data:`STEADY_ROLL_MIN_DEG` and spans less than :data:`STEADY_ROLL_SPAN_DEG` over
    ±:data:`STEADY_HALF_WINDOW_S`, in a stretch of at least :data:`MIN_TURN_S`.
    """
    tr, at = log.track, log.attitude
    limit = log.params.get("ROLL_LIMIT_DEG") if hasattr(log, "params") else None
    if limit is None and hasattr(log, "params") and "LIM_ROLL_CD" in log.params:
        limit = log.params["LIM_ROLL_CD"] / 100.0
    empty = TurnSamples(*(np.zeros(0),) * 4, np.zeros(0, int), 0, limit, 0.0)
    if len(tr.t_s) < 10 or len(at.t_s) < 10:
        return empty
    t = np.asarray(tr.t_s, float)
    keep = np.concatenate([[True], np.diff(t) > 0])
    t = t[keep]
    vn, ve = np.asarray(tr.vn_m_s)[keep], np.asarray(tr.ve_m_s)[keep]
    v = np.hypot(vn, ve)
    chi = np.unwrap(np.arctan2(ve, vn))
    # course rate over +-0.5 s (GPS velocity is quantised to 1 cm/s: a one-sample difference is noisy)
    lo = np.searchsorted(t, t - 0.5)
    hi = np.minimum(np.searchsorted(t, t + 0.5, side="right") - 1, t.size - 1)
    dt = t[hi] - t[lo]
    rate = np.divide(chi[hi] - chi[lo], dt, out=np.zeros_like(dt), where=dt > 0)
    roll = np.interp(t, np.asarray(at.t_s, float), np.asarray(at.roll_rad, float))
    span = _window_span(roll, t, STEADY_HALF_WINDOW_S)
    gap = np.concatenate([[np.inf], np.diff(t)])
    steady = ((np.abs(roll) >= math.radians(STEADY_ROLL_MIN_DEG)) &
              (span < math.radians(STEADY_ROLL_SPAN_DEG)) & (v > 5.0) & (dt > 0.5) &
              (np.sign(rate) == np.sign(roll)))
    # contiguous steady stretches (a gap in the data ends one)
    start = steady & ~np.concatenate([[False], steady[:-1]]) | (steady & (gap > 1.0))
    seg = np.cumsum(start) - 1
    seg = np.where(steady, seg, -1)
    good = np.zeros(t.size, bool)
    n_turns = 0
    final_seg = np.full(t.size, -1)
    for s in np.unique(seg[seg >= 0]):
        idx = np.nonzero(seg == s)[0]
        if t[idx[-1]] - t[idx[0]] >= MIN_TURN_S:
            good[idx] = True
            final_seg[idx] = n_turns
            n_turns += 1
    roll_max = float(np.degrees(np.max(np.abs(at.roll_rad)))) if len(at.t_s) else 0.0
    return TurnSamples(t[good], roll[good], v[good], rate[good], final_seg[good], n_turns,
                       None if limit is None else float(limit), roll_max)


def _cruise_airspeed(path: str, log) -> tuple[float | None, str]:
    """The cruise airspeed the log was flown at: AIRSPEED_CRUISE (TRIM_ARSPD_CM) when the log
    holds it, else the median VFR_HUD airspeed of the vehicle's flight (above 5 m/s)."""
    p = getattr(log, "params", {}) or {}
    if "AIRSPEED_CRUISE" in p:
        return float(p["AIRSPEED_CRUISE"]), "param AIRSPEED_CRUISE in the log"
    if "TRIM_ARSPD_CM" in p:
        return float(p["TRIM_ARSPD_CM"]) / 100.0, "param TRIM_ARSPD_CM in the log"
    from uavspline import logs as _logs

    try:
        data = Path(path).read_bytes()
        offs, ids, hdrs, plens, _, _ = _logs._scan(data)
        dec, _ = _logs._decode_all(data, offs, ids, hdrs, plens, [74])  # VFR_HUD
    except Exception:  # noqa: BLE001 - an unreadable VFR_HUD only means "no cruise estimate"
        return None, "none"
    d = dec.get(74)
    if d is None or not len(d):
        return None, "none"
    a = d.rec["airspeed"][(d.sysid != _logs.GCS_SYSID) & (d.rec["airspeed"] > 5.0)]
    if a.size < 10:
        return None, "none"
    return float(np.median(a)), "median VFR_HUD airspeed of the flight"


def fit_airframe(paths: Sequence[str | os.PathLike], airspeed_m_s: float | None = None,
                 plan_bank_fraction: float = PLAN_BANK_FRACTION) -> Airframe:
    """Fit the airframe's turn factors on the steady turns of flight logs.

    For every steady-turn sample (:func:`turn_samples`) the turn efficiency is
    ``V·χ'/(g·tan φ)`` (ground speed, course rate, roll; wind-free logs: with wind the ground
    track of a turn is not a circle, use logs flown in calm air). The fit is the median over all
    samples (robust to the entry and exit of a turn); ``turn_speed_ratio`` is the median ground
    speed in the turns over the cruise airspeed.

    Parameters
    ----------
    paths : ``.tlog`` files of the airframe flying (any mission with turns).
    airspeed_m_s : the cruise airspeed flown, when the logs do not hold AIRSPEED_CRUISE.
    plan_bank_fraction : written into the result (the planner's margin).

    Logs without steady turns are skipped (``fit["skipped"]`` says which).

    Raises
    ------
    InputError
        A log cannot be read, no log has steady turns, or no cruise airspeed is known.
    """
    from uavspline.mavlink.logs import read_tlog

    if not paths:
        raise InputError("fit_airframe needs at least one flight log")
    eta_all, v_all, roll_all, turns_all, per_log = [], [], [], [], []
    skipped: list[str] = []
    for path in paths:
        path = os.fspath(path)
        log = read_tlog(path)
        ts = turn_samples(log)
        turning_s = float(len(ts.t_s)) / 10.0 if len(ts.t_s) else 0.0
        if ts.turns == 0:
            skipped.append(f"{path}: no steady turns (>= {MIN_TURN_S:g} s at a steady roll of >= "
                           f"{STEADY_ROLL_MIN_DEG:g} deg)")
            continue
        if airspeed_m_s is not None:
            cruise, csrc = float(airspeed_m_s), "argument"
        else:
            cruise, csrc = _cruise_airspeed(path, log)
        if cruise is None or not cruise > 0:
            raise InputError(f"{path}: cruise airspeed unknown (no AIRSPEED_CRUISE and no VFR_HUD in "
                             "the log): give it (--airspeed)")
        eta = ts.ground_speed_m_s * ts.course_rate_rad_s / (G_M_S2 * np.tan(ts.roll_rad))
        eta_all.append(eta)
        v_all.append(ts.ground_speed_m_s / cruise)
        roll_all.append(np.abs(ts.roll_rad))
        turns_all.append(ts)
        per_log.append({"log": Path(path).name, "turns": ts.turns, "samples": int(eta.size),
                        "turn_efficiency": float(np.median(eta)),
                        "turn_speed_ratio": float(np.median(ts.ground_speed_m_s) / cruise),
                        "cruise_airspeed_m_s": cruise, "cruise_airspeed_source": csrc,
                        "roll_limit_deg": ts.roll_limit_deg, "roll_max_deg": ts.roll_max_deg,
                        "steady_turning_s": turning_s})
    if not eta_all:
        raise InputError(skipped[0] + (f" (and {len(skipped) - 1} more logs without)" if len(skipped) > 1 else ""))
    eta = np.concatenate(eta_all)
    ratio = np.concatenate(v_all)
    roll = np.concatenate(roll_all)
    total_s = sum(p["steady_turning_s"] for p in per_log)
    if total_s < MIN_FIT_TURN_S:
        raise InputError(f"only {total_s:.1f} s of steady turns in {len(paths)} log(s); the fit needs "
                         f">= {MIN_FIT_TURN_S:g} s")
    e_fit = float(np.median(eta))
    r_fit = float(np.median(ratio))
    # how well one factor predicts the radius flown, sample by sample
    v = np.concatenate([ts.ground_speed_m_s for ts in turns_all])
    rate = np.concatenate([ts.course_rate_rad_s for ts in turns_all])
    r_flown = v / np.abs(rate)
    r_pred = v * v / (e_fit * G_M_S2 * np.tan(roll))
    rel = np.abs(r_pred / r_flown - 1.0)
    bins = []
    for lo, hi in ((STEADY_ROLL_MIN_DEG, 20.0), (20.0, 35.0), (35.0, 90.0)):
        m = (np.degrees(roll) >= lo) & (np.degrees(roll) < hi)
        if m.sum() >= 5:
            bins.append({"roll_deg": [lo, hi], "samples": int(m.sum()),
                         "turn_efficiency": float(np.median(eta[m])),
                         "radius_m_median": float(np.median(r_flown[m]))})
    fit = {"logs": per_log, "samples": int(eta.size), "turns": sum(p["turns"] for p in per_log),
           "roll_range_deg": [float(np.degrees(roll.min())), float(np.degrees(roll.max()))],
           "turn_efficiency_p05_p95": [float(np.percentile(eta, 5)), float(np.percentile(eta, 95))],
           "radius_error_p50": float(np.median(rel)), "radius_error_p95": float(np.percentile(rel, 95)),
           "by_roll": bins, "skipped": skipped}
    names = ", ".join(p["log"] for p in per_log)
    return Airframe(turn_efficiency=e_fit, turn_speed_ratio=r_fit, plan_bank_fraction=plan_bank_fraction,
                    source=f"fitted on {names} ({fit['turns']} steady turns, {fit['samples']} samples)",
                    fit=fit)


def write_airframe(airframe: Airframe, path: str | os.PathLike) -> None:
    """Write an airframe file (JSON), through a temporary file renamed into place."""
    from uavspline.mission.formats._io import atomic_write_text

    atomic_write_text(path, json.dumps(airframe.to_dict(), indent=1, allow_nan=False) + "\n")


def read_airframe(path: str | os.PathLike) -> Airframe:
    """Read an airframe file written by :func:`write_airframe` (``uavspline limits``).

    Raises
    ------
    AirframeFileError
        Not readable, not JSON, not an airframe file, or a field missing or out of range.
    """
    p = os.fspath(path)
    try:
        text = Path(p).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise AirframeFileError(f"cannot read airframe file: {getattr(exc, 'strerror', None) or exc}",
                                path=p) from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise AirframeFileError(f"not JSON: {exc.msg}", path=p, line=exc.lineno) from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise AirframeFileError(f"not an airframe file (no \"format\": \"{FORMAT}\"; write one with "
                                "'uavspline limits LOG.tlog -o FILE')", path=p)
    if d.get("version") != FORMAT_VERSION:
        raise AirframeFileError(f"airframe file version {d.get('version')!r}, this build reads "
                                f"{FORMAT_VERSION}", path=p)
    try:
        kw = {k: d[k] for k in ("turn_efficiency", "turn_speed_ratio", "plan_bank_fraction")}
    except KeyError as exc:
        raise AirframeFileError(f"field {exc.args[0]!r} missing", path=p) from None
    src = str(d.get("source", ""))
    try:
        return Airframe(**kw, source=f"airframe file {p}" + (f": {src}" if src else ""),
                        fit=d.get("fit") or {})
    except InputError as exc:
        raise AirframeFileError(str(exc), path=p) from None


__all__ = ["Airframe", "AirframeFileError", "DEFAULT_AIRFRAME", "PLAN_BANK_FRACTION", "TurnSamples",
           "fit_airframe", "read_airframe", "turn_samples", "write_airframe"]
