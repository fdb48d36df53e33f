"""``smooth_mission``: a mission in, a flyable dense mission out.

The options are one record, :class:`SmoothOptions`, checked once. :func:`smooth_mission` reads
top to bottom like the diagram of docs/DESIGN.md, one function per stage, each taking and
returning plain records: lane order (:func:`lane_order_stage`) → validate
(:func:`_validate_stage`) → split into runs (:func:`_split_stage`, :mod:`uavspline.mission.runs`) →
project to the local frame (:func:`_project_stage`, :mod:`uavspline.mission.geo`) → horizontal curve,
then vertical curve on its along-track distance (:func:`_curves_stage`, :mod:`uavspline.geometry.path`) →
deviation limit and grades (:func:`_checks_stage`) → densify under the tolerance and the item
budget (:func:`_densify_stage`, :mod:`uavspline.geometry.densify`) → dense items (:func:`_dense_items_stage`:
placement, projection back to latitude/longitude, acceptance radii) → reassemble
(:func:`_reassemble_stage`: DO items re-attached, DO_JUMP renumbered) → report
(:func:`_report_stage`) → geofence and excursion limit (:func:`_constraints_stage`). The speed
tricks live in the stage they serve: the garbage collector is paused where tens of thousands of
objects are made (:func:`_without_gc`), the dense waypoints of long runs are projected in a worker
thread while their altitudes are found (:func:`_project_in_background`).

Pure: no I/O, no printing. The CLI writes files and prints the summary.
"""
from __future__ import annotations

import dataclasses
import functools
import gc
import math
import time
from dataclasses import dataclass, field
from itertools import chain
from typing import Any, NamedTuple

import numpy as np

from uavspline.geometry.densify import DensifyResult, densify
from uavspline.errors import InfeasibleError, InputError
from uavspline.mission.model import (DO_JUMP, DO_LAND_START, NAV_TAKEOFF, NAV_VTOL_LAND, NAV_VTOL_TAKEOFF,
                               LOCAL_FRAMES, NAV_WAYPOINT, Mission, MissionItem, item_column)
from uavspline.geometry.path import CollapsedRun, RunPath, build_run_path
from uavspline.mission.runs import (DenseRun, Run, RunSplit, jump_connectors, jump_legs, jump_targets, reassemble,
                                   split_runs, with_jump_connectors, with_leg_runs)
from uavspline.mission.runs import node_set as _node_set

#: ArduPlane runs its mission update at 10 Hz and completes at most one waypoint per update;
#: legs shorter than a few updates' worth of flight make it fall behind the mission.
NAV_UPDATE_PERIOD_S = 0.1
MIN_LEG_UPDATES = 3
MIN_SPACING_FLOOR_M = 2.0
#: Longest leg written (metres), even where the path is straight. The autopilot flies a leg as a
#: straight line in its own flat-earth latitude/longitude approximation, which parts from the
#: straight line of the local projection by about c²·tan(lat)/(8·R_earth): 0.1 m for a 2 km leg
#: at 45°, growing with the square of the length.
DEFAULT_MAX_SPACING_M = 2000.0
#: The coarsest tolerance tried to fit ``max_items``, in turn radii: at R/2 a 90° turn already
#: gets a single waypoint, anything coarser is no longer a curve.
COARSEST_TOLERANCE_TURN_RADII = 0.5
#: Shape run ends along the DO_JUMP legs: every run that meets a jump's source or target
#: waypoint meets it along the jump leg, so the loop, the first arrival at the target and the
#: exit after the last pass are all flown through without a corner.
JUMP_TANGENTS = True
#: A takeoff's leg that must end along another direction (a DO_JUMP target's leg) makes its
#: turn while still climbing, with the throttle up: ArduPlane flew CMAC-grid's at 24.4 m/s over
#: the ground against 23.4 m/s level (SITL, no wind) and rolled to 41.2 deg where level turns of
#: the same radius peaked at 38.8; the bank a radius needs grows with the speed squared, so
#: that turn is planned this much wider ((24.4 / 23.4)^2 = 1.09).
CLIMB_TURN_RADIUS_FACTOR = 1.1
#: ArduPlane stores the acceptance radius (param2) as a whole number of metres in one byte.
ACCEPTANCE_MAX_M = 255
#: Turn exits: the last EXIT_LEAD_WAYPOINTS dense waypoints before a straight leg complete
#: EXIT_LEAD_L1 L1 distances early (param2), see :func:`exit_leads`.
EXIT_LEAD_WAYPOINTS = 3
EXIT_LEAD_L1 = 1.06
#: The curvature that sets a dense waypoint's inward offset is read this far back along the
#: path (uavspline.geometry.placement.place_waypoints).
PLACEMENT_LAG_M = 0.0
#: ... and the smallest curvature within this many acceptance radii either side is used.
PLACEMENT_WINDOW_LEADS = 1.0
#: Dense waypoints within the first of these (acceptance radii) of a drawn waypoint's closest
#: point stay on the path, the placement ramping in over the second (see
#: :func:`uavspline.geometry.placement.place_waypoints`, ``keep_s_m``).
PLACEMENT_KEEP_LEADS = (0.5, 1.0)


@dataclass(frozen=True)
class RunResult:
    """One run of the result.

    Attributes
    ----------
    run : Run
        Node item indices in the *input* mission.
    first_seq, last_seq : int
        Input seq of the run's first and last node (its fixed ends).
    node_seqs : tuple of int
        Input seq of every node.
    path : RunPath or None
        The smoothed 3D path (None when the run was left as drawn: all nodes coincide).
    dense : DensifyResult or None
    dense_enu : ndarray (k, 3)
        Dense waypoints in local east, north and altitude.
    dense_seqs : tuple of int
        Output seq of the dense waypoints.
    start_seq : int or None
        Input seq of the item whose position the curve starts at, when not the first node's:
        the leg from a takeoff starts where the aircraft takes off (home, or where a quadplane
        landed), not at the takeoff's own lat/lon.
    """

    run: Run
    first_seq: int
    last_seq: int
    node_seqs: tuple
    path: RunPath | None
    dense: DensifyResult | None
    dense_enu: np.ndarray
    dense_seqs: tuple = ()
    start_seq: int | None = None


@dataclass(frozen=True)
class SmoothMissionResult:
    """Result of :func:`smooth_mission`.

    Attributes
    ----------
    mission : Mission
        The new, dense mission (validated).
    original : Mission
        The input mission.
    runs : tuple of RunResult
        Per-run curves and dense waypoints.
    split : RunSplit
        How the input was split (anchors, legs).
    frame : LocalFrame or None
        The local frame (None when the mission has no run).
    tolerance_m : float
        The tolerance used (may exceed the one asked for, to fit ``max_items``).
    warnings : tuple of str
        Climb/descent angles beyond the limits (errors under ``strict``).
    report : dict
        JSON-ready report (schema in the README).
    timings_s : dict
        Wall time per stage (for benchmarks; not part of the report).
    """

    mission: Mission
    original: Mission
    runs: tuple
    split: RunSplit
    frame: Any
    tolerance_m: float
    warnings: tuple
    report: dict = field(repr=False)
    timings_s: dict = field(default_factory=dict, repr=False, compare=False)

    @functools.cached_property
    def fidelity(self):
        """How well the smoothed mission serves the drawn one (:mod:`uavspline.mission.fidelity`).

        A :class:`~uavspline.mission.fidelity.FidelityReport` of the smoothed mission's route against
        the input's drawn route, in :attr:`frame`, with the excursion also in turn radii; None
        when the mission has no positioned nav item. Computed on first use, not by
        :func:`smooth_mission` (a 10,000-waypoint mission takes about 0.9 s more).
        """
        from uavspline.mission.fidelity import mission_fidelity

        if self.frame is None or not any(it.is_nav and it.has_position for it in self.mission.items[1:]):
            return None
        try:
            return mission_fidelity(self.original, self.mission, self.frame,
                                    turn_radius_m=self.report["limits"]["turn_radius_m"])
        except InputError:
            return None  # nothing positioned to score

    def report_with_fidelity(self) -> dict:
        """:attr:`report` with the ``fidelity`` block (:meth:`FidelityReport.to_dict`, or None):
        the report ``smooth --report`` writes."""
        rep = dict(self.report)
        fid = self.fidelity
        rep["fidelity"] = None if fid is None else fid.to_dict()
        return rep


def _pass_distances(items, nodes) -> np.ndarray:
    """How close the fidelity turns must pass each node (m): a waypoint's acceptance radius
    (param2) where it asks for less than :data:`uavspline.geometry.turnplan.PASS_M`, else that."""
    from uavspline.geometry.turnplan import PASS_M

    p2 = np.array([items[i].param2 if items[i].command == NAV_WAYPOINT else 0.0 for i in nodes], dtype=float)
    return np.where(p2 > 0, np.minimum(p2, PASS_M), PASS_M)


def _limit_values(limits) -> dict:
    """The numbers the pipeline needs from a :class:`uavspline.mission.limits.Limits`."""
    def get(*names, default=None):
        for n in names:
            v = getattr(limits, n, None)
            if v is not None:
                return float(v() if callable(v) else v)
        if default is None:
            raise InputError(f"limits has none of {names}")
        return default

    airspeed = get("airspeed_m_s")
    wind = get("wind_m_s", default=0.0)
    return {
        "k_h_1_m": get("k_h_1_m"),
        "k_v_1_m": get("k_v_1_m"),
        "turn_radius_m": get("turn_radius_m"),
        "airspeed_m_s": airspeed,
        "ground_speed_m_s": get("ground_speed_m_s", default=airspeed + wind),
        "climb_rad": math.radians(get("climb_angle_max_deg")),
        "sink_rad": math.radians(get("sink_angle_max_deg")),
        "guidance_lead_m": get("guidance_lead_m", default=0.0),
        # the airframe and ArduPlane's L1 guidance, for the waypoint placement
        "bank_max_deg": get("bank_max_deg", default=45.0),
        "turn_efficiency": get("turn_efficiency", default=1.0),
        "turn_speed_ratio": get("turn_speed_ratio", default=1.0),
        "navl1_period_s": get("navl1_period_s", default=17.0),
        "navl1_damping": get("navl1_damping", default=0.75),
    }


