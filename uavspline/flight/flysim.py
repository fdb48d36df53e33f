"""Flyability simulator: a kinematic fixed-wing flying a mission with ArduPlane's guidance.

A test instrument, validated against real ArduPlane SITL flights (``tests/test_flysim.py``):
it answers "how would this mission actually be flown" fast enough to use in CI, and produces a
flight that :func:`uavspline.flight.score.score_flight` scores exactly like a telemetry log.

Model
-----
* Point mass at constant true airspeed ``V = airspeed_m_s * eas2tas`` plus a constant wind;
  heading rate of a coordinated turn ``psi' = g tan(phi) / V``.
* Bank ``phi`` follows the guidance's demand through a first-order lag (``roll_tau_s``) under a
  roll-rate limit, the demand capped at ``roll_limit_deg``.
* Guidance: ArduPlane's L1 controller (``AP_L1_Control::update_waypoint``): L1 distance
  ``(1/pi) * NAVL1_DAMPING * NAVL1_PERIOD * groundspeed``, ``K_L1 = 4 * damping^2``, the
  capture-angle limit (sin Nu1 <= 0.7071), the "behind A" and "past B by 3 s" cases, the
  cross-track integrator and the indecision guard; lateral demand
  ``a = K_L1 V^2 / L1 * sin(Nu)``, bank ``atan(a / g)``.
* Waypoint switching as in ArduPlane's ``verify_nav_wp``: done inside the acceptance distance
  ``min(WP_RADIUS * eas2tas^2, L1 distance)`` scaled by ``turn_angle / 90`` below 90 degrees
  (turn angle to the next leg, following DO_JUMPs; the item's param2 overrides), or when
  crossing the finish line through the waypoint perpendicular to the leg. A leg that starts
  past its finish line starts from the current position. After a takeoff the first leg is flown
  direct (no cross-tracking), as ArduPlane does.
* Altitude: target linear between the leg's end altitudes along the leg, tracked with a time
  constant and climb / sink rate limits (TECS_CLMB_MAX / TECS_SINK_MAX).
* Mission logic: NAV_TAKEOFF (straight climb on the initial heading to its altitude), positioned
  nav items flown as waypoints (loiters are passed through, not loitered), NAV_LAND (flown to,
  ends the flight), NAV_VTOL_TAKEOFF (a quadplane: vertical climb where it is, its lat/lon
  ignored as ArduPlane does, then direct to the next waypoint), NAV_VTOL_LAND (flown to as a
  waypoint, then a vertical descent on the spot; the mission goes on after it), NAV_RETURN_TO_LAUNCH (to home, ends), DO_JUMP with repeat counts (-1 =
  forever), DO_CHANGE_SPEED (its speed becomes the airspeed); every other DO_/CONDITION_ item
  is passed. The flight ends when the mission ends or
  at ``max_time_s``.

Pure numerics: a mission and parameters in, arrays out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from uavspline.errors import InputError
from uavspline.mavlink.logs import Attitude, MissionProgress, NavOutput, ReadReport, Track
from uavspline.mission.model import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    FRAME_ALT_REFERENCE,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_VTOL_LAND,
    NAV_VTOL_TAKEOFF,
    Mission,
)

#: Vertical speed of a quadplane's VTOL climb and descent (ArduPlane Q_WP_SPEED_UP /
#: Q_WP_SPEED_DN are 2.5 / 1.5 m/s by default).
VTOL_CLIMB_M_S = 2.5
VTOL_SINK_M_S = 1.5

G = 9.80665
#: ArduPilot's SITL ``plane`` model, fitted on its own flights (:meth:`FlyParams.arduplane_sitl`):
#: turn rate as a fraction of g tan(bank) / V at the ground speed flown, and that ground speed
#: over the cruise airspeed (:data:`uavspline.flight.airframe.DEFAULT_AIRFRAME`).
SITL_PLANE_TURN_EFFICIENCY = 0.74
SITL_PLANE_SPEED_RATIO = 1.08
#: What :meth:`FlyParams.arduplane_sitl` was fitted to (printed by ``fly --sitl``).
SITL_FIT_NOTE = ("fitted to ArduPlane SITL (plane model): turn efficiency 0.74 and ground speed 1.08 x "
                 "cruise from the 2,342 steady-turn samples of sitl_logs/ (uavspline limits); dense circles "
                 "of 70-130 m flown within 1 m of SITL's radius (benchmarks/bench_model_vs_sitl.py)")
#: ArduPilot clips the L1 cross-track integrator here (AP_L1_Control::update_waypoint).
XTRACK_I_MAX = 0.1


@dataclass(frozen=True)
class FlyParams:
    """Aircraft and autopilot parameters (ArduPlane names in brackets).

    Attributes
    ----------
    airspeed_m_s : cruise airspeed, EAS [AIRSPEED_CRUISE].
    eas2tas : true / equivalent airspeed; None = ISA at the mission's altitude AMSL.
    roll_limit_deg : bank limit [ROLL_LIMIT_DEG].
    roll_rate_max_deg_s : roll-rate limit of the bank response.
    roll_tau_s : time constant of the bank response to the demand.
    turn_efficiency : fraction of the coordinated turn rate ``g tan(phi) / V`` the airframe
        realises (1 = ideal). ArduPilot's SITL ``plane`` model turns at about 0.74 of it
        (measured on ``sitl_logs/``: sideslip, altitude loss in the turn).
    wp_radius_m : [WP_RADIUS].
    navl1_period_s, navl1_damping, navl1_xtrack_i : [NAVL1_PERIOD, NAVL1_DAMPING, NAVL1_XTRACK_I].
    wind_e_m_s, wind_n_m_s : wind the air moves with (towards east / north).
    climb_max_m_s, sink_max_m_s : [TECS_CLMB_MAX, TECS_SINK_MAX].
    alt_tau_s : time constant of the altitude response.
    takeoff_pitch_deg : climb angle of a takeoff (the item's param1 when > 0).
    dt_s : integration step of the airframe.
    nav_hz : rate of the guidance and the waypoint logic (ArduPlane: 10 Hz, at most one
        waypoint completed per update).
    sample_hz : rate of the recorded track / attitude (SITL streams at 10 Hz).
    max_time_s : the flight stops here (missions with DO_JUMP forever).
    """

    airspeed_m_s: float = 22.0
    eas2tas: float | None = None
    roll_limit_deg: float = 45.0
    roll_rate_max_deg_s: float = 90.0
    roll_tau_s: float = 0.4
    turn_efficiency: float = 1.0
    wp_radius_m: float = 90.0
    navl1_period_s: float = 17.0
    navl1_damping: float = 0.75
    navl1_xtrack_i: float = 0.02
    wind_e_m_s: float = 0.0
    wind_n_m_s: float = 0.0
    climb_max_m_s: float = 5.0
    sink_max_m_s: float = 5.0
    alt_tau_s: float = 3.0
    takeoff_pitch_deg: float = 15.0
    dt_s: float = 0.05
    nav_hz: float = 10.0
    sample_hz: float = 10.0
    max_time_s: float = 3600.0

    def __post_init__(self):
        positive = ("airspeed_m_s", "roll_limit_deg", "turn_efficiency", "roll_rate_max_deg_s", "roll_tau_s",
                    "wp_radius_m", "navl1_period_s", "navl1_damping", "climb_max_m_s",
                    "sink_max_m_s", "alt_tau_s", "dt_s", "nav_hz", "sample_hz", "max_time_s")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a finite number > 0, got {v!r}")
        if not self.roll_limit_deg < 89:
            raise InputError(f"roll_limit_deg must be < 89, got {self.roll_limit_deg}")
        if self.eas2tas is not None and not (0.5 < self.eas2tas < 3):
            raise InputError(f"eas2tas must be in (0.5, 3), got {self.eas2tas}")
        for name in ("wind_e_m_s", "wind_n_m_s", "navl1_xtrack_i"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"{name} must be finite")
        if math.hypot(self.wind_e_m_s, self.wind_n_m_s) >= 0.8 * self.airspeed_m_s:
            raise InputError("wind must be below 80% of the airspeed")

    @classmethod
    def arduplane_sitl(cls, **overrides) -> "FlyParams":
        """Fitted to ArduPilot's SITL ``plane`` model (the airframe of ``sitl_logs/``).

        Two constants differ from the ideal airframe, both fitted on SITL's own flights
        (:func:`uavspline.flight.airframe.fit_airframe` on ``sitl_logs/``): it flies at 1.08 × the
        cruise airspeed over the ground (``eas2tas``; 23.8 m/s at AIRSPEED_CRUISE 22) and turns
        at 0.74 of ``g·tan(bank)/V`` there (``turn_efficiency``): 78 m at 45° of bank where a
        coordinated turn takes 57 m. With them the model flies SITL's dense circles (70-130 m,
        acceptance 20 and 52 m) within 1 m of SITL's radius (see :data:`SITL_FIT_NOTE`).
        """
        kw = {"turn_efficiency": SITL_PLANE_TURN_EFFICIENCY, "eas2tas": SITL_PLANE_SPEED_RATIO}
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def from_autopilot(cls, params: Mapping[str, float], **overrides) -> "FlyParams":
        """From ArduPlane parameters (new names, or the pre-4.5 ones), then ``overrides``.

        PX4's names for the same limits (FW_AIRSPD_TRIM, FW_R_LIM, FW_T_CLMB_MAX, FW_T_SINK_MAX)
        are read too, after ArduPlane's; the guidance stays ArduPlane's L1.
        """
        p = dict(params)
        kw = {}
        pick = [("airspeed_m_s", "AIRSPEED_CRUISE", 1.0), ("airspeed_m_s", "TRIM_ARSPD_CM", 0.01),
                ("airspeed_m_s", "FW_AIRSPD_TRIM", 1.0),
                ("roll_limit_deg", "ROLL_LIMIT_DEG", 1.0), ("roll_limit_deg", "LIM_ROLL_CD", 0.01),
                ("roll_limit_deg", "FW_R_LIM", 1.0),
                ("wp_radius_m", "WP_RADIUS", 1.0), ("navl1_period_s", "NAVL1_PERIOD", 1.0),
                ("navl1_damping", "NAVL1_DAMPING", 1.0), ("navl1_xtrack_i", "NAVL1_XTRACK_I", 1.0),
                ("climb_max_m_s", "TECS_CLMB_MAX", 1.0), ("climb_max_m_s", "FW_T_CLMB_MAX", 1.0),
                ("sink_max_m_s", "TECS_SINK_MAX", 1.0), ("sink_max_m_s", "FW_T_SINK_MAX", 1.0)]
        for attr, name, scale in pick:
            if name in p and attr not in kw:
                kw[attr] = float(p[name]) * scale
        kw.update(overrides)
        return cls(**kw)


@dataclass(frozen=True)
class FlyStart:
    """Where the simulated flight starts, when not at home on the runway.

    ``seq`` is the nav item being flown to; ``prev_seq`` the leg's start (None: the start
    position); ``crosstrack`` False flies the first leg direct, as after a takeoff.
    """

    east_m: float
    north_m: float
    alt_m: float  # above home
    heading_deg: float
    seq: int
    prev_seq: int | None = None
    crosstrack: bool = True
    bank_deg: float = 0.0


@dataclass(frozen=True, eq=False)
class SimFlight:
    """A simulated flight, shaped like :class:`uavspline.mavlink.logs.FlightLog` for scoring."""

    mission: Mission
    fly_params: FlyParams
    track: Track
    attitude: Attitude
    progress: MissionProgress
    nav: NavOutput
    en: np.ndarray = field(repr=False)  # (n, 2) track in the frame below
    frame_origin: tuple[float, float] = (0.0, 0.0)
    ended: str = ""
    path: str = "simulated flight"
    statustexts: tuple = ()
    transfers: tuple = ()
    param_history: tuple = ()
    report: ReadReport | None = None
    params_source: str = "model"

    @property
    def params(self) -> Mapping[str, float]:
        return MappingProxyType({"ROLL_LIMIT_DEG": self.fly_params.roll_limit_deg})

    def accepted_mission(self) -> Mission:
        return self.mission


def _isa_eas2tas(alt_amsl_m: float) -> float:
    rho_ratio = (1.0 - 2.25577e-5 * max(alt_amsl_m, 0.0)) ** 4.2559
    return 1.0 / math.sqrt(rho_ratio)


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def fly(mission: Mission, params: FlyParams | None = None, start: FlyStart | None = None,
        initial_heading_deg: float | None = None) -> SimFlight:
    """Fly a mission with the kinematic model.

    Parameters
    ----------
    mission : the mission (ArduPilot-style, item 0 = home, or PX4-style).
    params : aircraft / autopilot parameters; default :class:`FlyParams()`.
    start : start in the air at this state; default: at home, taking off if the mission
        begins with NAV_TAKEOFF, else at home at the first waypoint's altitude.
    initial_heading_deg : heading of a takeoff from home; default towards the first
        positioned nav item after the takeoff.

    Returns
    -------
    SimFlight

    Raises
    ------
    InputError
        When the mission has no positioned nav item, or a start seq is out of range.
    """
    from uavspline.mission.geo import LocalFrame

    p = params or FlyParams()
    items = mission.items
    n_items = len(items)
    home = mission.home
    positioned = [it for it in items if it.has_position and it is not home]
    if not positioned:
        raise InputError("mission has no positioned nav item to fly to")
    origin = home if (home is not None and home.has_position and
                      (home.lat_deg, home.lon_deg) != (0.0, 0.0)) else positioned[0]
    frame = LocalFrame(origin.lat_deg, origin.lon_deg)
    home_alt_amsl = home.alt_m if (home is not None and home.has_position) else 0.0

    # every item's position (north, east) and altitude above home
    NE = [(0.0, 0.0)] * n_items
    ALT = [0.0] * n_items
    has_pos = [False] * n_items
    for it in items:
        if it.has_position:
            e, n, _ = frame.geodetic_to_enu(it.lat_deg, it.lon_deg)
            NE[it.seq] = (float(n), float(e))
            has_pos[it.seq] = True
        ref = FRAME_ALT_REFERENCE.get(it.frame, "relative")
        ALT[it.seq] = it.alt_m - home_alt_amsl if ref == "amsl" else it.alt_m
    if home is not None:
        has_pos[0] = True
        NE[0] = (0.0, 0.0) if origin is home else NE[0]
        ALT[0] = 0.0

    eas2tas = p.eas2tas if p.eas2tas is not None else _isa_eas2tas(
        home_alt_amsl + float(np.median([ALT[it.seq] for it in positioned])))
    V = p.airspeed_m_s * eas2tas
    wn, we = p.wind_n_m_s, p.wind_e_m_s
    roll_lim = math.radians(p.roll_limit_deg)
    rate_lim = math.radians(p.roll_rate_max_deg_s)
    turn_k = p.turn_efficiency * G / V
    K_L1 = 4.0 * p.navl1_damping ** 2
    l1_factor = 0.3183099 * p.navl1_damping * p.navl1_period_s
    dt = p.dt_s
    sample_every = max(1, int(round(1.0 / (p.sample_hz * dt))))
    jump_left = {it.seq: int(it.param2) for it in items if it.command == DO_JUMP}

    # ---- mission sequencing ------------------------------------------------------------
    def next_nav(idx: int, consume: bool, execute: bool = False):
        """First nav item at or after idx, following DO_JUMPs; (seq or None). ``execute``: the
        mission really moves on, so the DO items passed take effect (DO_CHANGE_SPEED)."""
        nonlocal V, turn_k
        guard = 0
        while idx < n_items and guard < 4 * n_items + 8:
            guard += 1
            it = items[idx]
            if execute and it.command == DO_CHANGE_SPEED and it.param2 > 0:
                # param1 0/1 (air/ground speed): flown as the new airspeed; -1 / 0 = no change
                V = float(it.param2) * eas2tas
                turn_k = p.turn_efficiency * G / V
            if it.command == DO_JUMP:
                tgt = int(it.param1)
                left = jump_left[idx]
                if left != 0 and 0 <= tgt < n_items:
                    if consume and left > 0:
                        jump_left[idx] = left - 1
                    idx = tgt
                    continue
                idx += 1
                continue
            if it.is_nav and not (home is not None and it.seq == 0):
                return idx
            idx += 1
        return None

    def turn_angle_deg(prev_ne, cur_idx):
        """Turn at cur_idx onto the next positioned leg (peek, no jump consumed)."""
        saved = dict(jump_left)
        nxt = next_nav(cur_idx + 1, consume=True)
        # skip nav items without a position, like ArduPilot's get_next_ground_course
        while nxt is not None and not has_pos[nxt]:
            nxt = next_nav(nxt + 1, consume=True)
        jump_left.clear()
        jump_left.update(saved)
        if nxt is None:
            return 90.0
        a = NE[cur_idx]
        b = NE[nxt]
        if (b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 < 1e-6:
            return 90.0
        crs1 = math.atan2(a[1] - prev_ne[1], a[0] - prev_ne[0])
        crs2 = math.atan2(b[1] - a[1], b[0] - a[0])
        return abs(math.degrees(_wrap_pi(crs2 - crs1)))

    # ---- state -------------------------------------------------------------------------
    if start is not None:
        if not (0 <= start.seq < n_items):
            raise InputError(f"start seq {start.seq} is outside the mission (0..{n_items - 1})")
        pn, pe, h = start.north_m, start.east_m, start.alt_m
        psi = math.radians(start.heading_deg)
        phi = math.radians(start.bank_deg)
        cur = start.seq
        if start.prev_seq is not None and has_pos[start.prev_seq]:
            prev_ne, prev_alt = NE[start.prev_seq], ALT[start.prev_seq]
        else:
            prev_ne, prev_alt = (pn, pe), h
        crosstrack = start.crosstrack
        taking_off = False
    else:
        first = next_nav(0, consume=True, execute=True)
        pn, pe = NE[0] if home is not None else NE[positioned[0].seq]
        phi = 0.0
        after = first
        if first is not None and items[first].command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF):
            after = next_nav(first + 1, consume=False)
        tgt = next((s for s in range(after or 0, n_items) if has_pos[s] and s != 0), None)
        if initial_heading_deg is not None:
            psi = math.radians(initial_heading_deg)
        elif tgt is not None:
            psi = math.atan2(NE[tgt][1] - pe, NE[tgt][0] - pn)
        else:
            psi = 0.0
        cur = first
        taking_off = first is not None and items[first].command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF)
        h = 0.0 if taking_off else (ALT[tgt] if tgt is not None else 0.0)
        if taking_off and items[first].command == NAV_VTOL_TAKEOFF:
            taking_off = False  # a vertical climb: the hover state below
        prev_ne, prev_alt = (pn, pe), h
        crosstrack = not taking_off

    # recorded samples
    rec_t, rec_n, rec_e, rec_h, rec_phi, rec_psi, rec_vn, rec_ve = ([] for _ in range(8))
    rec_cur = []
    nav_roll_rec, wp_dist_rec, xt_rec = [], [], []
    reached_t, reached_seq = [], []

    xtrack_i = 0.0
    last_nu = 0.0
    t = 0.0
    step = 0
    ended = "max_time"
    takeoff_alt = ALT[cur] if (taking_off and cur is not None) else 0.0
    takeoff_climb = 0.0
    if taking_off:
        pitch = items[cur].param1 if items[cur].param1 > 0 else p.takeoff_pitch_deg
        takeoff_climb = min(p.climb_max_m_s, V * math.sin(math.radians(pitch)))

    phi_cmd = 0.0
    hdot = 0.0
    nav_every = max(1, int(round(1.0 / (p.nav_hz * dt))))
    wp_dist = 0.0
    xtrack = 0.0
    leg_turn = 90.0 if cur is None else turn_angle_deg(prev_ne, cur) if not taking_off else 90.0
    hover = None  # (seq, target altitude) while a quadplane climbs or descends on the spot
    hover_done = -1  # the VTOL takeoff / landing whose vertical part is over
    while t <= p.max_time_s:
        if cur is None:
            ended = "mission complete"
            break
        it = items[cur]
        if hover is None and it.command == NAV_VTOL_TAKEOFF and hover_done != cur:
            hover = (cur, ALT[cur])
        if hover is not None:
            vn = ve = 0.0
        else:
            vn = V * math.cos(psi) + wn
            ve = V * math.sin(psi) + we
        gs = math.hypot(vn, ve)

        if step % nav_every:
            pass  # guidance runs at the autopilot's navigation rate; the airframe every step
        elif hover is not None:
            seq_h, alt_h = hover
            phi_cmd = 0.0
            wp_dist = 0.0
            hdot = VTOL_CLIMB_M_S if alt_h > h else -VTOL_SINK_M_S
            if abs(alt_h - h) <= VTOL_SINK_M_S / p.nav_hz:
                h = alt_h
                hdot = 0.0
                hover = None
                hover_done = seq_h
                reached_t.append(t)
                reached_seq.append(seq_h)
                prev_ne, prev_alt = (pn, pe), h
                crosstrack = False  # after a VTOL climb the next leg is flown direct
                cur = next_nav(seq_h + 1, consume=True, execute=True)
                if cur is None:
                    continue
                nxt = next((s for s in range(cur, n_items) if has_pos[s] and s != 0), None)
                if nxt is not None and items[cur].command != NAV_VTOL_TAKEOFF:
                    psi = math.atan2(NE[nxt][1] - pe, NE[nxt][0] - pn)  # transition heading
                phi = 0.0
                leg_turn = turn_angle_deg(prev_ne, cur)
                continue
        elif taking_off:
            # straight climb on the initial heading, wings level
            phi_cmd = 0.0
            hdot = takeoff_climb
            wp_dist = 0.0
            if h >= takeoff_alt:
                reached_t.append(t)
                reached_seq.append(cur)
                taking_off = False
                prev_ne, prev_alt = (pn, pe), h
                crosstrack = False  # ArduPlane does not cross-track the leg after a takeoff
                cur = next_nav(cur + 1, consume=True, execute=True)
                if cur is None:
                    continue
                leg_turn = turn_angle_deg(prev_ne, cur)
                continue
        else:
            if not has_pos[cur] and it.command != NAV_RETURN_TO_LAUNCH:
                # a nav item without a position (0/0 = "here"): done at once
                reached_t.append(t)
                reached_seq.append(cur)
                prev_ne, prev_alt = (pn, pe), h
                cur = next_nav(cur + 1, consume=True, execute=True)
                if cur is not None:
                    leg_turn = turn_angle_deg(prev_ne, cur)
                continue
            b = NE[0] if it.command == NAV_RETURN_TO_LAUNCH else NE[cur]
            b_alt = ALT[cur] if it.command != NAV_RETURN_TO_LAUNCH else max(prev_alt, 50.0)
            if it.command == NAV_VTOL_LAND:
                b_alt = prev_alt  # flown to at the altitude it has, then down on the spot
            a = prev_ne if crosstrack else (pn, pe)
            # ---- L1 (AP_L1_Control::update_waypoint), x = north, y = east ----
            l1 = max(l1_factor * gs, 0.1)
            abn, abe = b[0] - a[0], b[1] - a[1]
            ab_len = math.hypot(abn, abe)
            if ab_len < 1.0e-6:
                abn, abe = b[0] - pn, b[1] - pe
                ab_len = max(math.hypot(abn, abe), 1e-6)
            abn /= ab_len
            abe /= ab_len
            an, ae = pn - a[0], pe - a[1]
            wp_a_dist = math.hypot(an, ae)
            along = an * abn + ae * abe
            xtrack = an * abe - ae * abn
            if wp_a_dist > l1 and along / max(wp_a_dist, 1.0) < -0.7071:
                un, ue = -an / wp_a_dist, -ae / wp_a_dist
                nu = math.atan2(vn * ue - ve * un, vn * un + ve * ue)
            elif along > ab_len + gs * 3.0:
                bn_, be_ = pn - b[0], pe - b[1]
                d = max(math.hypot(bn_, be_), 1e-6)
                un, ue = -bn_ / d, -be_ / d
                nu = math.atan2(vn * ue - ve * un, vn * un + ve * ue)
            else:
                nu2 = math.atan2(vn * abe - ve * abn, vn * abn + ve * abe)
                s1 = max(-0.7071, min(0.7071, xtrack / l1))
                nu1 = math.asin(s1)
                if p.navl1_xtrack_i > 0 and abs(nu1) < math.radians(5.0):
                    xtrack_i = max(-XTRACK_I_MAX, min(XTRACK_I_MAX, xtrack_i + nu1 * p.navl1_xtrack_i * dt))
                nu = nu1 + xtrack_i + nu2
            # _prevent_indecision
            if abs(nu) > 0.9 * math.pi and abs(last_nu) > 0.9 * math.pi and nu * last_nu < 0:
                tb = math.atan2(b[1] - pe, b[0] - pn)
                if abs(_wrap_pi(tb - psi)) > math.radians(120):
                    nu = last_nu
            last_nu = nu
            nu = max(-1.5708, min(1.5708, nu))
            lat_acc = K_L1 * gs * gs / l1 * math.sin(nu)
            phi_cmd = max(-roll_lim, min(roll_lim, math.atan(lat_acc / G)))

            # ---- altitude: linear along the leg, rate limited ----
            leg_n, leg_e = b[0] - prev_ne[0], b[1] - prev_ne[1]
            leg2 = leg_n * leg_n + leg_e * leg_e
            prop = ((pn - prev_ne[0]) * leg_n + (pe - prev_ne[1]) * leg_e) / leg2 if leg2 > 0 else 1.0
            h_tgt = prev_alt + max(0.0, min(1.0, prop)) * (b_alt - prev_alt)
            hdot = max(-p.sink_max_m_s, min(p.climb_max_m_s, (h_tgt - h) / p.alt_tau_s))

            # ---- waypoint switching (Plane::verify_nav_wp) ----
            wp_dist = math.hypot(b[0] - pn, b[1] - pe)
            # ArduPilot keeps param2 (acceptance radius) as one byte of whole metres
            acc = min(max(int(it.param2), 0), 255) if it.command == 16 else 0
            if acc > 0:
                accept = float(acc)
            else:
                d90 = min(p.wp_radius_m * eas2tas * eas2tas, l1)
                accept = d90 * (leg_turn / 90.0 if leg_turn < 90.0 else 1.0)
            done = wp_dist <= accept or (leg2 > 0 and prop >= 1.0)
            if it.command == NAV_VTOL_LAND and hover_done != cur:
                # a quadplane lands on the point: flown to it (not just near it), then a
                # descent on the spot; the mission goes on after it
                if wp_dist <= 2.0 or (leg2 > 0 and prop >= 1.0):
                    hover = (cur, ALT[cur])
                    continue
                done = False
            if it.command == NAV_LAND and (done or h <= 0.5):
                reached_t.append(t)
                reached_seq.append(cur)
                ended = "landed"
                break
            if it.command == NAV_RETURN_TO_LAUNCH and wp_dist <= accept:
                ended = "returned to launch"
                break
            if done:
                reached_t.append(t)
                reached_seq.append(cur)
                new_prev = b
                new_prev_alt = b_alt
                cur = next_nav(cur + 1, consume=True, execute=True)
                if cur is None:
                    ended = "mission complete"
                    break
                prev_ne, prev_alt = new_prev, new_prev_alt
                crosstrack = True
                nb = NE[cur]
                # a leg that starts past its own finish line starts from here
                ln, le = nb[0] - prev_ne[0], nb[1] - prev_ne[1]
                l2 = ln * ln + le * le
                if l2 > 0 and ((pn - prev_ne[0]) * ln + (pe - prev_ne[1]) * le) / l2 >= 1.0:
                    prev_ne = (pn, pe)
                leg_turn = turn_angle_deg(prev_ne, cur)

        # ---- record ----
        if step % sample_every == 0:
            rec_t.append(t)
            rec_n.append(pn)
            rec_e.append(pe)
            rec_h.append(h)
            rec_phi.append(phi)
            rec_psi.append(psi)
            rec_vn.append(vn)
            rec_ve.append(ve)
            rec_cur.append(cur)
            nav_roll_rec.append(math.degrees(phi_cmd))
            wp_dist_rec.append(wp_dist)
            xt_rec.append(xtrack)

        # ---- dynamics ----
        if hover is not None:
            h += hdot * dt
            t += dt
            step += 1
            continue
        dphi = (phi_cmd - phi) / p.roll_tau_s
        dphi = max(-rate_lim, min(rate_lim, dphi))
        phi += dphi * dt
        h += hdot * dt
        psi = _wrap_pi(psi + turn_k * math.tan(phi) * dt)
        pn += vn * dt
        pe += ve * dt
        t += dt
        step += 1

    t_arr = np.asarray(rec_t)
    en = np.column_stack([np.asarray(rec_e), np.asarray(rec_n)]) if rec_t else np.zeros((0, 2))
    lat, lon, _ = frame.enu_to_geodetic(en[:, 0], en[:, 1]) if len(en) else (np.zeros(0),) * 3
    hh = np.asarray(rec_h)
    ro = lambda a, d=float: _freeze(np.asarray(a, dtype=d))  # noqa: E731
    track = Track(ro(t_arr), ro(lat), ro(lon), ro(hh + home_alt_amsl), ro(hh), ro(rec_vn),
                  ro(rec_ve), ro(np.zeros(len(t_arr))))
    attitude = Attitude(ro(t_arr), ro(rec_phi), ro(np.zeros(len(t_arr))), ro(rec_psi))
    cur_arr = np.asarray([c if c is not None else -1 for c in rec_cur], dtype=np.int64)
    progress = MissionProgress(ro(t_arr), ro(cur_arr, np.int64), ro(reached_t),
                               ro(reached_seq, np.int64))
    nav = NavOutput(ro(t_arr), ro(nav_roll_rec), ro(np.zeros(len(t_arr))),
                    ro(np.zeros(len(t_arr))), ro(np.zeros(len(t_arr))), ro(wp_dist_rec),
                    ro(np.zeros(len(t_arr))), ro(np.zeros(len(t_arr))), ro(xt_rec))
    return SimFlight(mission=mission, fly_params=replace(p, eas2tas=eas2tas), track=track,
                     attitude=attitude, progress=progress, nav=nav, en=_freeze(en),
                     frame_origin=(frame.lat0_deg, frame.lon0_deg), ended=ended)


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


def l1_arc_offset_m(radius_m: float, groundspeed_m_s: float, navl1_period_s: float = 17.0,
                    navl1_damping: float = 0.75) -> float:
    """Steady outward offset of ArduPlane's L1 guidance on a dense polyline along an arc.

    L1 steers to a point on the current (straight) leg and has no curvature feed-forward, so on
    an arc of radius R it settles outside it, at the offset d where the lateral demand of the
    L1 law for a cross-track of d, ``K V^2 d / L1^2`` (``K = 4 damping^2``), equals the
    centripetal acceleration ``V^2 / (R + d)``: ``d = (sqrt(R^2 + 4 L1^2 / K) - R) / 2`` with
    ``L1 = damping * period * V / pi``. An upper bound where the cross-track integrator
    (active below 5 degrees of Nu1) pulls the aircraft back in.

    Parameters
    ----------
    radius_m : arc radius (> 0).
    groundspeed_m_s : ground speed (> 0).
    navl1_period_s, navl1_damping : NAVL1_PERIOD, NAVL1_DAMPING.
    """
    for name, v in (("radius_m", radius_m), ("groundspeed_m_s", groundspeed_m_s),
                    ("navl1_period_s", navl1_period_s), ("navl1_damping", navl1_damping)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a finite number > 0, got {v!r}")
    l1 = 0.3183099 * navl1_damping * navl1_period_s * groundspeed_m_s
    k = 4.0 * navl1_damping ** 2
    return 0.5 * (math.sqrt(radius_m ** 2 + 4.0 * l1 * l1 / k) - radius_m)


def _densify(en: np.ndarray, spacing_m: float) -> np.ndarray:
    seg = np.hypot(*np.diff(en, axis=0).T)
    k = np.maximum(1, np.ceil(seg / spacing_m).astype(int))
    parts = [en[i] + np.linspace(0.0, 1.0, k[i], endpoint=False)[:, None] * (en[i + 1] - en[i])
             for i in range(len(en) - 1)]
    return np.vstack(parts + [en[-1:]])


def track_agreement(a_en: np.ndarray, b_en: np.ndarray, spacing_m: float = 0.5
                    ) -> dict[str, float]:
    """Spatial agreement of two tracks: distance from each point of one to the other's
    polyline, both ways, pooled; p50 / p95 / max in metres.

    The polylines are resampled every ``spacing_m`` and searched with a k-d tree, so each
    distance is exact to within ``spacing_m / 2``.
    """
    from scipy.spatial import cKDTree

    a = np.asarray(a_en, float).reshape(-1, 2)
    b = np.asarray(b_en, float).reshape(-1, 2)
    if len(a) < 2 or len(b) < 2:
        raise InputError("track_agreement needs two tracks of at least 2 points")
    d1, _ = cKDTree(_densify(b, spacing_m)).query(a)
    d2, _ = cKDTree(_densify(a, spacing_m)).query(b)
    d = np.concatenate([d1, d2])
    return {"p50": float(np.percentile(d, 50)), "p95": float(np.percentile(d, 95)),
            "max": float(d.max())}
