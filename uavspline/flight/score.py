"""Flight scoring: how far a flown track strayed from the path the vehicle was given.

Two entry points. :func:`score_log` scores a real flight log the way ``logcheck`` does: every
AUTO segment against the mission the vehicle held while flying it
(:mod:`uavspline.flight.segments`), with the tracking definition of the team's ``fidelity.md`` (the
held mission's positioned nav items, seq >= 1, as written; the window from MISSION_CURRENT
reaching the second of them to the first LAND / DO_LAND_START), plus each segment's fidelity
to the drawn mission (:mod:`uavspline.mission.fidelity`). :func:`score_flight` scores one track against
one mission with the definition below (DO_JUMP legs and takeoffs at home by default), which the
flight model (:mod:`uavspline.flight.flysim`) and its tests use.

The :func:`score_flight` definition (with ``jump_legs=False, takeoff_at_home=False`` it is the
one of the ``sitl_logs/README.md`` table, reproduced by the tests):

* **Frame.** Azimuthal equidistant projection (:class:`uavspline.mission.geo.LocalFrame`: pyproj
  ``aeqd``, WGS84) centred on the first
  *positioned* nav item of the mission, not counting the home item (seq 0 on ArduPilot).
  Never centre on seq 0: ArduPilot rewrites it with its own home, which can still be 0/0 when
  the mission is uploaded before the GPS fix.
* **Path.** The polyline through the mission's positioned nav items (NAV_* commands with a
  non-zero lat/lon, home excluded) in seq order: the mission as drawn; plus each DO_JUMP's
  leg, from the nav item before the jump to the first nav item at or after its target: the
  vehicle was given that leg too and flies it on every repeat. Without jump legs a mission
  that loops back (a survey flown twice, a circuit) would score every lap's return leg as a
  stray of hundreds of metres. ``plan_path(..., jumps=False)`` scores the polyline alone.
  A NAV_TAKEOFF or NAV_VTOL_TAKEOFF vertex sits where the aircraft is when it takes off: at
  home (when the mission has a home with a position) or at the vertex before it (a quadplane
  taking off again where it landed). ArduPlane ignores a takeoff's lat/lon and flies the next
  leg from there (``takeoff_at_home=False``: at the item's own lat/lon).
* **Window.** From the first MISSION_CURRENT beyond the first positioned nav item (that item
  is done, the aircraft is on the path) to the first MISSION_CURRENT at or beyond the start of
  the landing (DO_LAND_START, else the first NAV_LAND or NAV_RETURN_TO_LAUNCH), or the end of
  the log. Without
  mission progress in the log, the whole track.
* **Distance.** For each track sample (GLOBAL_POSITION_INT) in the window, the horizontal
  distance to the nearest point of the path; reported as p50 / p95 / max.
* **Altitude error.** Flown altitude minus the planned altitude at that nearest point (linear
  between the two items of the leg, in the mission's altitude frame: above home for relative
  frames, AMSL for global ones; terrain frames are compared above home).
* **Roll saturation.** Fraction of the ATTITUDE samples in the window with
  |roll| >= 95 % of ROLL_LIMIT_DEG (the log's PARAM_VALUE when present, else the caller's value).
* **Corners.** Every interior vertex of the path turning by more than 1 degree. Track samples
  are assigned to their nearest vertex; a corner's ``overshoot_m`` is the largest distance to
  the path among its samples on the outside of the turn, ``cut_m`` on the inside.

Pure numerics: arrays in, a :class:`FlightScore` out; no I/O.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from uavspline.errors import InputError
from uavspline.mission.model import (
    DO_LAND_START,
    FRAME_ALT_REFERENCE,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_VTOL_TAKEOFF,
    Mission,
)

#: |roll| at or above this fraction of the roll limit counts as sitting on the limit.
SATURATION_FRACTION = 0.95
#: ArduPlane's default ROLL_LIMIT_DEG, used when neither the log nor the caller gives one.
DEFAULT_ROLL_LIMIT_DEG = 45.0
_CORNER_MIN_TURN_RAD = np.radians(1.0)


# --------------------------------------------------------------------------------------------
# projection
# --------------------------------------------------------------------------------------------

class LocalProjection:
    """Azimuthal equidistant projection centred on (lat0, lon0): lat/lon <-> east/north metres.

    A thin adapter over :class:`uavspline.mission.geo.LocalFrame` (the project's one local frame), with
    (n, 2) arrays in and out.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float):
        from uavspline.mission.geo import LocalFrame

        self.frame = LocalFrame(float(lat0_deg), float(lon0_deg))
        self.lat0_deg = self.frame.lat0_deg
        self.lon0_deg = self.frame.lon0_deg

    def to_en(self, lat_deg, lon_deg) -> np.ndarray:
        """(n,) lat, lon in degrees -> (n, 2) east, north in metres."""
        e, n, _ = self.frame.geodetic_to_enu(np.atleast_1d(lat_deg), np.atleast_1d(lon_deg))
        return np.column_stack([e, n])

    def to_latlon(self, en) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) east, north in metres -> (lat_deg, lon_deg), each (n,)."""
        en = np.asarray(en, float).reshape(-1, 2)
        lat, lon, _ = self.frame.enu_to_geodetic(en[:, 0], en[:, 1])
        return lat, lon


# --------------------------------------------------------------------------------------------
# the planned path
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PlanPath:
    """The path a mission gives the vehicle, as scored.

    Attributes
    ----------
    seqs : (m,) seq of each vertex (positioned nav items, home excluded, seq order).
    lat_deg, lon_deg, alt_m : (m,) the items' positions; altitude in the mission's frame.
    alt_reference : ``"relative"``, ``"amsl"`` or ``"terrain"`` (of the first vertex).
    en : (m, 2) east/north metres in ``projection``.
    land_start_seq : seq where the landing starts (DO_LAND_START, else the first NAV_LAND or
        NAV_RETURN_TO_LAUNCH), or None.
    jump_seqs : (k, 2) (from, to) seqs of the DO_JUMP legs.
    jump_en : (k, 2, 2) their end points, east/north metres.
    jump_alt_m : (k, 2) their end altitudes.
    """

    seqs: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    alt_reference: str
    en: np.ndarray
    projection: LocalProjection
    land_start_seq: int | None
    jump_seqs: np.ndarray = field(default_factory=lambda: np.empty((0, 2), np.int64))
    jump_en: np.ndarray = field(default_factory=lambda: np.empty((0, 2, 2)))
    jump_alt_m: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))


def plan_path(mission: Mission, projection: LocalProjection | None = None,
              jumps: bool = True, takeoff_at_home: bool = True,
              commands: frozenset[int] | None = None) -> PlanPath:
    """The scored path of a mission (see the module docstring); ``jumps`` adds the DO_JUMP legs,
    ``takeoff_at_home`` puts takeoff vertices at home; ``commands``, when given, are the MAV_CMDs
    that make a vertex (with lat/lon not both 0) instead of every positioned NAV command.

    Raises
    ------
    InputError
        When the mission has fewer than two positioned nav items.
    """
    if commands is None:
        def positioned(it):
            return it.has_position
    else:
        def positioned(it):
            return (it.command in commands and not (it.lat_deg == 0.0 and it.lon_deg == 0.0)
                    and np.isfinite(it.lat_deg) and np.isfinite(it.lon_deg))
    items = [it for it in mission.items
             if positioned(it) and not (mission.has_home and it.seq == 0)]
    if len(items) < 2:
        raise InputError(f"mission has {len(items)} positioned nav item(s) besides home; "
                         "a path needs at least 2")
    lat = np.array([it.lat_deg for it in items])
    lon = np.array([it.lon_deg for it in items])
    home = mission.home if mission.has_home else None
    if takeoff_at_home:
        # the aircraft takes off where it is: at home, or where it landed before
        where = (home.lat_deg, home.lon_deg) if (home is not None and home.has_position and
                                                 (home.lat_deg, home.lon_deg) != (0.0, 0.0)) else None
        for i, it in enumerate(items):
            if it.command in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF):
                if i > 0:
                    lat[i], lon[i] = lat[i - 1], lon[i - 1]
                elif where is not None:
                    lat[i], lon[i] = where
    if projection is None:
        projection = LocalProjection(lat[0], lon[0])
    land = [it.seq for it in mission.items if it.command == DO_LAND_START]
    if not land:
        land = [it.seq for it in mission.items if it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH)]
    en = projection.to_en(lat, lon)
    alt = np.array([it.alt_m for it in items], dtype=float)
    where = {id(it): i for i, it in enumerate(items)}
    index = [where.get(id(it)) for it in mission.items]
    legs = []
    if jumps:
        from uavspline.mission.runs import jump_legs

        nodes = [k for k, i in enumerate(index) if i is not None]
        for a, b in jump_legs(mission, nodes):
            ia, ib = index[a], index[b]
            if abs(ia - ib) != 1:  # a jump to the next item is a leg of the polyline already
                legs.append((ia, ib))
    ia = np.array([a for a, _ in legs], dtype=np.int64)
    ib = np.array([b for _, b in legs], dtype=np.int64)
    return PlanPath(
        seqs=np.array([it.seq for it in items], dtype=np.int64), lat_deg=lat, lon_deg=lon,
        alt_m=alt, alt_reference=FRAME_ALT_REFERENCE.get(items[0].frame, "relative"),
        en=en, projection=projection, land_start_seq=land[0] if land else None,
        jump_seqs=np.column_stack([[items[a].seq for a in ia], [items[b].seq for b in ib]]
                                  ).astype(np.int64).reshape(-1, 2),
        jump_en=np.stack([en[ia], en[ib]], axis=1).reshape(-1, 2, 2),
        jump_alt_m=np.column_stack([alt[ia], alt[ib]]).reshape(-1, 2))


# --------------------------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------------------------

def nearest_on_polyline(points: np.ndarray, vertices: np.ndarray, chunk: int = 4096):
    """Nearest point of a polyline to each point.

    Parameters
    ----------
    points : (n, 2) metres.
    vertices : (m, 2) metres, m >= 2.

    Returns
    -------
    dist : (n,) distance in metres.
    seg : (n,) index of the segment (vertices[seg] -> vertices[seg + 1]).
    t : (n,) position along that segment in [0, 1].
    """
    P = np.asarray(points, float).reshape(-1, 2)
    V = np.asarray(vertices, float).reshape(-1, 2)
    A, D = V[:-1], np.diff(V, axis=0)
    L2 = np.einsum("ij,ij->i", D, D)
    L2safe = np.where(L2 > 0, L2, 1.0)
    dist = np.empty(len(P))
    seg = np.empty(len(P), dtype=np.int64)
    tt = np.empty(len(P))
    step = max(1, chunk * 64 // max(len(A), 1))
    for s in range(0, len(P), step):
        p = P[s:s + step]
        w = p[:, None, :] - A[None, :, :]
        t = np.clip(np.einsum("nmk,mk->nm", w, D) / L2safe, 0.0, 1.0)
        t = np.where(L2 > 0, t, 0.0)
        q = w - t[..., None] * D[None]
        d2 = np.einsum("nmk,nmk->nm", q, q)
        k = np.argmin(d2, axis=1)
        r = np.arange(len(p))
        dist[s:s + step] = np.sqrt(d2[r, k])
        seg[s:s + step] = k
        tt[s:s + step] = t[r, k]
    return dist, seg, tt


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CornerScore:
    """How the aircraft flew one corner of the path."""

    seq: int
    turn_deg: float
    overshoot_m: float
    cut_m: float
    samples: int
    east_m: float
    north_m: float

    @property
    def worst_m(self) -> float:
        return max(self.overshoot_m, self.cut_m)


@dataclass(frozen=True, eq=False)
class FlightScore:
    """Scores of one flight against its path (definition in the module docstring)."""

    distance_p50_m: float
    distance_p95_m: float
    distance_max_m: float
    alt_error_p50_m: float
    alt_error_p95_m: float
    alt_error_max_m: float
    alt_error_mean_m: float
    roll_saturation: float
    roll_limit_deg: float
    roll_limit_source: str
    corners: tuple[CornerScore, ...]
    t_start_s: float
    t_end_s: float
    samples: int
    origin_lat_deg: float
    origin_lon_deg: float
    # arrays for plots and further analysis (not part of to_dict)
    track_t_s: np.ndarray = field(repr=False)
    track_en: np.ndarray = field(repr=False)
    track_distance_m: np.ndarray = field(repr=False)
    track_roll_deg: np.ndarray = field(repr=False)
    plan: PlanPath = field(repr=False)

    @property
    def worst_corner(self) -> CornerScore | None:
        return max(self.corners, key=lambda c: c.worst_m) if self.corners else None

    def to_dict(self) -> dict[str, Any]:
        """The scalar scores and the corners, JSON-ready."""
        w = self.worst_corner
        return {
            "distance_m": {"p50": self.distance_p50_m, "p95": self.distance_p95_m,
                           "max": self.distance_max_m},
            "alt_error_m": {"p50": self.alt_error_p50_m, "p95": self.alt_error_p95_m,
                            "max": self.alt_error_max_m, "mean": self.alt_error_mean_m},
            "roll_saturation": self.roll_saturation,
            "roll_limit_deg": self.roll_limit_deg,
            "roll_limit_source": self.roll_limit_source,
            "window_s": [self.t_start_s, self.t_end_s],
            "samples": self.samples,
            "origin": {"lat_deg": self.origin_lat_deg, "lon_deg": self.origin_lon_deg},
            "worst_corner_seq": None if w is None else w.seq,
            "corners": [{"seq": c.seq, "turn_deg": c.turn_deg, "overshoot_m": c.overshoot_m,
                         "cut_m": c.cut_m, "samples": c.samples} for c in self.corners],
        }


# --------------------------------------------------------------------------------------------
# scoring
# --------------------------------------------------------------------------------------------

def scoring_window(plan: PlanPath, current_t_s=None, current_seq=None,
                   t_min: float = -np.inf, t_max: float = np.inf) -> tuple[float, float]:
    """(t_start, t_end) in flight seconds: from past the first positioned item to the landing."""
    if current_t_s is None or len(current_t_s) == 0:
        return float(t_min), float(t_max)
    ct = np.asarray(current_t_s, float)
    cs = np.asarray(current_seq, np.int64)
    past = np.flatnonzero(cs > plan.seqs[0])
    if past.size == 0:
        return float(t_min), float(t_max)
    i0 = past[0]
    t0 = float(ct[i0])
    t1 = float(t_max)
    if plan.land_start_seq is not None:
        landing = np.flatnonzero((cs >= plan.land_start_seq) & (np.arange(len(cs)) >= i0))
        if landing.size:
            t1 = float(ct[landing[0]])
    return t0, t1


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else float("nan")


def score_track(plan: PlanPath, t_s, lat_deg, lon_deg, alt_m, att_t_s, roll_rad,
                roll_limit_deg: float, roll_limit_source: str = "argument",
                window: tuple[float, float] | None = None) -> FlightScore:
    """Score a track against a path.

    Parameters
    ----------
    plan : the path (:func:`plan_path`).
    t_s, lat_deg, lon_deg, alt_m : (n,) the track; ``alt_m`` in the plan's altitude reference.
    att_t_s, roll_rad : (k,) the attitude samples.
    roll_limit_deg : the bank limit the saturation is measured against (> 0).
    window : (t_start, t_end) flight seconds; None for the whole track.

    Raises
    ------
    InputError
        On mismatched shapes, a non-positive roll limit, or no track samples in the window.
    """
    t = np.asarray(t_s, float)
    lat, lon, alt = (np.asarray(a, float) for a in (lat_deg, lon_deg, alt_m))
    if not (t.shape == lat.shape == lon.shape == alt.shape) or t.ndim != 1:
        raise InputError("track arrays t_s, lat_deg, lon_deg, alt_m must have one shape (n,)")
    at, roll = np.asarray(att_t_s, float), np.asarray(roll_rad, float)
    if at.shape != roll.shape:
        raise InputError("attitude arrays att_t_s and roll_rad must have one shape")
    if not (np.isfinite(roll_limit_deg) and roll_limit_deg > 0):
        raise InputError(f"roll_limit_deg must be > 0, got {roll_limit_deg}")
    t0, t1 = window if window is not None else (-np.inf, np.inf)
    sel = (t >= t0) & (t <= t1)
    if not sel.any():
        raise InputError(f"no track samples in the scoring window [{t0:.1f}, {t1:.1f}] s "
                         f"(track has {t.size})")
    t, lat, lon, alt = t[sel], lat[sel], lon[sel], alt[sel]
    en = plan.projection.to_en(lat, lon)
    dist, seg, u = nearest_on_polyline(en, plan.en)
    alt_plan = plan.alt_m[seg] + u * (plan.alt_m[seg + 1] - plan.alt_m[seg])
    for (a, b), (za, zb) in zip(plan.jump_en, plan.jump_alt_m):
        dj, _, uj = nearest_on_polyline(en, np.stack([a, b]))
        closer = dj < dist
        dist = np.where(closer, dj, dist)
        alt_plan = np.where(closer, za + uj * (zb - za), alt_plan)
    alt_err = alt - alt_plan
    asel = (at >= t[0]) & (at <= t[-1]) if window is not None else np.ones(at.shape, bool)
    r_deg = np.degrees(np.abs(roll[asel]))
    sat = float(np.mean(r_deg >= SATURATION_FRACTION * roll_limit_deg)) if r_deg.size else 0.0
    roll_on_track = (np.degrees(np.interp(t, at, roll)) if at.size else np.zeros_like(t))

    corners = _corners(plan, en, dist, seg, u)
    return FlightScore(
        distance_p50_m=_pct(dist, 50), distance_p95_m=_pct(dist, 95),
        distance_max_m=float(dist.max()),
        alt_error_p50_m=_pct(np.abs(alt_err), 50), alt_error_p95_m=_pct(np.abs(alt_err), 95),
        alt_error_max_m=float(np.abs(alt_err).max()), alt_error_mean_m=float(alt_err.mean()),
        roll_saturation=sat, roll_limit_deg=float(roll_limit_deg),
        roll_limit_source=roll_limit_source, corners=corners,
        t_start_s=float(t[0]), t_end_s=float(t[-1]), samples=int(t.size),
        origin_lat_deg=plan.projection.lat0_deg, origin_lon_deg=plan.projection.lon0_deg,
        track_t_s=t, track_en=en, track_distance_m=dist, track_roll_deg=roll_on_track, plan=plan)


def _corners(plan: PlanPath, en: np.ndarray, dist: np.ndarray, seg: np.ndarray, u: np.ndarray) -> tuple[CornerScore, ...]:
    V = plan.en
    if len(V) < 3:
        return ()
    # nearest vertex of every sample
    d2 = ((en[:, None, :] - V[None, :, :]) ** 2).sum(axis=2) if len(V) * len(en) < 4e7 else None
    if d2 is None:
        near = np.empty(len(en), dtype=np.int64)
        for s in range(0, len(en), 2048):
            near[s:s + 2048] = np.argmin(((en[s:s + 2048, None, :] - V[None]) ** 2).sum(2), 1)
    else:
        near = np.argmin(d2, axis=1)
    out = []
    for i in range(1, len(V) - 1):
        a, c = V[i] - V[i - 1], V[i + 1] - V[i]
        na, nc = np.hypot(*a), np.hypot(*c)
        if na == 0 or nc == 0:
            continue
        a, c = a / na, c / nc
        turn = float(np.arctan2(a[0] * c[1] - a[1] * c[0], a @ c))
        if abs(turn) < _CORNER_MIN_TURN_RAD:
            continue
        m = near == i
        if m.any():
            # side of each sample: left/right of its nearest leg; samples whose nearest point
            # is the vertex itself lie in the wedge beyond the corner, on the outside
            k = seg[m]
            q = V[k] + u[m][:, None] * (V[k + 1] - V[k])
            dvec = V[k + 1] - V[k]
            w = en[m] - q
            left = dvec[:, 0] * w[:, 1] - dvec[:, 1] * w[:, 0] > 0
            at_vertex = ((k == i - 1) & (u[m] >= 1.0)) | ((k == i) & (u[m] <= 0.0))
            inside = (left == (turn > 0)) & ~at_vertex
            dm = dist[m]
            over = float(dm[~inside].max()) if (~inside).any() else 0.0
            cut = float(dm[inside].max()) if inside.any() else 0.0
        else:
            over = cut = 0.0
        out.append(CornerScore(seq=int(plan.seqs[i]), turn_deg=float(np.degrees(abs(turn))),
                               overshoot_m=over, cut_m=cut, samples=int(m.sum()),
                               east_m=float(V[i, 0]), north_m=float(V[i, 1])))
    return tuple(out)


def roll_limit_from_params(params) -> float | None:
    """ROLL_LIMIT_DEG (or the pre-4.5 LIM_ROLL_CD / 100) from a parameter mapping, or None."""
    if "ROLL_LIMIT_DEG" in params:
        return float(params["ROLL_LIMIT_DEG"])
    if "LIM_ROLL_CD" in params:
        return float(params["LIM_ROLL_CD"]) / 100.0
    return None


def score_flight(log, plan: Mission | None = None, roll_limit_deg: float | None = None,
                 jump_legs: bool = True, takeoff_at_home: bool = True) -> FlightScore:
    """Score a flight log (:class:`uavspline.mavlink.logs.FlightLog` or a simulated flight).

    Parameters
    ----------
    log : anything with ``track``, ``attitude``, ``progress``, ``params`` and
        ``accepted_mission()`` like :class:`uavspline.mavlink.logs.FlightLog`.
    plan : the mission to score against; default the log's accepted mission.
    roll_limit_deg : used when the log carries no ROLL_LIMIT_DEG; default 45.
    jump_legs, takeoff_at_home : score against the DO_JUMP legs too, with takeoffs at home (both
        False: the seq-order polyline through the items as written, the definition of the
        ``sitl_logs/README.md`` table).

    Raises
    ------
    InputError
        When there is no mission to score against or no track.
    """
    mission = plan if plan is not None else log.accepted_mission()
    if mission is None:
        raise InputError(f"{getattr(log, 'path', 'log')}: the log carries no complete mission "
                         "upload; give the plan")
    if len(log.track) == 0:
        raise InputError(f"{getattr(log, 'path', 'log')}: the log has no position fixes")
    path = plan_path(mission, jumps=jump_legs, takeoff_at_home=takeoff_at_home)
    from_log = roll_limit_from_params(log.params)
    if from_log is not None:
        limit, source = from_log, getattr(log, "params_source", "log")
    elif roll_limit_deg is not None:
        limit, source = float(roll_limit_deg), "argument"
    else:
        limit, source = DEFAULT_ROLL_LIMIT_DEG, "default"
    window = scoring_window(path, log.progress.current_t_s, log.progress.current_seq,
                            float(log.track.t_s[0]), float(log.track.t_s[-1]))
    alt = log.track.alt_m if path.alt_reference == "amsl" else log.track.rel_alt_m
    return score_track(path, log.track.t_s, log.track.lat_deg, log.track.lon_deg, alt,
                       log.attitude.t_s, log.attitude.roll_rad, limit, source, window)


# --------------------------------------------------------------------------------------------
# tracking of a flight log, per AUTO segment (fidelity.md, "Tracking")
# --------------------------------------------------------------------------------------------

def tracking_plan(mission: Mission) -> PlanPath:
    """The polyline tracking is scored against (``fidelity.md``): the held mission's positioned
    nav items (MAV_CMD 16, 17, 18, 19, 21, 22, 31, 189 with lat/lon not both 0), seq >= 1, in seq
    order, as written (no DO_JUMP legs, a takeoff at its own lat/lon), in the azimuthal
    equidistant frame centred on the first of them.

    Raises
    ------
    InputError
        When the mission has fewer than two such items.
    """
    from uavspline.mission.fidelity import POSITIONED_NAV

    return plan_path(mission, jumps=False, takeoff_at_home=False, commands=POSITIONED_NAV)


def tracking_window(plan: PlanPath, mission: Mission, current_t_s, current_seq,
                    t_min: float, t_max: float) -> tuple[float, float] | None:
    """The scored window of ``fidelity.md`` within [t_min, t_max]: from the first time
    MISSION_CURRENT reaches (is at or past) the second positioned nav item of the held mission
    to the first time after that it reaches a LAND (21) or DO_LAND_START (189) item, else
    ``t_max``. None when MISSION_CURRENT never reaches the second item in [t_min, t_max].

    MISSION_CURRENT names the current *nav* command: a DO_LAND_START (a DO command) is never
    current itself, so reaching it means being at or past its seq.
    """
    ct = np.asarray(current_t_s, float)
    cs = np.asarray(current_seq, np.int64)
    inside = (ct >= t_min) & (ct <= t_max)
    ct, cs = ct[inside], cs[inside]
    start = np.flatnonzero(cs >= plan.seqs[1])
    if start.size == 0:
        return None
    i0 = int(start[0])
    t0 = float(ct[i0])
    t1 = float(t_max)
    land = [it.seq for it in mission.items if it.command in (NAV_LAND, DO_LAND_START)
            and not (mission.has_home and it.seq == 0)]
    if land:
        reached = np.flatnonzero(cs[i0:] >= min(land))
        if reached.size:
            t1 = float(ct[i0 + reached[0]])
    return t0, t1


@dataclass(frozen=True, eq=False)
class SegmentScore:
    """Tracking of one AUTO segment against the mission held during it.

    Attributes
    ----------
    segment : the segment (:class:`uavspline.flight.segments.AutoSegment`), with its held mission.
    score : the scores in the window, or None when the segment could not be scored.
    segment_samples : track samples (GPS fix) in the whole segment.
    note : why the segment was not scored (None when it was).
    """

    segment: Any
    score: FlightScore | None
    segment_samples: int
    note: str | None = None
    fidelity: Any = None
    fidelity_note: str | None = None

    def to_dict(self) -> dict[str, Any]:
        seg, held = self.segment, self.segment.held
        out: dict[str, Any] = {
            "index": seg.index, "t_s": [seg.t_start_s, seg.t_end_s],
            "from_modes": seg.from_modes, "segment_samples": self.segment_samples,
            "held_mission": None if held is None else {
                "items": held.count, "source": held.source,
                "t_s": None if np.isnan(held.t_s) else held.t_s, "sysid": held.sysid,
                "uploaded_by_sysid": held.upload_sysid,
                "uploaded_t_s": None if np.isnan(held.upload_t_s) else held.upload_t_s,
                "note": held.note, "describe": held.describe()},
            "scored": self.score is not None, "note": self.note,
        }
        if self.score is not None:
            out.update(self.score.to_dict())
        out["fidelity"] = None if self.fidelity is None else self.fidelity.to_dict()
        out["fidelity_note"] = self.fidelity_note
        return out


@dataclass(frozen=True, eq=False)
class LogScore:
    """Every AUTO segment of a log scored (:func:`score_log`).

    Attributes
    ----------
    segments : one :class:`SegmentScore` per segment, in log order.
    drawn : the mission as drawn the fidelity measures are taken against
        (:class:`uavspline.flight.segments.HeldMission`: ``--original`` or the first mission in the
        log), or None when there is none.
    roll_limit_deg, roll_limit_source : the roll limit used, and where it came from.
    """

    segments: tuple[SegmentScore, ...]
    drawn: Any
    roll_limit_deg: float
    roll_limit_source: str

    def __iter__(self):
        return iter(self.segments)

    def __len__(self) -> int:
        return len(self.segments)

    def __getitem__(self, k):
        return self.segments[k]


def _roll_limit(log, roll_limit_deg):
    from_log = roll_limit_from_params(log.params)
    if from_log is not None:
        return from_log, getattr(log, "params_source", "log")
    if roll_limit_deg is not None:
        return float(roll_limit_deg), "argument"
    return DEFAULT_ROLL_LIMIT_DEG, "default"


def segment_fidelity(log, t_start_s: float, t_end_s: float, drawn: Mission):
    """Fidelity (``fidelity.md``) of the flown track in [t_start_s, t_end_s] to the drawn
    mission: every GPS fix of that stretch, climb-out and approach legs included, in the frame
    centred on the drawn mission's first positioned nav item.

    Returns
    -------
    (FidelityReport, samples)

    Raises
    ------
    InputError
        When the drawn mission has no positioned nav item or the stretch fewer than 2 fixes.
    """
    from uavspline.mission.fidelity import fidelity_frame, track_fidelity

    t = np.asarray(log.track.t_s, float)
    sel = (t >= t_start_s) & (t <= t_end_s)
    n = int(np.count_nonzero(sel))
    if n < 2:
        raise InputError(f"{n} GPS fix(es) in t = {t_start_s:.1f}-{t_end_s:.1f} s: no track")
    frame = fidelity_frame(drawn)
    e, nn, _ = frame.geodetic_to_enu(np.asarray(log.track.lat_deg)[sel],
                                     np.asarray(log.track.lon_deg)[sel], 0.0)
    return track_fidelity(drawn, np.column_stack([e, nn]), frame), n


def score_log(log, plan: Mission | None = None, roll_limit_deg: float | None = None,
              auto_mode: int | None = None, plan_name: str = "the given plan",
              original: Mission | None = None, original_name: str = "the given file",
              fidelity: bool = True) -> LogScore:
    """Score every AUTO segment of a flight log against the mission held while flying it, and
    its fidelity to the mission as drawn.

    The segments and the held mission: :func:`uavspline.flight.segments.auto_segments`. Within each
    segment, tracking as ``fidelity.md`` defines it (:func:`tracking_plan`,
    :func:`tracking_window`; without mission progress in the log, the whole segment):
    horizontal distance of every GLOBAL_POSITION_INT sample in the window to the held mission's
    polyline, p50/p95/max; the share of ATTITUDE samples in the window at >= 95 % of the roll
    limit.

    Parameters
    ----------
    log : :class:`uavspline.mavlink.logs.FlightLog`.
    plan : score every segment against this mission instead of the one the log shows.
    roll_limit_deg : used when the log carries no ROLL_LIMIT_DEG; default 45.
    auto_mode : the autopilot's AUTO mode number (default ArduPlane's, 10).
    original : the mission as drawn, for the fidelity measures (:func:`segment_fidelity`, on
        every fix of each segment); default the first mission in the log
        (:func:`uavspline.flight.segments.first_mission`).
    fidelity : False skips the fidelity measures.

    Returns
    -------
    LogScore
        One :class:`SegmentScore` per segment; segments that cannot be scored carry a
        ``note``, fidelity that cannot be measured a ``fidelity_note``.

    Raises
    ------
    UnscorableLogError
        When the log has no position fixes, never flies in AUTO, or no segment can be scored
        (the message gives each segment's reason).
    """
    from uavspline.errors import UnscorableLogError
    from uavspline.flight.segments import ARDUPLANE_AUTO, HeldMission, auto_segments, first_mission

    name = getattr(log, "path", "log")
    if len(log.track) == 0:
        raise UnscorableLogError(f"{name}: the log has no position fixes (GLOBAL_POSITION_INT "
                                 "with a GPS fix): nothing to score")
    segments = auto_segments(log, ARDUPLANE_AUTO if auto_mode is None else auto_mode,
                             plan=plan, plan_name=plan_name)
    if not segments:
        raise UnscorableLogError(f"{name}: the vehicle never flies in AUTO (HEARTBEAT "
                                 f"custom_mode {ARDUPLANE_AUTO if auto_mode is None else auto_mode})"
                                 ": no mission flight to score")
    limit, source = _roll_limit(log, roll_limit_deg)
    if not fidelity:
        drawn = None
    elif original is not None:
        drawn = HeldMission(original, "file", float("nan"), None, original_name)
    else:
        drawn = first_mission(log)
    t = np.asarray(log.track.t_s, float)
    p = log.progress
    out = []
    for seg in segments:
        in_seg = int(np.count_nonzero((t >= seg.t_start_s) & (t <= seg.t_end_s)))
        out.append(_tracking(log, seg, in_seg, limit, source, p))
    if drawn is not None:
        for k, s in enumerate(out):
            try:
                rep, _ = segment_fidelity(log, s.segment.t_start_s, s.segment.t_end_s,
                                          drawn.mission)
                out[k] = replace(s, fidelity=rep)
            except InputError as exc:
                out[k] = replace(s, fidelity_note=str(exc))
    if not any(s.score is not None for s in out):
        why = "; ".join(f"AUTO segment {s.segment.index} (t = {s.segment.t_start_s:.1f}-"
                        f"{s.segment.t_end_s:.1f} s): {s.note}" for s in out)
        raise UnscorableLogError(f"{name}: no usable mission to score against: {why}")
    return LogScore(tuple(out), drawn, limit, source)


def _tracking(log, seg, in_seg: int, limit: float, source: str, p) -> SegmentScore:
    """Tracking of one segment against its held mission (or why not)."""
    if seg.held is None:
        return SegmentScore(seg, None, in_seg, seg.refusal)
    mission = seg.held.mission
    try:
        path = tracking_plan(mission)
    except InputError as exc:
        return SegmentScore(seg, None, in_seg, f"held mission: {exc}")
    if len(p.current_t_s):
        window = tracking_window(path, mission, p.current_t_s, p.current_seq,
                                 seg.t_start_s, seg.t_end_s)
        if window is None:
            return SegmentScore(seg, None, in_seg, (
                f"MISSION_CURRENT never reaches seq {int(path.seqs[1])} (the held "
                "mission's second positioned nav item) in this segment"))
    else:
        window = (seg.t_start_s, seg.t_end_s)
    alt = log.track.alt_m if path.alt_reference == "amsl" else log.track.rel_alt_m
    try:
        score = score_track(path, log.track.t_s, log.track.lat_deg, log.track.lon_deg, alt,
                            log.attitude.t_s, log.attitude.roll_rad, limit, source, window)
    except InputError as exc:
        return SegmentScore(seg, None, in_seg, str(exc))
    return SegmentScore(seg, score, in_seg)