def _spline_dict(res) -> dict:
    sp = res.curve  # knots and coefficients: no scipy BSpline needed
    return {"degree": int(sp.k), "knots": np.asarray(sp.t, dtype=float).tolist(),
            "control_points": np.asarray(sp.c, dtype=float).tolist(),
            "k_max_1_m": float(res.k_max), "max_curvature_1_m": float(res.max_curvature)}


def acceptance_radii(points_en: np.ndarray) -> np.ndarray:
    """param2 for dense waypoints: half the shorter adjacent leg, whole metres in [1, 255].

    ``points_en`` (k + 2, 2) holds the run start, the k dense waypoints and the run end. Half
    the spacing keeps the acceptance circles of neighbouring waypoints apart, so reaching one
    never also completes the next; a smaller radius costs nothing because ArduPlane also
    completes a waypoint when the aircraft crosses its finish line.
    """
    leg = np.hypot(*np.diff(points_en, axis=0).T)
    shorter = np.minimum(leg[:-1], leg[1:])
    return np.clip(np.floor(0.5 * shorter), 1, ACCEPTANCE_MAX_M)


def exit_leads(s_m: np.ndarray, length_m: float, acc: np.ndarray, lead_m: float, exit_m: float,
               attach: np.ndarray) -> np.ndarray:
    """param2 of a run's dense waypoints with the turn exits completing earlier.

    Where a curve ends in a straight leg ArduPlane, banked in the turn, keeps turning for the
    time its roll and L1 take to unwind and overshoots the straight by 5-7 m (SITL, smoothed
    missions at 22 m/s). Completing the last :data:`EXIT_LEAD_WAYPOINTS` dense waypoints before
    the straight ``exit_m`` early instead of one lead starts the roll-out that much sooner:
    measured in SITL (90 m on 3 waypoints at NAVL1_PERIOD 15) the p95 distance to the planned
    path fell 5.4 -> 4.9, 5.8 -> 5.0 and 5.0 -> 4.4 m on survey-short-lanes, CMAC-grid and
    flaps. A straight leg: longer than 3 times the one before it and than two leads. Waypoints
    that carry DO items (``attach``) keep the lead, so those items still run where they did.

    Parameters
    ----------
    s_m : along-track distance of the dense waypoints (k,).
    length_m : the run's length (its end node follows the last dense waypoint).
    acc : their acceptance radii (k,), the lead.
    lead_m, exit_m : the lead and the exit lead, metres.
    attach : index of the dense waypoint each interior node's DO items follow.
    """
    out = np.array(acc, dtype=float, copy=True)
    k = s_m.size
    if k < 2 or exit_m <= lead_m:
        return out
    legs = np.diff(np.concatenate([s_m, [length_m]]))  # leg after each dense waypoint
    before = np.concatenate([[np.inf], legs[:-1]])
    straight = np.nonzero((legs > 3.0 * before) & (legs > 2.0 * lead_m))[0]
    if not straight.size:
        return out
    exit_acc = float(np.clip(round(exit_m), 1, ACCEPTANCE_MAX_M))
    pick = (straight[:, None] - np.arange(EXIT_LEAD_WAYPOINTS)[None, :]).ravel()
    pick = pick[pick >= 0]
    keep = np.zeros(k, bool)
    keep[np.asarray(attach, dtype=np.int64)[np.asarray(attach) >= 0]] = True
    pick = pick[~keep[pick]]
    out[pick] = exit_acc
    return out


def entry_leads(s_m: np.ndarray, acc: np.ndarray, path, lead_m: float, attach: np.ndarray) -> np.ndarray:
    """param2 of a run's dense waypoints with a shorter lead before each drawn waypoint that a
    turn passes.

    With the full lead ArduPlane tracks a chord one L1 distance ahead and starts a turn that
    early: where the turn passes a drawn waypoint (a fillet's middle, a tight turn's first arc)
    it cuts inside and passes the waypoint 3-12 m further than planned (SITL). The dense
    waypoints from :data:`ENTRY_LEAD_SPAN_LEADS` leads before that point to
    :data:`ENTRY_LEAD_AFTER_LEADS` after it complete :data:`ENTRY_LEAD_FRACTION` of a lead early
    instead (after it, not a turn's exit waypoints that ``acc`` completes beyond the lead).
    Waypoints that carry DO items keep the lead. Only where the path is curved at the
    waypoint's closest point, and not where it has curved the same way (a radius under 10 km)
    from :data:`ENTRY_LEAD_STEADY_LEADS` leads before that point to
    :data:`ENTRY_LEAD_AFTER_LEADS` after it: no turn starts near it.
    """
    out = np.array(acc, dtype=float, copy=True)
    if not s_m.size:
        return out
    sv = np.asarray(path.s_vertex_m, dtype=float)[1:-1]
    if not sv.size:
        return out
    smp = path.samples
    j = np.clip(np.searchsorted(smp.s_m, sv), 0, smp.s_m.size - 1)
    curved = np.abs(smp.k_h_1_m[j]) > ENTRY_LEAD_MIN_K_1_M
    short = float(np.clip(round(ENTRY_LEAD_FRACTION * lead_m), 1, ACCEPTANCE_MAX_M))
    keep = np.zeros(s_m.size, bool)
    a = np.asarray(attach, dtype=np.int64)
    keep[a[(a >= 0) & (a < s_m.size)]] = True
    # every dense waypoint in [s_pass - span, s_pass + after] of some pass point: a difference
    # array over the index ranges (s_m is increasing), not a scan per pass point (10,000 of them
    # on a long run)
    sp = sv[curved]
    if sp.size:
        # a waypoint passed deep in a steady arc (a bulb's, turnplan) has no turn entry near
        # it: there the shorter lead only lets the settled aircraft drift outside the arc, and
        # the full lead after it pulls it back in
        k_h = smp.k_h_1_m
        sgn = np.sign(k_h[j][curved])
        lo = np.searchsorted(smp.s_m, sp - ENTRY_LEAD_STEADY_LEADS * lead_m, side="left")
        hi = np.searchsorted(smp.s_m, sp + ENTRY_LEAD_AFTER_LEADS * lead_m, side="right")
        # samples not curved left (right) up to each index: none in [lo, hi) = one arc
        off_pos = np.concatenate([[0], np.cumsum(~(k_h > ENTRY_LEAD_MIN_K_1_M))])
        off_neg = np.concatenate([[0], np.cumsum(~(k_h < -ENTRY_LEAD_MIN_K_1_M))])
        off = np.where(sgn > 0, off_pos[hi] - off_pos[lo], off_neg[hi] - off_neg[lo])
        # (a window reaching past the run's ends is not a steady arc)
        steady = (off == 0) & (lo > 0) & (hi < smp.s_m.size)
        sp = sp[~steady]

    def within(lo_m, hi_m):
        lo = np.searchsorted(s_m, sp + lo_m, side="left")
        hi = np.searchsorted(s_m, sp + hi_m, side="right")
        marks = np.zeros(s_m.size + 1, dtype=np.int64)
        np.add.at(marks, lo, 1)
        np.add.at(marks, hi, -1)
        return np.cumsum(marks[:-1]) > 0

    pick = within(-ENTRY_LEAD_SPAN_LEADS * lead_m, 0.0)
    # after the pass point, not the turn's exit waypoints (exit_leads: completed further ahead
    # so the roll-out starts in time)
    pick |= within(0.0, ENTRY_LEAD_AFTER_LEADS * lead_m) & (out <= lead_m)
    pick &= ~keep
    out[pick] = np.minimum(out[pick], short)
    return out


#: Before a drawn waypoint a turn passes, the dense waypoints over this many leads complete
#: this fraction of a lead early (:func:`entry_leads`; 1.0: off).
ENTRY_LEAD_SPAN_LEADS = 1.0
ENTRY_LEAD_FRACTION = 0.7
#: ... and on after it over this many leads (but not on a turn's exit waypoints): a tight turn
#: passes its waypoint at the start of its first arc, and the arc's next waypoints, completed a
#: whole lead early, had ArduPlane turning while still on the straight before it (SITL,
#: CMAC-grid seq 10: planned 8 m, passed 16.4 m, the only waypoint of the flown missions beyond
#: 15 m; the dense waypoint before the turn lay 95 m up the straight, so it was the only one
#: shortened). Shortening the exit waypoints too started climb-steps' roll-outs late (roll 29.4
#: -> 32.2 deg).
ENTRY_LEAD_AFTER_LEADS = 0.5
#: ... where the path's curvature at the waypoint's closest point exceeds this (a radius under 10 km).
ENTRY_LEAD_MIN_K_1_M = 1e-4
#: ... and not where the path is one arc from this many leads before that point to
#: :data:`ENTRY_LEAD_AFTER_LEADS` after it. SITL, through `process`: the stand-in star's 162 deg
#: bulb passes its waypoint 3.7 leads into its arc, at 10.4 m and 40.6 deg of roll with the
#: shorter lead, 7.0 m and 38.3 deg without; its 144 deg bulbs (1.8 leads in) 2.5-3.4 m with it,
#: 6.6-7.1 m without; CMAC-circuit's seq 3 (1.0 lead in) 8.7 m with it, 11.5 m without, and
#: CMAC-soar's seq 3 (2.2 leads in) 6.6 m against 9.7 m.
ENTRY_LEAD_STEADY_LEADS = 3.0


