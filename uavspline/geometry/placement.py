"""Where to put the dense waypoints so that the track ArduPlane flies lies on the planned path.

ArduPlane flies a dense mission with its L1 guidance, leg by leg (``AP_L1_Control::
update_waypoint``). On a chain of waypoints along an arc it has no curvature feed-forward: it
turns only in answer to a cross-track error and a heading error to the current chord, so it
settles outside the arc at the offset where that answer supplies the turn. Measured in SITL
(plane model, 22 m/s, NAVL1_PERIOD 15, waypoints every 10°, acceptance radius 52 m): a 100 m
circle is flown at 112 m, a 130 m circle at 139 m. The offset is steady and predictable, so
moving every waypoint of a curved stretch inward by it puts the flown track on the path.

The model (:func:`flown_radius_m`, :func:`placement_radius_m`): the aircraft on a circle of
radius ρ, the waypoints on a circle of radius R' at angular spacing Δ. The chord P_i → P_i+1
is tracked from the moment P_i is completed (within the acceptance radius a, or past its finish
line) until P_i+1 is; over that stretch of phase ψ (the aircraft's angle from the chord's
midpoint, uniform in time) ArduPlane's law gives the lateral demand ``K V²/L1 · sin(Nu1 + Nu2)``
with ``sin Nu1 = xt/L1`` (cross-track ``xt = ρ cos ψ - R' cos(Δ/2)``, capped at 0.7071) and
``Nu2 = -ψ``; the bank ``atan(demand/g)`` is capped at the roll limit and the airframe turns at
``turn_efficiency · g·tan(bank)`` (:mod:`uavspline.flight.airframe`). In a steady circle the mean
lateral acceleration over a chord is ``V²/ρ``: one equation, solved by bisection. Against the
SITL circles: 70/100/100/130/130 m drawn (a = 52/52/20/52/20 m) flown at 87/112/132/139/156 m,
the model says 86.2/111.8/131.3/139.2/156.4 m.

:func:`inward_offsets_m` tabulates the placement offset ``R - R'`` over curvature and chord
spacing once per run and interpolates it at every dense waypoint (cheap at 10,000 waypoints).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G_M_S2 = 9.80665
#: ArduPlane caps sin(Nu1) here (a 45° track capture angle).
SIN_NU1_MAX = 0.7071
#: Phase points per chord in the mean of the lateral acceleration.
PHASE_POINTS = 24
_BISECTIONS = 28  # (0.95 L1) / 2**28: well under a millimetre
#: Curvature below which a waypoint is left on the path (radius over 50 km: offset < 0.1 m).
K_MIN_1_M = 2e-5


@dataclass(frozen=True)
class GuidanceModel:
    """ArduPlane's L1 guidance flying an airframe at a ground speed.

    Attributes
    ----------
    ground_speed_m_s : speed over the ground in the turns.
    navl1_period_s, navl1_damping : NAVL1_PERIOD, NAVL1_DAMPING.
    acceptance_m : the dense waypoints' acceptance radius (param2, > 0).
    turn_efficiency : the airframe's share of the coordinated turn rate at that speed.
    roll_limit_deg : ROLL_LIMIT_DEG (the demand's cap; default none).
    """

    ground_speed_m_s: float
    navl1_period_s: float
    navl1_damping: float
    acceptance_m: float
    turn_efficiency: float = 1.0
    roll_limit_deg: float = 89.0

    @property
    def l1_m(self) -> float:
        return self.navl1_damping * self.navl1_period_s * self.ground_speed_m_s / math.pi

    @property
    def k_l1(self) -> float:
        return 4.0 * self.navl1_damping ** 2

    @classmethod
    def from_limits(cls, limits, acceptance_m: float) -> "GuidanceModel":
        """The model of ArduPlane flying :class:`uavspline.mission.limits.Limits`' airframe (no wind)."""
        return cls(ground_speed_m_s=limits.turn_speed_ratio * limits.airspeed_m_s,
                   navl1_period_s=limits.navl1_period_s, navl1_damping=limits.navl1_damping,
                   acceptance_m=float(acceptance_m), turn_efficiency=limits.turn_efficiency,
                   roll_limit_deg=limits.bank_max_deg)


def _mean_lateral_accel(m: GuidanceModel, rho, r_wp, dth):
    """Mean lateral acceleration the airframe makes over one chord (arrays broadcast)."""
    a = m.acceptance_m
    cb = (rho * rho + r_wp * r_wp - a * a) / (2.0 * rho * r_wp)
    # within the acceptance radius of the chord's end from phase dth/2 - beta on (never when
    # the circles are further apart than a: then only the finish line switches)
    beta = np.where(np.abs(cb) <= 1.0, np.arccos(np.clip(cb, -1.0, 1.0)), -np.inf)
    psi_fl = np.arcsin(np.clip(r_wp * np.sin(0.5 * dth) / rho, -1.0, 1.0))
    psi_end = np.minimum(0.5 * dth - beta, psi_fl)
    u = (np.arange(PHASE_POINTS) + 0.5) / PHASE_POINTS
    psi = psi_end[..., None] - dth[..., None] * (1.0 - u)
    xt = rho[..., None] * np.cos(psi) - (r_wp * np.cos(0.5 * dth))[..., None]
    nu1 = np.arcsin(np.clip(xt / m.l1_m, -SIN_NU1_MAX, SIN_NU1_MAX))
    nu = np.clip(nu1 - psi, -0.5 * math.pi, 0.5 * math.pi)
    v = m.ground_speed_m_s
    demand = m.k_l1 * v * v / m.l1_m * np.sin(nu)
    bank = np.clip(np.arctan(demand / G_M_S2), -math.radians(m.roll_limit_deg), math.radians(m.roll_limit_deg))
    return (m.turn_efficiency * G_M_S2 * np.tan(bank)).mean(axis=-1)


def flown_radius_m(model: GuidanceModel, waypoint_radius_m, spacing_m) -> np.ndarray:
    """Radius ArduPlane flies around waypoints on a circle of ``waypoint_radius_m``, spaced
    ``spacing_m`` along it (arrays broadcast)."""
    r_wp = np.asarray(waypoint_radius_m, dtype=float)
    c = np.broadcast_to(np.asarray(spacing_m, dtype=float), r_wp.shape)
    dth = c / r_wp
    v2 = model.ground_speed_m_s ** 2
    lo, hi = r_wp.copy(), r_wp + 3.0 * model.l1_m
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        short = _mean_lateral_accel(model, mid, r_wp, dth) < v2 / mid  # too little turn: wider
        lo = np.where(short, mid, lo)
        hi = np.where(short, hi, mid)
    return 0.5 * (lo + hi)


def placement_radius_m(model: GuidanceModel, radius_m, spacing_m) -> np.ndarray:
    """Radius to put the waypoints on (same angles) so that ArduPlane flies ``radius_m``.

    ``spacing_m``: the waypoints' spacing along the planned path (arrays broadcast).
    """
    r = np.asarray(radius_m, dtype=float)
    c = np.broadcast_to(np.asarray(spacing_m, dtype=float), r.shape)
    dth = c / r
    v2 = model.ground_speed_m_s ** 2
    lo, hi = np.maximum(r - 0.95 * model.l1_m, 0.05 * r), r.copy()
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        much = _mean_lateral_accel(model, r, mid, dth) > v2 / r  # too much turn: further out
        lo = np.where(much, mid, lo)
        hi = np.where(much, hi, mid)
    return 0.5 * (lo + hi)


def inward_offsets_m(model: GuidanceModel, k_1_m: np.ndarray, spacing_m: np.ndarray) -> np.ndarray:
    """Inward offset (m, >= 0) for waypoints on stretches of curvature ``k_1_m`` (unsigned)
    with spacing ``spacing_m``: ``R - placement_radius_m(R)``, from a table in (k, spacing)
    interpolated bilinearly (exact at the table's nodes; the offset is smooth in both)."""
    k = np.abs(np.asarray(k_1_m, dtype=float))
    c = np.asarray(spacing_m, dtype=float)
    out = np.zeros(k.shape)
    curved = k > K_MIN_1_M
    if not curved.any():
        return out
    kc, cc = k[curved], c[curved]
    k_nodes = np.linspace(0.0, float(kc.max()) * (1 + 1e-9), 33)
    c_lo, c_hi = float(cc.min()), float(cc.max())
    c_nodes = np.linspace(c_lo, c_hi, 9) if c_hi > c_lo * (1 + 1e-6) else np.array([c_lo, c_lo * 1.000001 + 1e-9])
    kk, cg = np.meshgrid(k_nodes[1:], c_nodes, indexing="ij")
    table = np.zeros((k_nodes.size, c_nodes.size))
    r = 1.0 / kk
    table[1:] = r - placement_radius_m(model, r, cg)
    fk = np.clip(np.interp(kc, k_nodes, np.arange(k_nodes.size)), 0, k_nodes.size - 1 - 1e-9)
    fc = np.clip(np.interp(cc, c_nodes, np.arange(c_nodes.size)), 0, c_nodes.size - 1 - 1e-9)
    i, j = fk.astype(int), fc.astype(int)
    wi, wj = fk - i, fc - j
    out[curved] = ((1 - wi) * (1 - wj) * table[i, j] + wi * (1 - wj) * table[i + 1, j]
                   + (1 - wi) * wj * table[i, j + 1] + wi * wj * table[i + 1, j + 1])
    return np.maximum(out, 0.0)




def place_waypoints(samples, indices: np.ndarray, enu: np.ndarray, model: GuidanceModel,
                    lag_m: float = 0.0, window_m: float = 0.0, keep_s_m=None,
                    keep_m: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Move dense waypoints inward by the offset ArduPlane's L1 flies outside their curve.

    Parameters
    ----------
    samples : PathSamples
        The run's path samples (``s_m``, ``east_m``, ``north_m``, ``k_h_1_m``).
    indices : ndarray of int
        Sample index of every chosen point, the run's two ends included (``DensifyResult.indices``).
    enu : ndarray (k, 2) or (k, 3)
        The k interior (dense) waypoints on the path (only east and north are moved).
    model : GuidanceModel
    lag_m : float
        The curvature for a waypoint is read this far back along the path (where the aircraft
        is while that waypoint's chord is tracked).
    window_m : float
        The curvature used is the smallest (same turn direction) within this distance along
        the path either side (0 across a reversal).
    keep_s_m : array_like, optional
        Along-path distances (the drawn waypoints' closest points) near which the waypoints
        stay on the path: no offset within ``keep_m[0]`` of one, the full offset from
        ``keep_m[0] + keep_m[1]`` on, linear between. A drawn waypoint lies outside the turn
        that passes it, so the few metres ArduPlane flies outside an unplaced turn bring the
        track closer to it, where the placement would take it further away.

    Returns
    -------
    (enu, offset_m) : the moved waypoints (a new array) and each one's inward offset.
    """
    idx = np.asarray(indices)
    k_count = idx.size - 2
    if k_count <= 0:
        return enu.copy(), np.zeros(0)
    s, E, N = samples.s_m, samples.east_m, samples.north_m
    s_all = s[idx]
    spacing = 0.5 * (s_all[2:] - s_all[:-2])
    s_look = np.clip(s_all[1:-1] - lag_m, s[0], s[-1])
    j = np.clip(np.searchsorted(s, s_look), 1, s.size - 2)
    # signed curvature (left turns positive) at the waypoints
    turn = np.sign((E[j] - E[j - 1]) * (N[j + 1] - N[j]) - (N[j] - N[j - 1]) * (E[j + 1] - E[j]))
    ks = turn * np.abs(samples.k_h_1_m[j])
    # The steady-turn offset holds where the curve is steady for the stretch L1 looks along (the
    # acceptance radius either side): the smallest curvature of the same sign within it, 0
    # across a reversal. At a turn's entry and exit the full offset would cut the turn.
    k = np.abs(ks)
    w = max(window_m, 0.0)
    sc = s_all[1:-1]
    n = sc.size
    for step in range(1, n):
        if not np.any(sc[step:] - sc[:-step] <= w):
            break
        near = sc[step:] - sc[:-step] <= w
        same = np.sign(ks[step:]) == np.sign(ks[:-step])
        cap = np.where(near, np.where(same, np.minimum(k[step:], k[:-step]), 0.0), np.inf)
        k[step:] = np.minimum(k[step:], cap)
        k[:-step] = np.minimum(k[:-step], cap)
    off = inward_offsets_m(model, k, spacing)
    if keep_s_m is not None and len(np.atleast_1d(keep_s_m)) and (keep_m[0] > 0 or keep_m[1] > 0):
        ks = np.sort(np.asarray(keep_s_m, dtype=float).ravel())
        j2 = np.clip(np.searchsorted(ks, sc), 1, max(ks.size - 1, 1))
        near = np.minimum(np.abs(sc - ks[np.minimum(j2 - 1, ks.size - 1)]), np.abs(ks[np.minimum(j2, ks.size - 1)] - sc))
        ramp = max(float(keep_m[1]), 1e-9)
        off = off * np.clip((near - float(keep_m[0])) / ramp, 0.0, 1.0)
    w = idx[1:-1]
    a, b = np.clip(w - 1, 0, s.size - 1), np.clip(w + 1, 0, s.size - 1)
    tx, ty = E[b] - E[a], N[b] - N[a]
    norm = np.hypot(tx, ty)
    norm[norm == 0] = 1.0
    out = np.array(enu, dtype=float, copy=True)
    out[:, 0] += off * turn * (-ty / norm)
    out[:, 1] += off * turn * (tx / norm)
    return out, off * (turn != 0)




def path_points_en(result, step_m: float = 1.0) -> np.ndarray:
    """The planned path of a :class:`uavspline.mission.pipeline.SmoothMissionResult`: every run's
    horizontal curve sampled every ``step_m`` (east, north), stacked (m, 2)."""
    pts = []
    for rr in result.runs:
        if rr.path is None:
            continue
        s = np.append(np.arange(0.0, rr.path.length_m, step_m), rr.path.length_m)
        pts.append(rr.path.at(s)[:, :2])
    return np.vstack(pts) if pts else np.zeros((0, 2))


def track_to_path_m(result, lat_deg, lon_deg, step_m: float = 0.5) -> np.ndarray:
    """Horizontal distance (m) of each track point to the planned path of ``result`` (the
    path sampled every ``step_m``: exact to ``step_m / 2``)."""
    from scipy.spatial import cKDTree

    pts = path_points_en(result, step_m)
    lat = np.asarray(lat_deg, dtype=float)
    if len(pts) == 0 or lat.size == 0:
        return np.full(lat.size, np.nan)
    e, n, _ = result.frame.geodetic_to_enu(lat, np.asarray(lon_deg, dtype=float), np.zeros(lat.size))
    return cKDTree(pts).query(np.column_stack([e, n]))[0]


def first_pass_on_runs(result, progress, t_s) -> np.ndarray:
    """Mask of the times ``t_s`` at which the vehicle flies to a dense waypoint of a run (from
    each run's third on: the aircraft has joined the path) before the mission first jumps back
    (a DO_JUMP repeat flies legs the path does not hold)."""
    on = np.zeros(0, dtype=np.int64)
    for rr in result.runs:
        on = np.concatenate([on, np.asarray(rr.dense_seqs[2:], dtype=np.int64)])
    t = np.asarray(t_s, dtype=float)
    if not on.size or len(progress.current_t_s) == 0:
        return np.zeros(t.size, bool)
    cur = np.asarray(progress.current_seq)[np.clip(np.searchsorted(progress.current_t_s, t, side="right") - 1,
                                                   0, len(progress.current_seq) - 1)]
    back = np.cumsum(np.r_[0, np.diff(cur) < 0]) > 0
    return np.isin(cur, on) & ~back

__all__ = ["GuidanceModel", "first_pass_on_runs", "flown_radius_m", "inward_offsets_m", "path_points_en",
           "place_waypoints", "placement_radius_m", "track_to_path_m"]