@dataclass(frozen=True)
class SmoothOptions:
    """How :func:`smooth_mission` smooths: every option, checked once when it is made.

    Attributes
    ----------
    tolerance_m : float
        Largest horizontal distance between a written leg and the curve (m). The vertical
        tolerance defaults to the same value.
    max_items : int
        Largest number of items in the output, all included (0 = unlimited). When the
        tolerance asked for gives more, the smallest larger tolerance that fits is used.
    pins : iterable of int
        Seqs of waypoints to keep exactly (run ends).
    max_deviation_m : float, optional
        Fail when the curve must leave the original legs by more than this, per corner: the
        larger of the corner's waypoint's distance to the curve and the curve's distance (near
        that corner) to the two legs that meet there (``corner_deviation_m`` of the report).
    max_excursion_m : float, optional
        Fail when the smoothed mission leaves the drawn legs by more than this: the excursion of
        :mod:`uavspline.mission.fidelity` (the dense route's largest distance to the whole drawn route,
        home after a takeoff included). On the smoothed runs it is at most the per-corner
        deviation plus the tolerance (the nearest drawn leg is no further than the adjacent
        ones, and the dense route keeps within the tolerance of the curve); it also covers
        the legs between anchors. When the U-turns flown outside break it (or the geofence),
        they are flown inside instead where that keeps to both, with a warning.
    strict : bool
        Make climb/descent angles beyond the limits an error.
    tolerance_v_m, min_spacing_m, max_spacing_m : float, optional
        Vertical tolerance; leg length bounds (defaults: 3 autopilot updates of flight at
        ground speed, at least 2 m; 2000 m).
    turns : {"fidelity", "outside", "inside"}
        ``"fidelity"`` (default): every turn planned at the turn radius to keep to the drawn
        mission (:mod:`uavspline.geometry.turnplan`: corners inside within 15 m of the waypoint, else a
        tight turn beyond it; circuit U-turns as racetracks; survey lanes end to end with the
        turns outside; the first leg after a takeoff entered along it) and the B-spline laid on
        that plan (:mod:`uavspline.geometry.arcs`). The segment method: ``"outside"``, a U-turn too
        tight for the turn radius is flown as a bulb beyond the legs (:mod:`uavspline.geometry.turns`);
        ``"inside"``, the curve always stays inside the hull of the waypoints.
    lead : bool
        On ArduPilot missions (with a home item), give the dense waypoints an acceptance
        radius (param2) of ``limits.guidance_lead_m``, so ArduPlane's L1 guidance tracks a leg
        that far ahead and follows the curve instead of settling outside it; DO items then
        follow the dense waypoint that lead beyond their corner, so they still run when the
        aircraft is at the corner. False: half the spacing (no lead).
    place : bool
        With the lead: move the dense waypoints of curved stretches inward by the offset
        ArduPlane's L1 guidance flies outside them (:mod:`uavspline.geometry.placement`, for the limits'
        airframe), so the track flown, not the waypoint polygon, lies on the path. The report's
        ``placement`` says by how much.
    geofence : Geofence, optional
        Zones the smoothed path must respect (:mod:`uavspline.mission.fence`): the dense route and
        the curve, sampled at most 10 m apart, inside every inclusion zone and outside every
        exclusion zone. Default: the mission's own (a ``.plan``'s ``geoFence``), if any; an
        empty ``Geofence()`` checks nothing.
    lane_order : {"as-drawn", "alternate", "shortest"}
        Survey lanes flown in another order before smoothing (:func:`lane_order_stage`,
        :mod:`uavspline.mission.lanes`); the result's ``original`` is then the reordered mission (the
        one smoothed and scored) and the report's ``lane_order`` says which order each lane
        set was flown in, and the length of each order at the turn radius.

    Raises
    ------
    InputError
        An option out of its range (the message states the value).
    """

    tolerance_m: float = 1.0
    max_items: int = 700
    pins: tuple = ()
    max_deviation_m: float | None = None
    strict: bool = False
    tolerance_v_m: float | None = None
    min_spacing_m: float | None = None
    max_spacing_m: float = DEFAULT_MAX_SPACING_M
    lead: bool = True
    turns: str = "fidelity"
    place: bool = True
    geofence: Any = None
    max_excursion_m: float | None = None
    lane_order: str = "as-drawn"

    def __post_init__(self) -> None:
        # a tuple, so a generator of pins serves the second pass (U-turns forced inside) too
        object.__setattr__(self, "pins", tuple(self.pins))
        tol_h = float(self.tolerance_m)
        tol_v = tol_h if self.tolerance_v_m is None else float(self.tolerance_v_m)
        for name, v in (("tolerance_m", tol_h), ("tolerance_v_m", tol_v)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number of metres, got {v}")
        max_items = self.max_items
        if not (isinstance(max_items, (int, np.integer)) and max_items >= 0):
            raise InputError(f"max_items must be a whole number >= 0 (0 = unlimited), got {max_items!r}")
        from uavspline.geometry import TURN_MODES
        if self.turns not in TURN_MODES:
            raise InputError(f"turns must be one of {TURN_MODES}, got {self.turns!r}")
        for name in ("max_deviation_m", "max_excursion_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number of metres, got {v}")
        from uavspline.mission import LANE_ORDERS
        if self.lane_order not in LANE_ORDERS:
            raise InputError(f"lane_order must be one of {LANE_ORDERS}, got {self.lane_order!r}")
        if self.min_spacing_m is not None:
            _check_spacing(self.min_spacing_m, self.max_spacing_m)

    @classmethod
    def of(cls, options: "SmoothOptions | None" = None, **kwargs) -> "SmoothOptions":
        """``options`` (default: the defaults) with the options named in ``kwargs`` replaced."""
        if options is None:
            return cls(**kwargs)
        if not isinstance(options, cls):
            raise InputError(f"options must be a SmoothOptions, got {options!r}")
        return dataclasses.replace(options, **kwargs) if kwargs else options


def _check_spacing(min_spacing_m: float, max_spacing_m: float) -> None:
    if not (0 <= min_spacing_m < max_spacing_m):
        raise InputError(f"need 0 <= min_spacing_m < max_spacing_m, got {min_spacing_m}, {max_spacing_m}")


def smooth_mission(mission: Mission, limits, options: SmoothOptions | None = None,
                   **kwargs) -> SmoothMissionResult:
    """Make a mission flyable: smooth every run of plain waypoints and densify it.

    The stages, top to bottom (docs/DESIGN.md, docs/mission.md): lane order
    (:func:`lane_order_stage`), then :func:`_smooth_stages` (validate → split into runs →
    project to ENU → horizontal and vertical curves → deviation limit and grades → densify →
    dense items → reassemble → report), then the constraints on the result
    (:func:`_constraints_stage`: geofence and ``max_excursion_m``).

    Parameters
    ----------
    mission : Mission
        Input mission (validated here).
    limits : Limits
        Vehicle limits (:class:`uavspline.mission.limits.Limits`).
    options : SmoothOptions, optional
        How to smooth (default: ``SmoothOptions()``).
    **kwargs
        Options by name (the fields of :class:`SmoothOptions`: ``tolerance_m``, ``max_items``,
        ``pins``, ``turns``, ...), replacing those of ``options``.

    Returns
    -------
    SmoothMissionResult

    Raises
    ------
    MissionFormatError
        Invalid input mission.
    InputError
        Invalid arguments (tolerance, pins, limits).
    InfeasibleError
        ``max_deviation_m`` or ``max_excursion_m`` exceeded, ``strict`` and a grade beyond the limits, or
        ``max_items`` unreachable even at the coarsest tolerance.
    GeofenceError
        The smoothed path leaves an inclusion zone or enters an exclusion zone of ``geofence``
        (an :class:`InfeasibleError` with its own exit code).
    """
    opts = SmoothOptions.of(options, **kwargs)
    fence = opts.geofence
    if fence is None and (mission.meta or {}).get("geofence"):  # fence.py only for a mission carrying one
        from uavspline.mission.fence import fence_of_mission

        fence = fence_of_mission(mission)
    mission, lanes = lane_order_stage(mission, _limit_values(limits)["turn_radius_m"], opts.lane_order)
    result = _smooth_stages(mission, limits, opts)
    result.report["lane_order"] = ({"requested": opts.lane_order, "sets": None} if lanes is None
                                   else lanes.to_dict())
    if not fence and opts.max_excursion_m is None:
        return result
    return _constraints_stage(mission, limits, opts, fence, result)


def lane_order_stage(mission: Mission, turn_radius_m: float, lane_order: str = "as-drawn"):
    """The mission with its survey lanes in ``lane_order`` (a mission → mission stage before the
    smoothing, :func:`uavspline.mission.lanes.order_lanes`), and the :class:`~uavspline.mission.lanes.LaneOrderResult`
    (None for ``"as-drawn"``: lanes are then not even looked for)."""
    from uavspline.mission import LANE_ORDERS

    if lane_order not in LANE_ORDERS:
        raise InputError(f"lane_order must be one of {LANE_ORDERS}, got {lane_order!r}")
    if lane_order == "as-drawn":
        return mission, None
    from uavspline.mission.lanes import order_lanes
    from uavspline.mission.validate import validate_mission

    validate_mission(mission)  # recognition reads the items as valid ones
    result = order_lanes(mission, turn_radius_m, lane_order)
    return result.mission, result


def _smooth_stages(mission: Mission, limits, opts: SmoothOptions) -> SmoothMissionResult:
    """:func:`smooth_mission` without the lane order and the constraints on the result: the
    pipeline of docs/DESIGN.md, one function per stage, each taking and returning records."""
    from uavspline.geometry.path import _Laps

    lap = _Laps({})  # wall time per stage, into the result's timings_s
    setup = _validate_stage(mission, limits, opts)
    runs = _split_stage(mission, setup, opts)
    lap("validate, split into runs")
    points = _project_stage(mission, runs)
    curves = _curves_stage(mission, runs, points, setup, opts, lap)
    checks = _checks_stage(mission, runs, curves, setup, opts)
    lap("deviation limit, grades")
    dense = _densify_stage(mission, curves, setup, opts)
    lap("densify")
    items = _dense_items_stage(mission, runs, curves, dense, setup, opts)
    new, final_runs = _reassemble_stage(mission, runs, items)
    lap("dense items, reassemble")
    return _report_stage(mission, limits, opts, setup, runs, dense, items, new, final_runs, checks, lap)


def _without_gc(stage):
    """The stage run with the cyclic garbage collector paused (and restored after): for the
    stages that make many Python objects (the curves' grades, the dense items, the new
    mission's items, the report rows).

    A large mission makes tens of thousands of items, grades and report rows, none of them
    garbage; each batch of new objects would trigger a collection that walks all the live
    ones (about 10 % of the run time at 10,000 waypoints). Nothing here makes reference
    cycles, so reference counting frees every temporary as before.
    """
    @functools.wraps(stage)
    def wrapper(*args, **kwargs):
        if not gc.isenabled():
            return stage(*args, **kwargs)
        gc.disable()
        try:
            return stage(*args, **kwargs)
        finally:
            gc.enable()
    return wrapper


@dataclass(frozen=True)
class _Setup:
    """The numbers every stage reads: the limits' values (:func:`_limit_values`), the
    tolerances and the leg length bounds (the minimum defaulted from the ground speed)."""

    lim: dict
    tol_h: float
    tol_v: float
    min_spacing_m: float
    max_spacing_m: float


def _validate_stage(mission: Mission, limits, opts: SmoothOptions) -> _Setup:
    """Validate the mission, read the limits; the leg length bounds."""
    from uavspline.mission.validate import validate_mission

    validate_mission(mission)
    tol_h = float(opts.tolerance_m)
    tol_v = tol_h if opts.tolerance_v_m is None else float(opts.tolerance_v_m)
    lim = _limit_values(limits)
    min_spacing_m = opts.min_spacing_m
    if min_spacing_m is None:
        min_spacing_m = max(MIN_SPACING_FLOOR_M, MIN_LEG_UPDATES * NAV_UPDATE_PERIOD_S * lim["ground_speed_m_s"])
        _check_spacing(min_spacing_m, opts.max_spacing_m)
    return _Setup(lim=lim, tol_h=tol_h, tol_v=tol_v, min_spacing_m=min_spacing_m,
                  max_spacing_m=opts.max_spacing_m)


@dataclass(frozen=True)
class _Runs:
    """The mission split into runs (:func:`uavspline.mission.runs.split_runs`, with the legs flown as
    curves), its local frame, the takeoff climb-outs and the runs' end directions."""

    split: RunSplit
    frame: Any
    climb_outs: dict
    tangents: dict


@_without_gc  # the legs' and tangents' dicts
def _split_stage(mission: Mission, setup: _Setup, opts: SmoothOptions) -> _Runs:
    """Split into runs; the legs between two anchors that must be flown as a curve become runs
    of two nodes (joined to the next run after a takeoff, with the fidelity turns); the end
    direction of every run that ends at a waypoint flown through."""
    from uavspline.mission.geo import frame_for_mission

    turns = opts.turns
    split = split_runs(mission, opts.pins)
    frame = frame_for_mission(mission) if split.runs or split.legs else None
    climb_outs = {}
    # the fidelity turns close a forever DO_JUMP's loop with a curve of its own, so the drawn
    # legs on both sides of the jump are flown along their lines
    connectors = jump_connectors(mission, split) if turns == "fidelity" and split.legs else []
    if split.legs and turns != "inside":
        legs, climb_outs = _tangent_legs(mission, split, frame, setup.lim["climb_rad"], entry=turns == "fidelity",
                                         connectors=connectors)
        split = with_leg_runs(split, legs, mission)
        if turns == "fidelity":
            split = _takeoff_legs_joined(mission, split, climb_outs)
    split = with_jump_connectors(split, connectors, mission)
    tangents = _end_tangents(mission, split, frame, entry=turns == "fidelity") if split.runs else {}
    return _Runs(split=split, frame=frame, climb_outs=climb_outs, tangents=tangents)


class RunPoints(NamedTuple):
    """One run's nodes in the local frame (a plain tuple: the stages after unpack it)."""

    run: Run
    seqs: tuple
    pts: np.ndarray


class BuiltRun(NamedTuple):
    """One run's nodes and its smoothed path (None: left as drawn)."""

    run: Run
    seqs: tuple
    pts: np.ndarray
    path: RunPath | None


def _project_stage(mission: Mission, runs: _Runs) -> list:
    """Every run's nodes in local east, north and altitude (:class:`RunPoints`, by run index)."""
    items = mission.items
    frame, climb_outs = runs.frame, runs.climb_outs
    out = []
    for run in runs.split.runs:
        # the nodes' fields from the item columns (read once for validation), copied
        at = np.asarray(run.nodes)
        lat, lon, alt = (item_column(items, name)[at] for name in ("lat_deg", "lon_deg", "alt_m"))
        if run.nodes[0] in climb_outs:
            # a takeoff's leg starts where the aircraft takes off (ArduPlane ignores the
            # takeoff's lat/lon), at the takeoff's altitude, and climbs out straight
            origin, _ = climb_outs[run.nodes[0]]
            lat[0], lon[0] = items[origin].lat_deg, items[origin].lon_deg
        e, n, _ = frame.geodetic_to_enu(lat, lon, np.zeros(len(at)))
        if items[run.nodes[-1]].command == NAV_VTOL_LAND:
            # a VTOL landing flies to its point at the altitude it has, then descends vertically:
            # the fixed-wing profile ends level, not at the ground
            alt[-1] = alt[-2]
        pts = np.column_stack([e, n, alt])
        seqs = tuple(items[i].seq for i in run.nodes)
        out.append(RunPoints(run, seqs, pts))
    return out


@dataclass(frozen=True)
class _Curves:
    """Per run (by index) its nodes and smoothed path; the seqs of the runs left as drawn
    because the bound left no curve."""

    built: list
    collapsed: list


@_without_gc  # the paths' grades: one record per leg
def _curves_stage(mission: Mission, runs: _Runs, points: list, setup: _Setup, opts: SmoothOptions,
                  lap) -> _Curves:
    """The horizontal curve, then the vertical curve on its along-track distance, of every run
    (:func:`uavspline.geometry.path.build_run_path`)."""
    items = mission.items
    split, climb_outs, tangents = runs.split, runs.climb_outs, runs.tangents
    lim, tol_h, tol_v = setup.lim, setup.tol_h, setup.tol_v
    built = [None] * len(split.runs)
    collapsed = []
    # runs of two nodes (legs between anchors) last: they join their neighbours' curves along
    # the directions those really have at the shared node
    order = sorted(range(len(split.runs)), key=lambda r: len(split.runs[r].nodes) == 2)
    for r_i in order:
        run, seqs, pts = points[r_i]
        straight = climb_outs[run.nodes[0]][1] if run.nodes[0] in climb_outs else 0.0
        extent = float(np.max(np.hypot(pts[:, 0] - pts[0, 0], pts[:, 1] - pts[0, 1])))
        if extent < 1e-3:  # every node on one spot: nothing to smooth, keep as drawn
            built[r_i] = BuiltRun(run, seqs, pts, None)
            continue
        lap("project")
        t0, t1 = tangents.get(r_i, (None, None))
        if len(run.nodes) == 2:
            t0, t1 = _joined_tangents(split, built, r_i, t0, t1)
        if run.nodes[0] in climb_outs and t0 is None:
            d = pts[1, :2] - pts[0, :2]
            t0 = d / float(np.hypot(*d))
        k_h = lim["k_h_1_m"]
        if run.nodes[0] in climb_outs and len(run.nodes) == 2 and pts[-1, 2] > pts[0, 2]:
            # a takeoff's leg turning onto its end's direction turns while still climbing, faster
            k_h = k_h / CLIMB_TURN_RADIUS_FACTOR
        try:
            path = build_run_path(pts, k_h, lim["k_v_1_m"], sample_tol_m=min(tol_h, tol_v),
                                  min_step_m=max(0.02, setup.min_spacing_m / 10.0),
                                  max_step_m=min(100.0, setup.max_spacing_m / 8.0), seqs=seqs,
                                  timings=lap.store, start_tangent=t0, end_tangent=t1, turns=opts.turns,
                                  start_straight_m=straight, pass_m=_pass_distances(items, run.nodes))
        except CollapsedRun:
            collapsed.append(seqs)
            built[r_i] = BuiltRun(run, seqs, pts, None)
            lap.t = lap._now()
            continue
        lap.t = lap._now()
        built[r_i] = BuiltRun(run, seqs, pts, path)
    collapsed.sort()
    return _Curves(built=built, collapsed=collapsed)


@dataclass(frozen=True)
class _Checks:
    """Warnings (climb/descent beyond the limits, runs left as drawn) and the report's grade rows."""

    warnings: list
    grade_rows: list


@_without_gc  # the grade rows: one per leg
def _checks_stage(mission: Mission, runs: _Runs, curves: _Curves, setup: _Setup,
                  opts: SmoothOptions) -> _Checks:
    """The deviation limit, then the grades per leg (smoothed profile inside runs, drawn legs
    elsewhere); ``strict`` makes a warning an error."""
    lim, built, collapsed = setup.lim, curves.built, curves.collapsed
    max_deviation_m = opts.max_deviation_m
    if max_deviation_m is not None:
        worst = None
        for run, seqs, pts, path in built:
            if path is None:
                continue
            dev = path.corner_deviation_m
            k = int(np.argmax(dev))
            if worst is None or dev[k] > worst[0]:
                worst = (float(dev[k]), seqs[k])
        if worst is not None and worst[0] > max_deviation_m:
            raise InfeasibleError(
                f"seq {worst[1]}: the flyable path passes {worst[0]:.1f} m from the original legs "
                f"(--max-deviation {max_deviation_m:g} m) with a turn radius of "
                f"{lim['turn_radius_m']:.1f} m; the legs there are too short for that radius",
                seq=worst[1])

    warnings, grade_rows = _grades(mission, runs.split, built, lim)
    for seqs in collapsed:
        warnings.insert(0, f"run {seqs[0]}-{seqs[-1]}: left as drawn, its turns are far tighter than the "
                           f"{lim['turn_radius_m']:.1f} m turn radius (the smoothed path would be a point)")
    if opts.strict and warnings:
        raise InfeasibleError(warnings[0] + (f" (and {len(warnings) - 1} more)" if len(warnings) > 1 else ""),
                              seq=collapsed[0][1] if collapsed else grade_rows[0]["from_seq"])
    return _Checks(warnings=warnings, grade_rows=grade_rows)


@dataclass(frozen=True)
class _Dense:
    """Per run (by index) the densified waypoints (None: left as drawn) and the tolerance
    factor that fits the item budget."""

    dens: list
    factor: float


def _densify_stage(mission: Mission, curves: _Curves, setup: _Setup, opts: SmoothOptions) -> _Dense:
    """Densify every run under the tolerance, coarsened (bisection in log tolerance) until the
    whole mission fits ``max_items``."""
    built, lim, tol_h, tol_v = curves.built, setup.lim, setup.tol_h, setup.tol_v
    min_spacing_m, max_spacing_m, max_items = setup.min_spacing_m, setup.max_spacing_m, opts.max_items
    kept = len(mission.items) - sum(len(run.interior) for run, _, _, p in built if p is not None)

    def run_all(factor: float):
        out = []
        for run, seqs, pts, path in built:
            if path is None:
                out.append(None)
                continue
            out.append(densify(path.samples, tol_h * factor, tol_v * factor,
                               min_spacing_m=min_spacing_m, max_spacing_m=max_spacing_m))
        return out, kept + sum(d.count for d in out if d is not None)

    factor = 1.0
    dens, total = run_all(factor)
    if max_items and total > max_items:
        f_max = max(1.0, COARSEST_TOLERANCE_TURN_RADII * lim["turn_radius_m"] / tol_h)
        d_hi, t_hi = run_all(f_max)
        if t_hi > max_items:
            raise InfeasibleError(
                f"the smoothed mission needs {t_hi} items even at the coarsest tolerance "
                f"({tol_h * f_max:.1f} m, half the {lim['turn_radius_m']:.1f} m turn radius); "
                f"--max-items is {max_items} ({kept} items are kept as they are)")
        lo, hi, best = 1.0, f_max, (f_max, d_hi, t_hi)
        # count ~ 1/sqrt(tolerance): start near the predicted factor, then bisect in log space
        for _ in range(14):
            mid = math.sqrt(lo * hi)
            d_mid, t_mid = run_all(mid)
            if t_mid <= max_items:
                hi, best = mid, (mid, d_mid, t_mid)
            else:
                lo = mid
            if hi / lo < 1.01:
                break
        factor, dens, total = best
    return _Dense(dens=dens, factor=factor)


@dataclass(frozen=True)
class _DenseItems:
    """The dense waypoints as items to reassemble (:class:`uavspline.mission.runs.DenseRun`) and per
    run its :class:`RunResult` (without the output seqs yet); the guidance model and lead
    used, and the largest inward offset of the placement."""

    dense_runs: list
    run_results: list
    guidance: Any
    lead_acc: float | None
    offsets_max: float


@_without_gc  # the dense items: tens of thousands of them on a large mission
def _dense_items_stage(mission: Mission, runs: _Runs, curves: _Curves, dense: _Dense, setup: _Setup,
                       opts: SmoothOptions) -> _DenseItems:
    """The dense waypoints as items: with the lead, moved inward by the L1 offset
    (:func:`_placement_stage`); projected to latitude/longitude (in a worker thread for long
    runs, :func:`_project_in_background`) and altitude, at the autopilots' precision; their
    acceptance radii (param2); where each interior node's DO items go."""
    items = mission.items
    lim, frame, climb_outs = setup.lim, runs.frame, runs.climb_outs
    built, dens = curves.built, dense.dens
    lead_m = lim["guidance_lead_m"] if (opts.lead and mission.has_home) else 0.0
    lead_acc = float(np.clip(round(lead_m), 1, ACCEPTANCE_MAX_M)) if lead_m > 0 else None
    guidance = _guidance_model(lim, lead_acc) if (opts.place and lead_acc is not None) else None
    moved, offsets_max = _placement_stage(built, dens, guidance, lead_acc)
    dense_runs = []
    run_results = []
    # a dense waypoint's latitude and longitude depend only on its east/north (its sample's,
    # or the moved one): for long runs they are projected in a worker thread (PROJ releases
    # the GIL) while the altitudes are found on the vertical curve
    projected = _project_in_background(built, dens, frame, moved)
    for r_i, ((run, seqs, pts, path), d) in enumerate(zip(built, dens)):
        if path is None:
            dense_runs.append(DenseRun(items=[items[i] for i in run.interior],
                                       attach=list(range(len(run.interior)))))
            run_results.append(RunResult(run, seqs[0], seqs[-1], seqs, None, None, np.empty((0, 3))))
            continue
        enu = path.at_samples(d.indices[1:-1]) if d.count else np.empty((0, 3))
        if r_i in moved:
            enu[:, :2] = moved[r_i]
        if r_i in projected and np.all(np.isfinite(enu[:, 2])):
            lat, lon, _ = projected[r_i].result()
            alt = enu[:, 2] + frame.alt0_m  # as enu_to_geodetic makes it
        else:
            lat, lon, alt = frame.enu_to_geodetic(enu[:, 0], enu[:, 1], enu[:, 2]) if d.count else ([], [], [])
        ends = np.vstack([pts[:1, :2], enu[:, :2], pts[-1:, :2]])
        if not d.count:
            acc = np.empty(0)
        elif lead_acc is not None:
            acc = np.full(d.count, lead_acc)
        else:
            acc = acceptance_radii(ends)
        template = MissionItem(seq=0, command=NAV_WAYPOINT, frame=run.frame)
        # written at the precision autopilots store (lat/lon 1e-7 degrees, altitude whole
        # centimetres: uavspline.mission.precision), so the file, the report and the verification
        # hold what the vehicle flies
        xy_scale = 1e4 if run.frame in LOCAL_FRAMES else 1e7
        columns = {"lat_deg": np.rint(np.asarray(lat, dtype=float) * xy_scale) / xy_scale,
                   "lon_deg": np.rint(np.asarray(lon, dtype=float) * xy_scale) / xy_scale,
                   "alt_m": np.rint(np.asarray(alt, dtype=float) * 100.0) / 100.0, "param2": acc}
        # each interior node's DO items go after the dense waypoint nearest its corner; with a
        # lead that waypoint completes lead_m early, so the one lead_m further on is used
        sc = np.minimum(path.s_corner_m[1:-1] + lead_m, path.length_m)
        if d.count:
            j = np.clip(np.searchsorted(d.s_m, sc), 1, max(d.count - 1, 1))
            left = np.abs(sc - d.s_m[np.maximum(j - 1, 0)])
            right = np.abs(d.s_m[np.minimum(j, d.count - 1)] - sc)
            attach = np.where(left <= right, j - 1, np.minimum(j, d.count - 1))
            attach = np.maximum.accumulate(attach)
        else:
            attach = np.full(len(sc), -1)
        if guidance is not None and d.count:
            columns["param2"] = exit_leads(d.s_m, float(path.length_m), acc, lead_acc,
                                           EXIT_LEAD_L1 * guidance.l1_m, attach)
            if ENTRY_LEAD_FRACTION < 1.0:
                columns["param2"] = entry_leads(d.s_m, columns["param2"], path, lead_acc, attach)
        dense_runs.append(DenseRun(attach=attach.tolist(), template=template, columns=columns))
        start = items[climb_outs[run.nodes[0]][0]].seq if run.nodes[0] in climb_outs else None
        run_results.append(RunResult(run, seqs[0], seqs[-1], seqs, path, d, enu, start_seq=start))
    return _DenseItems(dense_runs=dense_runs, run_results=run_results, guidance=guidance,
                       lead_acc=lead_acc, offsets_max=offsets_max)


def _guidance_model(lim: dict, lead_acc: float):
    """ArduPlane's L1 guidance of the limits' airframe, at the acceptance radius ``lead_acc``
    (:class:`uavspline.geometry.placement.GuidanceModel`)."""
    from uavspline.geometry.placement import GuidanceModel

    # (no roll cap: the planned turns are flown below the limit, and bank_max_deg may be a
    # planning bank below the vehicle's ROLL_LIMIT_DEG)
    return GuidanceModel(ground_speed_m_s=lim["turn_speed_ratio"] * lim["airspeed_m_s"],
                         navl1_period_s=lim["navl1_period_s"], navl1_damping=lim["navl1_damping"],
                         acceptance_m=lead_acc, turn_efficiency=lim["turn_efficiency"])


def _placement_stage(built, dens, guidance, lead_acc) -> tuple[dict, float]:
    """Run index -> the east/north (k, 2) of its dense waypoints moved inward by the offset
    ArduPlane's L1 flies outside them (:func:`uavspline.geometry.placement.place_waypoints`), and the
    largest offset (m); ``({}, 0.0)`` without a guidance model. It moves only east/north, so
    it comes before the projection of the moved points."""
    moved, offsets_max = {}, 0.0
    if guidance is None:
        return moved, offsets_max
    from uavspline.geometry.placement import place_waypoints

    for r_i, ((_, _, _, path), d) in enumerate(zip(built, dens)):
        if path is None or not d.count:
            continue
        idx = d.indices[1:-1]
        en = np.column_stack([path.samples.east_m[idx], path.samples.north_m[idx]])
        moved[r_i], off = place_waypoints(path.samples, d.indices, en, guidance, lag_m=PLACEMENT_LAG_M,
                                          window_m=PLACEMENT_WINDOW_LEADS * lead_acc,
                                          keep_s_m=np.asarray(path.s_vertex_m)[1:-1],
                                          keep_m=(PLACEMENT_KEEP_LEADS[0] * lead_acc, PLACEMENT_KEEP_LEADS[1] * lead_acc))
        offsets_max = max(offsets_max, float(off.max(initial=0.0)))
    return moved, offsets_max


#: Runs with at least this many dense waypoints project them in a worker thread.
PARALLEL_PROJECT_MIN = 5000


def _project_in_background(built, dens, frame, moved=None) -> dict:
    """Run index -> future of ``frame.enu_to_geodetic`` of its dense waypoints' east/north
    (``moved[r_i]`` (k, 2) where given, else their samples'), for the runs with at least
    :data:`PARALLEL_PROJECT_MIN` of them (empty: none)."""
    jobs = [(r_i, path, d) for r_i, ((_, _, _, path), d) in enumerate(zip(built, dens))
            if path is not None and d is not None and d.count >= PARALLEL_PROJECT_MIN]
    if not jobs:
        return {}
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=1)
    out = {}
    for r_i, path, d in jobs:
        if moved and r_i in moved:
            out[r_i] = pool.submit(frame.enu_to_geodetic, moved[r_i][:, 0].copy(), moved[r_i][:, 1].copy())
            continue
        idx = d.indices[1:-1]
        out[r_i] = pool.submit(frame.enu_to_geodetic, path.samples.east_m[idx], path.samples.north_m[idx])
    pool.shutdown(wait=False)  # the thread ends with its last job
    return out


@_without_gc  # the new mission's items
def _reassemble_stage(mission: Mission, runs: _Runs, items: _DenseItems) -> tuple:
    """The new mission (:func:`uavspline.mission.runs.reassemble`: DO items re-attached, DO_JUMP
    renumbered) and the runs' results with the output seqs of their dense waypoints."""
    new, origin = reassemble(mission, runs.split, items.dense_runs)
    # output seqs of each run's dense waypoints, in order
    dense_out = np.nonzero(origin < 0)[0]
    pos = 0
    final_runs = []
    for rr in items.run_results:
        k = 0 if rr.dense is None else rr.dense.count
        final_runs.append(RunResult(rr.run, rr.first_seq, rr.last_seq, rr.node_seqs, rr.path, rr.dense,
                                    rr.dense_enu, tuple(dense_out[pos:pos + k].tolist()), rr.start_seq))
        pos += k
    # not validated again here: every writer and uploader validates what it sends, and the tests
    # check that what smooth_mission returns passes
    return new, final_runs


@_without_gc  # a row per run, corner and outside turn
def _report_stage(mission, limits, opts, setup, runs, dense, items, new, final_runs, checks,
                  lap) -> SmoothMissionResult:
    """The JSON-ready report (schema in docs/mission.md), and the result that holds it."""
    guidance, lead_acc = items.guidance, items.lead_acc
    report = _report(mission, new, runs.split, final_runs, runs.frame, setup.lim, setup.tol_h, setup.tol_v,
                     dense.factor, opts.max_items, setup.min_spacing_m, setup.max_spacing_m,
                     checks.grade_rows)
    report["turns"] = opts.turns
    report["limits"]["turn_radius_source"] = getattr(limits, "turn_radius_source", "argument")
    report["placement"] = None if guidance is None else {
        "model": "ArduPlane L1 steady turn (uavspline.placement)", "acceptance_m": lead_acc,
        "ground_speed_m_s": guidance.ground_speed_m_s, "turn_efficiency": guidance.turn_efficiency,
        "l1_distance_m": guidance.l1_m, "lag_m": PLACEMENT_LAG_M,
        "window_m": PLACEMENT_WINDOW_LEADS * lead_acc, "offset_max_m": items.offsets_max,
        "exit_acceptance_m": float(np.clip(round(EXIT_LEAD_L1 * guidance.l1_m), 1, ACCEPTANCE_MAX_M)),
        "exit_waypoints": EXIT_LEAD_WAYPOINTS}
    report["outside_turns"] = _outside_turns_report(final_runs)
    report["outside_excursion_max_m"] = max((t["excursion_m"] for t in report["outside_turns"]),
                                            default=0.0)
    lap("report")
    # made before the collector resumes: the report's rows are collected once, by the caller
    return SmoothMissionResult(mission=new, original=mission, runs=tuple(final_runs), split=runs.split,
                               frame=runs.frame, tolerance_m=setup.tol_h * dense.factor,
                               warnings=tuple(checks.warnings), report=report, timings_s=lap.store)


def _constraints_stage(mission: Mission, limits, opts: SmoothOptions, fence, result) -> SmoothMissionResult:
    """The geofence and ``max_excursion_m`` on the smoothed mission. When the U-turns flown
    outside the lanes break one of them, the mission smoothed again with them inside, if that
    keeps to both (with a warning); else the error."""
    from uavspline.mission.fence import GeofenceError, check_smoothed

    t0 = time.perf_counter()
    max_excursion_m, turns = opts.max_excursion_m, opts.turns

    def check(r) -> None:
        check_smoothed(r, fence)
        if max_excursion_m is not None:
            _check_excursion(r, max_excursion_m)

    try:
        check(result)
    except InfeasibleError as exc:
        if turns == "inside" or (turns == "outside" and not result.report.get("outside_turns")):
            raise
        # the U-turns flown outside the lanes are what breaks the limit: fly them the other
        # way, inside the waypoints' hull, if that keeps to it
        inside = _smooth_stages(mission, limits, dataclasses.replace(opts, turns="inside"))
        try:
            check(inside)
        except InfeasibleError as exc_in:
            suffix = (f" (with the U-turns flown inside the lanes, as --turns inside; flown outside, "
                      f"near seq {exc.seq})")
            if isinstance(exc_in, GeofenceError):
                raise GeofenceError(exc_in.message + suffix, seq=exc_in.seq, zone=exc_in.zone) from None
            raise InfeasibleError(exc_in.message + suffix, seq=exc_in.seq) from None
        what = (f"the path left {exc.zone.name} near seq {exc.seq}" if isinstance(exc, GeofenceError)
                else exc.message)
        note = f"the U-turns are flown inside the lanes (as --turns inside): flown outside, {what}"
        result = dataclasses.replace(inside, warnings=inside.warnings + (note,),
                                     report=dict(inside.report, turns_forced="inside",
                                                 lane_order=result.report["lane_order"]))
    if fence:
        result.report["geofence"] = {"source": fence.source, "zones": [z.name for z in fence.zones],
                                     "inside": True, "turns": result.report.get("turns")}
    result.timings_s["constraints"] = time.perf_counter() - t0
    return result


def _check_excursion(result, max_excursion_m: float) -> None:
    """Raise :class:`InfeasibleError` when the smoothed mission leaves the drawn route by more
    than ``max_excursion_m`` (the excursion of :mod:`uavspline.mission.fidelity`: the largest distance
    from the dense route, sampled every 2.5 m, to the drawn route's polyline); record it in the
    report (``max_excursion``); it is :attr:`SmoothMissionResult.fidelity`'s, in the mission frame."""
    from uavspline.mission.fidelity import drawn_route

    radius = result.report["limits"]["turn_radius_m"]
    f = result.fidelity  # the one smooth prints and reports (computed once)
    if f is None:
        return  # nothing positioned: no path to leave the legs
    frame = result.frame
    result.report["max_excursion"] = {"limit_m": float(max_excursion_m), "excursion_m": f.excursion_m,
                                      "excursion_turn_radii": f.excursion_turn_radii}
    if f.excursion_m <= max_excursion_m:
        return
    route = drawn_route(result.original, frame)
    at = np.asarray(f.excursion_en, dtype=float)
    cand = np.arange(1 if route.from_home and len(route) > 1 else 0, len(route))
    k = cand[int(np.argmin(np.hypot(*(route.points_en[cand] - at).T)))]
    seq = int(route.seq[k])
    lat, lon, _ = frame.enu_to_geodetic(np.array([at[0]]), np.array([at[1]]), np.zeros(1))
    raise InfeasibleError(
        f"seq {seq}: the smoothed path leaves the drawn legs by {f.excursion_m:.1f} m near "
        f"{float(lat[0]):.6f}, {float(lon[0]):.6f} (--max-excursion {max_excursion_m:g} m) with a turn "
        f"radius of {radius:.1f} m", seq=seq)


def _outside_turns_report(runs) -> list:
    """One row per group of corners turned outside: its seqs, the planned turn, and how far
    the smoothed curve leaves the convex hull of the run's waypoints between its ends."""
    rows = []
    for rr in runs:
        p = rr.path
        if p is None or not p.outside_turns:
            continue
        from uavspline.geometry.turns import ConvexHullDistance  # only for runs turned outside

        S = p.samples
        hull = ConvexHullDistance(p.points[:, :2])  # one hull per run, not per turn
        for t in p.outside_turns:
            a, b = t.first_index, t.last_index
            # the samples with s_vertex[a] <= s <= s_vertex[b] (s is sorted); a single corner's
            # turn lies between it and the next node
            end = b if b > a else min(a + 1, len(p.s_vertex_m) - 1)
            i = int(np.searchsorted(S.s_m, p.s_vertex_m[a], side="left"))
            j = int(np.searchsorted(S.s_m, p.s_vertex_m[end], side="right"))
            exc = hull(np.column_stack([S.east_m[i:j], S.north_m[i:j]]))
            # a turn on the leg from a takeoff starts where the aircraft takes off
            first = rr.start_seq if (a == 0 and rr.start_seq is not None) else rr.node_seqs[a]
            rows.append({"first_seq": first, "last_seq": rr.node_seqs[b],
                         "seqs": list(rr.node_seqs[a:b + 1]), "words": list(t.words),
                         "radius_m": t.radius_m, "planned_length_m": t.length_m,
                         "inside_miss_m": t.inside_miss_m,
                         "excursion_m": float(exc.max()) if exc.size else 0.0})
    return rows


#: A corner smoothed inside (not turned outside) whose curve passes further than this many
#: turn radii from the drawn legs is "cut across": the path is no longer the mission drawn.
CUT_ACROSS_TURN_RADII = 2.0


def cut_across(report: dict) -> tuple[float, int] | None:
    """The worst corner the smoothed path cuts across, from a :func:`smooth_mission` report.

    Returns ``(deviation_m, seq)`` of the corner smoothed inside whose curve leaves the drawn
    legs furthest, when that is more than :data:`CUT_ACROSS_TURN_RADII` turn radii; None when
    every such corner stays closer. Corners of outside turns (bulbs beyond the lanes, which
    leave the legs on purpose and pass through their waypoints) are not counted.

    Examples
    --------
    >>> cut_across({"limits": {"turn_radius_m": 50.0}, "outside_turns": [],
    ...             "runs": [{"corner_deviation_m": [{"seq": 3, "deviation_m": 120.0}]}]})
    (120.0, 3)
    """
    radius = report["limits"]["turn_radius_m"]
    outside = {s for t in (report.get("outside_turns") or []) for s in t["seqs"]}
    # the fidelity turns leave the legs on purpose (beyond a corner, around a racetrack) and
    # pass every waypoint: there a corner is cut when its waypoint is missed
    key = "miss_m" if report.get("turns") == "fidelity" else "deviation_m"
    worst = max(((c.get(key, c["deviation_m"]), c["seq"]) for r in report["runs"]
                 for c in r.get("corner_deviation_m", ()) if c["seq"] not in outside), default=(0.0, None))
    return (float(worst[0]), int(worst[1])) if worst[0] > CUT_ACROSS_TURN_RADII * radius else None


def takeoff_origin(mission: Mission, index: int) -> int | None:
    """Index of the item where the aircraft is when the takeoff at ``index`` starts: the last
    positioned nav item before it (a quadplane taking off where it landed), else home (when it
    has a position); None when neither is known. ArduPlane ignores a takeoff's own lat/lon."""
    items = mission.items
    j = index - 1
    while j > 0 and not (items[j].is_nav and items[j].has_position):
        j -= 1
    if j > 0:
        return j
    home = items[0] if mission.has_home and items else None
    if home is not None and home.has_position and (home.lat_deg, home.lon_deg) != (0.0, 0.0):
        return 0
    return None


#: A leg between two anchors is flown as a curve when the direction an end must be met along
#: differs from the leg's by more than this (degrees).
LEG_TANGENT_MIN_DEG = 1.0


def _origin_after_takeoff(mission: Mission, index: int) -> int | None:
    """Where the aircraft took off (:func:`takeoff_origin`) when the nav item before ``index``
    is a takeoff; else None."""
    items = mission.items
    k = index - 1
    while k >= 0 and not items[k].is_nav:
        k -= 1
    if k >= 0 and items[k].command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF):
        return takeoff_origin(mission, k)
    return None


def climb_out_m(mission: Mission, index: int, origin: int, climb_rad: float) -> float:
    """Distance a NAV_TAKEOFF at ``index`` climbs straight from ``origin`` (an item index, from
    :func:`takeoff_origin`) before it is done: its altitude above the origin at the climb
    angle ``climb_rad``. ArduPlane holds the launch heading until the takeoff altitude."""
    items = mission.items
    to, at = items[index], items[origin]
    if origin == 0 and mission.has_home:
        # home's altitude is AMSL; relative and terrain frames count from it
        gain = to.alt_m - at.alt_m if to.frame in (0, 5) else to.alt_m
    else:
        gain = to.alt_m - at.alt_m if to.frame == at.frame else to.alt_m
    return max(0.0, float(gain)) / math.tan(climb_rad) if climb_rad > 0 else 0.0


def _positions_en(items, indices, frame) -> dict:
    """East/north (m) of the items at ``indices``, projected in one call, by item index."""
    idx = sorted(indices)
    e, n, _ = frame.geodetic_to_enu([items[i].lat_deg for i in idx], [items[i].lon_deg for i in idx],
                                    [0.0] * len(idx))
    return {i: np.array([x, y]) for i, x, y in zip(idx, e, n)}


def _unit_between(pos: dict):
    """``unit(a, b)``: the unit vector from item a to item b, None where they coincide."""
    def unit(a, b):
        d = pos[b] - pos[a]
        L = float(np.hypot(*d))
        return d / L if L > 0 else None
    return unit


def _run_successors(split: RunSplit) -> dict:
    """Node -> the node after it in its run (a leg ``(a, b)`` lies in a run iff
    ``after.get(a) == b``: nodes are in at most one run but as an end, and a run's last node
    has no successor in it)."""
    after = {}
    for r in split.runs:
        after.update(zip(r.nodes[:-1], r.nodes[1:]))
    return after


def _tangent_legs(mission: Mission, split: RunSplit, frame, climb_rad: float, entry: bool = False,
                  connectors=()):
    """Legs between two anchors (no run covers them) whose ends are flown along directions
    other than the leg's, so the straight leg would make a corner there.

    A leg's end must be met along a direction of its own when it is a DO_JUMP's target or
    source (the jump leg, see :func:`_end_tangents`) or the first waypoint after a takeoff
    (the climb-out); the leg from a NAV_TAKEOFF starts at the takeoff's origin along the
    climb-out (the direction to the leg's end) and must arrive at a jump target or source
    along the jump leg. Returns the legs ``[(a, b), ...]`` and, for the takeoff legs among
    them, ``{a: (origin index, climb-out distance m)}``.

    ``entry`` (the fidelity turns): the first waypoint after a takeoff is met along the leg
    that follows it, so the turn onto that leg is made on the takeoff leg, before it.
    ``connectors`` (:func:`uavspline.mission.runs.jump_connectors`): their targets are met
    along the leg that leaves them (the connector arrives that way), their sources along the
    leg that reaches them.
    """
    items = mission.items
    after = _run_successors(split)
    free = [leg for leg in split.legs if after.get(leg[0]) != leg[1]]  # legs no run covers
    node_set = _node_set(split)
    # a takeoff without a position (0/0: ArduPlane ignores it anyway) is no node: its leg runs
    # from the origin to the next nav item, when only DO items lie between
    targets = None
    for k, it in enumerate(items):
        if it.command != NAV_TAKEOFF or k in node_set:
            continue
        if targets is None:
            targets = jump_targets(mission)
        b = k + 1
        # a DO item a DO_JUMP targets is where the jump arrives: the leg's dense waypoints would
        # come after it and be flown on every jump, so no curve crosses it (as split_runs does)
        while b < len(items) and not items[b].is_nav and items[b].command not in (DO_JUMP, DO_LAND_START) \
                and b not in targets:
            b += 1
        if b < len(items) and b in node_set:
            free.append((k, b))
    if not free:
        return [], {}
    depart, arrive = _jump_ends(mission, node_set, connectors)
    entered = {t for _, t, _ in connectors}  # targets met along their own next leg
    onward = {}  # the node after b, for the leg that follows a takeoff leg's end
    if entry or entered:
        succ = dict(split.legs)
        onward = {b: after.get(b, succ.get(b)) for _, b in free}
        onward = {b: c for b, c in onward.items() if c is not None}
    wanted = set(onward.values())
    for a, b in free:
        wanted.update((a, b))
        for d in (depart, arrive):
            for key in (a, b):
                if key in d:
                    wanted.add(d[key])
    origins = {}
    for a, b in free:
        o = _origin_after_takeoff(mission, a)
        if o is not None:
            origins[a] = ("after", o)
        if items[a].command == NAV_TAKEOFF:
            o = takeoff_origin(mission, a)
            if o is not None:
                origins[a] = ("takeoff", o)
        if a in origins:
            wanted.add(origins[a][1])
    unit = _unit_between(_positions_en(items, wanted, frame))

    def differs(u, v):
        return u is not None and v is not None and \
            float(np.dot(u, v)) < math.cos(math.radians(LEG_TANGENT_MIN_DEG))

    legs, climb = [], {}
    for a, b in free:
        end = None
        if items[b].command == NAV_WAYPOINT and JUMP_TANGENTS:
            end = unit(b, depart[b]) if b in depart else unit(arrive[b], b) if b in arrive else None
        if end is None and items[b].command == NAV_WAYPOINT and b in onward \
                and (b in entered or (entry and items[a].command == NAV_TAKEOFF)):
            end = unit(b, onward[b])
        if items[a].command == NAV_TAKEOFF:
            if a in origins and differs(unit(origins[a][1], b), end):
                o = origins[a][1]
                legs.append((a, b))
                climb[a] = (o, climb_out_m(mission, a, o, climb_rad))
            continue
        start = None
        if items[a].command == NAV_WAYPOINT:
            if JUMP_TANGENTS and a in arrive:
                start = unit(arrive[a], a)
            elif JUMP_TANGENTS and a in depart:
                start = unit(a, depart[a])
            elif a in origins and origins[a][0] == "after":
                start = unit(origins[a][1], a)
        leg = unit(a, b)
        if differs(start, leg) or differs(end, leg):
            legs.append((a, b))
    return legs, climb


def _takeoff_legs_joined(mission: Mission, split: RunSplit, climb_outs: dict) -> RunSplit:
    """``split`` with each takeoff's leg (a run of two nodes from the takeoff, flown from where
    the aircraft takes off) joined to the run that starts at its first waypoint: that waypoint
    becomes an interior node, its corner turned like any other (inside within its pass
    distance, else beyond it), not a turn squeezed into the end of the climb-out."""
    items = mission.items
    starts = {r.nodes[0]: i for i, r in enumerate(split.runs)}
    # a DO_JUMP's target or source stays an item of its own (the jump goes to it)
    jumps = set(chain.from_iterable(jump_legs(mission, _node_set(split))))
    drop, joined = set(), {}
    for i, r in enumerate(split.runs):
        if len(r.nodes) != 2 or r.nodes[0] not in climb_outs:
            continue
        a = r.nodes[1]
        j = starts.get(a)
        # (a takeoff without a position makes its first waypoint a segment's first node: a
        # run end for that reason only)
        if j is None or j == i or split.anchors.get(a) not in ("after-takeoff", "run-end") \
                or items[a].command != NAV_WAYPOINT or a in jumps:
            continue
        nxt = split.runs[j]
        if nxt.frame != r.frame or len(nxt.nodes) < 2:
            continue
        joined[i] = Run(nodes=(r.nodes[0],) + tuple(nxt.nodes), frame=nxt.frame)
        drop.add(j)
    if not joined:
        return split
    runs = tuple(joined.get(i, r) for i, r in enumerate(split.runs) if i not in drop)
    return RunSplit(runs=runs, anchors=split.anchors, trailing=split.trailing, legs=split.legs)


def _joined_tangents(split: RunSplit, built, r_i: int, t0, t1):
    """End directions of the two-node run ``r_i``: where another run's curve (already in
    ``built``) ends at its first node or starts at its last one, the direction that curve
    really has there (a run's curve may not meet its nominal end direction: the bounding
    widens a turn that has no room), so the two join without a corner; else ``t0``, ``t1``."""
    a, b = split.runs[r_i].nodes
    # the neighbours are the runs just before and after it (runs are in mission order)
    for k, node, u in ((r_i - 1, a, 1.0), (r_i + 1, b, 0.0)):
        if not 0 <= k < len(split.runs) or built[k] is None or built[k][3] is None:
            continue
        other = split.runs[k]
        if (other.nodes[-1] if u == 1.0 else other.nodes[0]) != node:
            continue
        d = np.asarray(built[k][3].horizontal.curve(u, 1), dtype=float)
        if u == 1.0:
            t0 = d / float(np.hypot(*d))
        else:
            t1 = d / float(np.hypot(*d))
    return t0, t1


def _end_tangents(mission: Mission, split: RunSplit, frame, entry: bool = False) -> dict:
    """Run index -> (start direction, end direction) for runs ending at a waypoint flown through.

    A run ends at an anchor; when the anchor is a plain NAV_WAYPOINT the aircraft flies
    through it (a DO_JUMP target, a pinned waypoint, the waypoint a DO_JUMP leaves from), so
    the curve should not make a corner there. Directions (unit east/north vectors, None to keep
    the leg's): the bisector of the two legs when a run continues on the other side; the
    direction of the straight leg flown on the other side otherwise (an unsmoothed leg between
    two anchors; the DO_JUMP leg at its source and target, for the runs on both sides: a target
    is arrived at from its predecessor once and along the jump leg on every repeat, a source is
    left along the jump leg on every repeat and towards its successor once); after a takeoff,
    the direction from where the aircraft took off (home, or where a quadplane landed before).
    """
    items = mission.items
    if not split.runs:
        return {}
    succ = dict(split.legs)
    pred = {b: a for a, b in split.legs}
    after = _run_successors(split)
    node_set = _node_set(split)
    # DO_JUMP: the node it leaves from (the nav item right before it) and the node it arrives at
    connectors = [(r.nodes[0], r.nodes[1], r.before) for r in split.runs if r.before is not None]
    depart, arrive = _jump_ends(mission, node_set, connectors)
    entered = {t for _, t, _ in connectors}
    # a run that starts right after a takeoff is flown from where the aircraft took off (ArduPlane
    # ignores the takeoff's lat/lon): home, or the node before a quadplane's second takeoff
    took_off = {}
    for run in split.runs:
        A = run.nodes[0]
        origin = _origin_after_takeoff(mission, A)
        if origin is not None:
            took_off[A] = origin
    # only the run ends and their neighbours are looked at: project just those
    nodes = set()
    for run in split.runs:
        A, B = run.nodes[0], run.nodes[-1]
        nodes.update((A, run.nodes[1], run.nodes[-2], B))
        for d, key in ((pred, A), (arrive, A), (depart, A), (took_off, A), (succ, B), (depart, B),
                       (arrive, B), (after, B)):
            if key in d:
                nodes.add(d[key])
    unit = _unit_between(_positions_en(items, nodes, frame))

    def bisector(u, v):
        if u is None or v is None:
            return None
        b = u + v
        L = float(np.hypot(*b))
        return b / L if L > 1e-6 else None

    out = {}
    for r_i, run in enumerate(split.runs):
        A, second, before_last, B = run.nodes[0], run.nodes[1], run.nodes[-2], run.nodes[-1]
        t0 = t1 = None
        if run.before is not None:
            # a jump connector: leaves its source along the leg that reached it, arrives at its
            # target along the leg that leaves it
            nxt = after.get(B, succ.get(B))
            out[r_i] = (unit(pred[A], A) if A in pred else None, unit(B, nxt) if nxt is not None else None)
            continue
        # a DO_JUMP's source or target is passed once per repeat along the jump leg: that
        # direction wins over the bisector, which would fit only the one pass in seq order
        if items[A].command == NAV_WAYPOINT:
            if A in entered:
                # a connector's target: every arrival (the connector's, the first) comes along
                # the leg that leaves it
                t0 = unit(A, second)
            elif A in arrive and JUMP_TANGENTS:
                t0 = unit(arrive[A], A)
            elif A in depart and JUMP_TANGENTS:
                # the exit after the last pass leaves the jump's source along the jump leg
                t0 = unit(A, depart[A])
            elif A in took_off:
                # after a takeoff: along the leg from where the aircraft took off, or (entry)
                # along its own first leg, the takeoff leg's curve having turned onto it
                t0 = None if entry else unit(took_off[A], A)
            elif A in pred:
                p = pred[A]
                t0 = bisector(unit(p, A), unit(A, second)) if after.get(p) == A else unit(p, A)
        if items[B].command == NAV_WAYPOINT:
            if B in depart and JUMP_TANGENTS:
                t1 = unit(B, depart[B])
            elif B in arrive and JUMP_TANGENTS:
                # the first arrival at the jump's target comes in along the jump leg too
                t1 = unit(arrive[B], B)
            elif B in entered:
                # a connector's target, first arrival: along the leg that leaves it, too
                q = after.get(B, succ.get(B))
                t1 = unit(B, q) if q is not None else None
            elif B in succ:
                q = succ[B]
                t1 = bisector(unit(before_last, B), unit(B, q)) if after.get(B) == q else unit(B, q)
        if t0 is not None or t1 is not None:
            out[r_i] = (t0, t1)
    return out


def _jump_ends(mission: Mission, node_set, connectors) -> tuple[dict, dict]:
    """The DO_JUMP legs' ends: {source: target}, {target: source}, first jump of each, without
    the jumps ``connectors`` close with a curve of their own (their ends are met along the
    drawn legs)."""
    closed = {(k, t) for k, t, _ in connectors}
    depart, arrive = {}, {}
    for k, t in jump_legs(mission, node_set):
        if (k, t) in closed:
            continue
        depart.setdefault(k, t)
        arrive.setdefault(t, k)
    return depart, arrive


def _grades(mission: Mission, split: RunSplit, built, lim) -> tuple[list, list]:
    """Legs whose climb or descent exceeds the limits: messages and report rows."""
    from operator import attrgetter

    items = mission.items
    in_run = {}
    within = set()  # legs inside runs whose smoothed grades are within the limits
    for run, seqs, pts, path in built:
        if path is None:
            continue
        grades = list(map(attrgetter("index", "climb_rad", "descent_rad"), path.grades))
        g = np.array(grades, dtype=float).reshape(-1, 3)
        ok = ~((g[:, 1] > lim["climb_rad"] + 1e-9) | (g[:, 2] > lim["sink_rad"] + 1e-9))
        nodes = run.nodes
        keys = [(nodes[i], nodes[i + 1]) for i, _, _ in grades]
        within.update(k for k, good in zip(keys, ok.tolist()) if good)
        in_run.update((k, (c, d)) for k, (_, c, d), good in zip(keys, grades, ok.tolist()) if not good)
    frame = None
    rows, msgs = [], []
    for a, b in split.legs:
        if (a, b) in within:
            continue  # neither a row nor a message (the checks below would find nothing)
        if items[b].command in (NAV_VTOL_LAND, NAV_VTOL_TAKEOFF) or items[a].command == NAV_VTOL_LAND:
            continue  # flown vertically as a multicopter: no fixed-wing grade
        if (a, b) in in_run:
            climb, descent = in_run[(a, b)]
            how = "smoothed"
        else:
            if frame is None:
                from uavspline.mission.geo import frame_for_mission
                frame = frame_for_mission(mission)
            e, n, _ = frame.geodetic_to_enu([items[a].lat_deg, items[b].lat_deg],
                                            [items[a].lon_deg, items[b].lon_deg], [0.0, 0.0])
            dist = float(np.hypot(e[1] - e[0], n[1] - n[0]))
            dalt = items[b].alt_m - items[a].alt_m
            ang = math.atan2(abs(dalt), dist) if (dist > 0 or dalt != 0) else 0.0
            climb, descent = (ang, 0.0) if dalt > 0 else (0.0, ang)
            how = "as drawn"
        for kind, ang, limit in (("climb", climb, lim["climb_rad"]), ("descent", descent, lim["sink_rad"])):
            if ang > limit + 1e-9:
                rows.append({"from_seq": items[a].seq, "to_seq": items[b].seq, "kind": kind,
                             "angle_deg": math.degrees(ang), "limit_deg": math.degrees(limit),
                             "path": how})
                msgs.append(f"leg {items[a].seq}->{items[b].seq}: {kind} {math.degrees(ang):.1f}° "
                            f"({how}) exceeds the {math.degrees(limit):.1f}° limit")
    return msgs, rows


def _report(mission, new, split, runs, frame, lim, tol_h, tol_v, factor, max_items, min_sp, max_sp,
            grade_rows) -> dict:
    run_rows = []
    dev_max, dev_sum, dev_len = 0.0, 0.0, 0.0
    len_in, len_out = 0.0, 0.0
    bound, bound3, dense_total = 0.0, 0.0, 0
    for rr in runs:
        row = {"first_seq": rr.first_seq, "last_seq": rr.last_seq, "node_seqs": list(rr.node_seqs),
               "frame": rr.run.frame, "dense_seqs": list(rr.dense_seqs),
               "start_seq": rr.first_seq if rr.start_seq is None else rr.start_seq}
        if rr.path is None:
            row["smoothed"] = False
            run_rows.append(row)
            continue
        p, d = rr.path, rr.dense
        poly = float(np.sum(np.hypot(*np.diff(p.points[:, :2], axis=0).T)))
        corner_dev = p.corner_deviation_m
        row.update({
            "smoothed": True,
            "horizontal": _spline_dict(p.horizontal),
            "vertical": _spline_dict(p.vertical),
            "s_vertex_m": p.s_vertex_m.tolist(),
            "length_m": p.length_m, "polyline_length_m": poly,
            "deviation_max_m": float(corner_dev.max()), "deviation_mean_m": p.deviation_mean_m,
            "corner_deviation_m": [{"seq": s, "deviation_m": v, "miss_m": w} for s, v, w in
                                   zip(rr.node_seqs, np.asarray(corner_dev, dtype=float).tolist(),
                                       np.asarray(p.miss_m, dtype=float).tolist())],
            "dense_count": d.count, "lower_bound": d.lower_bound, "lower_bound_3d": d.lower_bound_3d,
            "lower_bound_spacing": d.lower_bound_spacing,
            "dense_deviation_h_max_m": d.deviation_h_max_m, "dense_deviation_v_max_m": d.deviation_v_max_m,
            "spacing_min_m": d.spacing_min_m, "spacing_max_m": d.spacing_max_m,
            "tolerance_met": d.tolerance_met,
        })
        run_rows.append(row)
        dev_max = max(dev_max, float(corner_dev.max()))
        dev_sum += p.deviation_mean_m * p.length_m
        dev_len += p.length_m
        len_in += poly
        len_out += p.length_m
        bound += d.lower_bound
        bound3 += d.lower_bound_3d
        dense_total += d.count
    return {
        "schema": "uavspline.smooth/1",  # the report format's name, not a module path
        "frame": frame.to_dict() if frame is not None else None,
        "limits": {(k[:-4] + "_deg" if k.endswith("_rad") else k): (math.degrees(v) if k.endswith("_rad") else v)
                   for k, v in lim.items()},
        "tolerance_m": tol_h * factor, "tolerance_v_m": tol_v * factor,
        "tolerance_requested_m": tol_h, "max_items": int(max_items),
        "min_spacing_m": float(min_sp), "max_spacing_m": float(max_sp),
        "items_in": len(mission), "items_out": len(new),
        "dense_item_count": dense_total, "lower_bound": bound, "lower_bound_3d": bound3,
        "deviation_max_m": dev_max, "deviation_mean_m": (dev_sum / dev_len) if dev_len else 0.0,
        "length_in_m": len_in, "length_out_m": len_out,
        "anchors": [{"seq": mission.items[i].seq, "reason": r} for i, r in sorted(split.anchors.items())],
        "grades": grade_rows,
        "runs": run_rows,
    }
