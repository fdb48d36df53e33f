"""smooth_mission end to end on the real missions and the samples, checked by an independent
oracle: the curves are rebuilt from the report JSON with scipy, the dense waypoints are taken
from the written mission file and projected with pyproj from the report's projection string."""
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import CRS, Transformer
from scipy.interpolate import BSpline

import uavspline
from uavspline.errors import InfeasibleError
from uavspline.mission.limits import Limits
from uavspline.mission.model import DO_CHANGE_SPEED, DO_JUMP, NAV_VTOL_LAND, NAV_WAYPOINT, Mission
from tests.project_data import real_mission

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "missions"


CASES = [(real_mission(f), 20.0) for f in ("CMAC-grid.waypoints", "Dalby-OBC2016.waypoints", "flaps.waypoints",
                                     "ap-terrain.waypoints")] + \
        [(SAMPLES / f, 22.0) for f in ("survey-short-lanes.waypoints", "circuit-sharp.waypoints",
                                        "climb-steps.waypoints")]


def _smooth(path, airspeed, **kw):
    if not path.exists():
        pytest.skip(f"{path} absent")
    m = uavspline.read_mission(path)
    return m, uavspline.smooth_mission(m, Limits(airspeed_m_s=airspeed), **kw)


def _curvature(sp, u):
    d1, d2 = sp(u, 1), sp(u, 2)
    sp_ = np.hypot(d1[:, 0], d1[:, 1])
    ok = sp_ > 1e-9 * np.max(sp_)
    return np.abs(d1[ok, 0] * d2[ok, 1] - d1[ok, 1] * d2[ok, 0]) / sp_[ok] ** 3


def _params(knots, per_span=400):
    """Curve parameters: ``per_span`` per knot span, so short and long spans are both resolved."""
    b = np.unique(knots)
    f = np.arange(per_span) / per_span
    return np.concatenate([(b[:-1, None] + np.diff(b)[:, None] * f[None, :]).ravel(), [b[-1]]])


def _oracle(report, mission_out, m_in):
    """Rebuild every run's curves from the report and check the written dense waypoints."""
    crs = CRS.from_proj4(report["frame"]["projection"])
    to_local = Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True)
    items = mission_out.items
    tol_h, tol_v = report["tolerance_m"], report["tolerance_v_m"]
    worst = {"k_h": 0.0, "k_v": 0.0, "dev_h": 0.0, "dev_v": 0.0, "on_curve": 0.0}
    for run in report["runs"]:
        if not run.get("smoothed"):
            continue
        Hd, Vd = run["horizontal"], run["vertical"]
        H = BSpline(np.array(Hd["knots"]), np.array(Hd["control_points"]), Hd["degree"])
        V = BSpline(np.array(Vd["knots"]), np.array(Vd["control_points"]), Vd["degree"])
        u, uv = _params(H.t), _params(V.t)
        # curvature bounds on the rebuilt splines
        kh, kv = _curvature(H, u).max(), _curvature(V, uv).max()
        assert kh <= Hd["k_max_1_m"] * (1 + 1e-6), (run["first_seq"], kh, Hd["k_max_1_m"])
        assert kv <= Vd["k_max_1_m"] * (1 + 1e-6), (run["first_seq"], kv, Vd["k_max_1_m"])
        worst["k_h"] = max(worst["k_h"], kh / Hd["k_max_1_m"])
        worst["k_v"] = max(worst["k_v"], kv / Vd["k_max_1_m"])
        # the altitude is a function of the distance flown
        VC = V(uv)
        assert np.all(np.diff(VC[:, 0]) >= -1e-6)
        C = H(u)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(C, axis=0).T))])
        alt_at = lambda q: np.interp(q, VC[:, 0], VC[:, 1])
        # the chain of points the aircraft flies: run start, dense waypoints, run end
        seq_of = {it.seq: it for it in m_in.items}
        chain = [seq_of[run["first_seq"]]] + [items[k] for k in run["dense_seqs"]] + [seq_of[run["last_seq"]]]
        # the leg from a takeoff starts where the aircraft takes off, at the takeoff's altitude
        where = seq_of[run["start_seq"]]
        chain[0] = dataclasses.replace(chain[0], lat_deg=where.lat_deg, lon_deg=where.lon_deg)
        assert all(items[k].command == NAV_WAYPOINT for k in run["dense_seqs"])
        assert len(run["dense_seqs"]) == run["dense_count"]
        e, n = to_local.transform([it.lon_deg for it in chain], [it.lat_deg for it in chain])
        P = np.column_stack([e, n])
        alt = np.array([it.alt_m for it in chain])
        # each dense waypoint lies on the horizontal curve: find its parameter (nearest sample,
        # then a fine search between the neighbouring samples)
        if m_in.items[[it.seq for it in m_in.items].index(run["last_seq"])].command == NAV_VTOL_LAND:
            # a VTOL landing is approached level; it descends vertically at the point
            alt[-1] = alt_at(s[-1])
            assert alt[-1] == pytest.approx(seq_of[run["node_seqs"][-2]].alt_m)
        us = [0.0]
        lo = 0
        for k, p in enumerate(P[1:-1], start=1):
            d = np.hypot(*(C[lo:] - p).T)
            j = lo + int(np.argmin(d))
            uf = np.linspace(u[max(j - 1, 0)], u[min(j + 1, len(u) - 1)], 4001)
            df = np.hypot(*(H(uf) - p).T)
            dist = float(df.min())
            worst["on_curve"] = max(worst["on_curve"], dist)
            assert dist < 0.01, (run["first_seq"], k, dist)
            uk = float(uf[np.argmin(df)])
            # and on the vertical curve at that distance
            assert abs(alt[k] - alt_at(np.interp(uk, u, s))) < 0.05
            us.append(uk)
            lo = j
        us.append(1.0)
        # every straight leg stays within the tolerance of the curve between its ends
        for ua, ub, pa, pb, za, zb in zip(us[:-1], us[1:], P[:-1], P[1:], alt[:-1], alt[1:]):
            uq = np.linspace(ua, ub, 600)
            seg = H(uq)
            d = pb - pa
            L2 = d @ d
            if L2 == 0:
                continue
            t = np.clip(((seg - pa) @ d) / L2, 0, 1)
            dh = np.hypot(*(seg - pa - t[:, None] * d).T).max()
            dv = np.abs(alt_at(np.interp(uq, u, s)) - (za + t * (zb - za))).max()
            worst["dev_h"] = max(worst["dev_h"], dh / tol_h)
            worst["dev_v"] = max(worst["dev_v"], dv / tol_v)
        if run["tolerance_met"]:
            assert worst["dev_h"] <= 1.0 + 1e-3 and worst["dev_v"] <= 1.0 + 1e-3, worst
        # the waypoint count against the lower bound: within 1.3x, plus one for rounding (the
        # bound counts fractions of a leg; a single gentle corner still needs one waypoint)
        assert run["dense_count"] <= 1.3 * run["lower_bound_spacing"] + 1, (run["dense_count"], run["lower_bound_spacing"])
    return worst


@pytest.mark.parametrize("path,airspeed", CASES, ids=[c[0].name for c in CASES])
def test_end_to_end_with_the_oracle(path, airspeed, tmp_path):
    # the waypoints on the curve (place=False): test_placement_* check the inward placement
    m, res = _smooth(path, airspeed, max_items=0, place=False)
    out = tmp_path / "out.waypoints"
    uavspline.write_mission(res.mission, out)
    back = uavspline.read_mission(out)
    report = json.loads(json.dumps(res.report))  # the report is plain JSON
    _oracle(report, back, m)
    uavspline.validate_mission(back)
    # every non-waypoint item survives in order
    kept_in = [(it.command, it.param2) for it in m.items if it.command != NAV_WAYPOINT]
    kept_out = [(it.command, it.param2) for it in back.items if it.command != NAV_WAYPOINT]
    assert kept_in == kept_out
    # DO_JUMPs point at an item equal to their original target
    jumps_in = [it for it in m.items if it.command == DO_JUMP]
    jumps_out = [it for it in back.items if it.command == DO_JUMP]
    for a, b in zip(jumps_in, jumps_out):
        t_in, t_out = m.items[int(a.param1)], back.items[int(b.param1)]
        assert (t_in.command, t_in.lat_deg, t_in.lon_deg, t_in.alt_m) == \
               (t_out.command, pytest.approx(t_out.lat_deg, abs=1e-8), pytest.approx(t_out.lon_deg, abs=1e-8),
                pytest.approx(t_out.alt_m, abs=1e-6))


@pytest.mark.parametrize("lead", [False, True])
def test_do_items_follow_the_dense_waypoint_nearest_their_corner(lead):
    m, res = _smooth(real_mission("Dalby-OBC2016.waypoints"), 20.0, max_items=0, lead=lead)
    out = res.mission.items
    k = [i for i, it in enumerate(out) if it.command == DO_CHANGE_SPEED and it.param2 == 20.0][-1]
    before = out[k - 1]
    assert before.command == NAV_WAYPOINT
    # the corner of waypoint 30 on the curve: the waypoint right before the speed change is the
    # dense waypoint nearest to it (among the run's dense waypoints); with the guidance lead,
    # nearest to the point one lead further on, where the aircraft is when that waypoint
    # completes at the lead's distance
    rr = [r for r in res.runs if 30 in r.node_seqs][0]
    i30 = rr.node_seqs.index(30)
    ahead = Limits(airspeed_m_s=20.0).guidance_lead_m if lead else 0.0
    assert ahead == 0.0 or ahead > 30.0
    corner = rr.path.at([min(rr.path.s_corner_m[i30] + ahead, rr.path.length_m)])[0]
    d = np.hypot(*(rr.dense_enu[:, :2] - corner[:2]).T)
    assert out[rr.dense_seqs[int(np.argmin(d))]] == before


def test_dense_waypoints_carry_the_guidance_lead():
    lim = Limits(airspeed_m_s=22.0, navl1_period_s=12.0)
    m = uavspline.read_mission(SAMPLES / "circuit-sharp.waypoints")
    res = uavspline.smooth_mission(m, lim)
    dense = [s for rr in res.runs for s in rr.dense_seqs]
    assert dense
    # round(0.75 * 12 * 22 / pi * (1 - sqrt(1 - 2 / 2.25))), written as whole metres
    want = round(0.75 * 12.0 * 22.0 / math.pi * (1.0 - math.sqrt(1.0 - 2.0 / 2.25)))
    # the turn exits complete earlier: 1.06 L1 (at the ground speed) on the last 3 dense
    # waypoints before a straight leg (3x the leg before it and 2 leads long)
    exit_acc = float(round(1.06 * 0.75 * 12.0 * 22.0 / math.pi))
    # and the dense waypoints up to one lead before a drawn waypoint a turn passes, a shorter
    # lead (pipeline.entry_leads; tests/test_entry_leads.py walks them)
    from uavspline.mission import pipeline
    entry_acc = float(round(pipeline.ENTRY_LEAD_FRACTION * want))
    seen = {res.mission.items[s].param2 for s in dense}
    assert seen <= {float(want), exit_acc, entry_acc} and {float(want), entry_acc} <= seen
    for rr in res.runs:
        P = rr.dense_enu[:, :2]
        end = np.array(res.frame.geodetic_to_enu(res.original.items[rr.last_seq].lat_deg,
                                                 res.original.items[rr.last_seq].lon_deg, 0.0)[:2], dtype=float)
        legs = np.hypot(*np.diff(np.vstack([P, end]), axis=0).T)
        for k, seq in enumerate(rr.dense_seqs):
            if res.mission.items[seq].param2 == exit_acc and exit_acc != entry_acc:
                ahead = legs[k:k + 3]
                assert any(ahead[j] > 2 * want and ahead[j] > 2.9 * legs[k + j - 1]
                           for j in range(len(ahead)) if k + j >= 1), (seq, legs[max(k - 1, 0):k + 3])
    no_place = uavspline.smooth_mission(m, lim, place=False)
    assert {no_place.mission.items[s].param2 for rr in no_place.runs for s in rr.dense_seqs} == {float(want)}
    # the items the smoothing keeps keep their own param2
    kept = [it for it in res.mission.items if it.seq not in set(dense) and it.command == NAV_WAYPOINT]
    assert all(it.param2 == 0.0 for it in kept)
    # a PX4-style mission (no home) gets no lead: PX4's guidance switches by its own rules
    body = [dataclasses.replace(it, param1=it.param1 - 1) if it.command == DO_JUMP else it
            for it in m.items[1:]]
    px4 = uavspline.smooth_mission(Mission.from_items(body, has_home=False), lim)
    for rr in px4.runs:
        gaps = np.hypot(*np.diff(rr.dense_enu[:, :2], axis=0).T)
        inner = [px4.mission.items[s].param2 for s in rr.dense_seqs[1:-1]]
        assert np.all(np.array(inner) <= 0.5 * np.minimum(gaps[:-1], gaps[1:]) + 1e-9)


def test_acceptance_radius_is_half_the_spacing():
    m, res = _smooth(SAMPLES / "circuit-sharp.waypoints", 22.0, lead=False)
    rr = res.runs[0]
    for k, seq in enumerate(rr.dense_seqs):
        r = res.mission.items[seq].param2
        assert r == int(r) and 1 <= r <= 255
    gaps = np.hypot(*np.diff(rr.dense_enu[:, :2], axis=0).T)
    inner = [res.mission.items[s].param2 for s in rr.dense_seqs[1:-1]]
    assert np.all(np.array(inner) <= 0.5 * np.minimum(gaps[:-1], gaps[1:]) + 1e-9)
    assert np.all(gaps >= res.report["min_spacing_m"] * 0.98)


def test_max_items_coarsens_the_tolerance_to_fit():
    m, free = _smooth(real_mission("Dalby-OBC2016.waypoints"), 20.0, max_items=0)
    n_free = len(free.mission)
    budget = len(m) + (n_free - len(m)) // 2
    _, fit = _smooth(real_mission("Dalby-OBC2016.waypoints"), 20.0, max_items=budget)
    assert len(fit.mission) <= budget and fit.tolerance_m > 1.0
    # a slightly smaller tolerance would not fit (smallest tolerance, to within the search step)
    _, finer = _smooth(real_mission("Dalby-OBC2016.waypoints"), 20.0, max_items=0, tolerance_m=fit.tolerance_m / 1.05)
    assert len(finer.mission) > budget or fit.tolerance_m / 1.05 < 1.0
    with pytest.raises(InfeasibleError, match="--max-items is 40"):
        _smooth(real_mission("Dalby-OBC2016.waypoints"), 20.0, max_items=40)


def test_max_deviation_names_the_waypoint_and_the_radius():
    with pytest.raises(InfeasibleError) as e:
        _smooth(SAMPLES / "survey-short-lanes.waypoints", 22.0, max_items=0, max_deviation_m=5.0)
    msg = str(e.value)
    assert e.value.seq is not None and f"seq {e.value.seq}" in msg
    assert "49.4 m" in msg or "turn radius" in msg


def test_strict_grades():
    m, res = _smooth(SAMPLES / "climb-steps.waypoints", 22.0, max_items=0)
    assert any("climb" in w for w in res.warnings)
    with pytest.raises(InfeasibleError, match="climb"):
        _smooth(SAMPLES / "climb-steps.waypoints", 22.0, max_items=0, strict=True)


def test_pins_are_kept_exactly():
    m, res = _smooth(SAMPLES / "circuit-sharp.waypoints", 22.0, max_items=0, pins=[7])
    pinned = m.items[7]
    assert any(it.lat_deg == pinned.lat_deg and it.lon_deg == pinned.lon_deg and it.alt_m == pinned.alt_m
               for it in res.mission.items)
    assert 7 in [r["last_seq"] for r in res.report["runs"]]


def test_runs_meet_a_pinned_waypoint_without_a_corner():
    # long legs, so every corner (and the turn onto the pin's bisector) fits without bounding
    from uavspline import LocalFrame, Mission, MissionItem
    f0 = LocalFrame(-35.363262, 149.165237)
    enu = [(0, 0), (1500, 0), (1500, 1500), (3000, 1800), (3000, 3300)]
    lat, lon, _ = f0.enu_to_geodetic([p[0] for p in enu], [p[1] for p in enu], 0.0)
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0)]
    items += [MissionItem(seq=0, command=NAV_WAYPOINT, lat_deg=float(a), lon_deg=float(b), alt_m=100.0)
              for a, b in zip(lat, lon)]
    m = Mission.from_items(items)
    res = uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), max_items=0, pins=[3])
    runs = {r["last_seq"]: r for r in res.report["runs"]}
    first = {r["first_seq"]: r for r in res.report["runs"]}
    a, b = runs[3], first[3]

    def tangent(run, u):
        H = run["horizontal"]
        sp = BSpline(np.array(H["knots"]), np.array(H["control_points"]), H["degree"])
        d = sp(u, 1)
        return d / np.hypot(*d)

    ta, tb = tangent(a, 1.0), tangent(b, 0.0)
    assert np.dot(ta, tb) > 1 - 1e-9  # same direction: the path is C1 through the pin
    # and that direction bisects the two drawn legs at the pin
    u_in, u_out = np.array([0.0, 1.0]), np.array([1500.0, 300.0]) / np.hypot(1500.0, 300.0)
    bis = (u_in + u_out) / np.hypot(*(u_in + u_out))
    assert np.dot(ta, bis) > 1 - 1e-6
    # the pinned waypoint itself is kept exactly
    assert any(it.lat_deg == m.items[3].lat_deg and it.lon_deg == m.items[3].lon_deg for it in res.mission.items)


def test_every_pass_through_a_do_jump_loop_is_flown_without_a_corner():
    # 1 -> 2 -> T=3 -> 4 -> 5 -> S=6, DO_JUMP to 3 twice, then on to 8: long legs and turns
    # below 120 degrees onto the jump leg, so every turn fits (a target right after the first
    # waypoint would be a straight leg, kept as drawn)
    from uavspline import LocalFrame, Mission, MissionItem
    f0 = LocalFrame(-35.363262, 149.165237)
    enu = [(-3000, 1000), (-1500, 500), (0, 0), (2000, 0), (2000, 2000), (0, 2000), None, (-1000, 500),
           (-3000, 0)]
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=-35.363262, lon_deg=149.165237,
                         alt_m=584.0)]
    for p in enu:
        if p is None:
            items.append(MissionItem(seq=0, command=DO_JUMP, frame=0, param1=3.0, param2=2.0))
            continue
        la, lo, _ = f0.enu_to_geodetic([p[0]], [p[1]], 0.0)
        items.append(MissionItem(seq=0, command=NAV_WAYPOINT, lat_deg=float(la[0]), lon_deg=float(lo[0]),
                                 alt_m=100.0))
    m = Mission.from_items(items)
    res = uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), max_items=0)
    runs = res.report["runs"]
    by_last = {r["last_seq"]: r for r in runs}
    by_first = {r["first_seq"]: r for r in runs}

    def tangent(run, u):
        H = run["horizontal"]
        sp = BSpline(np.array(H["knots"]), np.array(H["control_points"]), H["degree"])
        d = sp(u, 1)
        return d / np.hypot(*d)

    jump = np.array([0.0, -1.0])  # S (0, 2000) -> T (0, 0)
    # the target: arrived at from waypoint 1 once and along the jump leg on every repeat, left
    # once per pass; all along the jump leg
    assert np.dot(tangent(by_last[3], 1.0), jump) > 1 - 1e-6
    assert np.dot(tangent(by_first[3], 0.0), jump) > 1 - 1e-6
    # the source: arrived at on every pass and left along the jump leg on the repeats; the exit
    # after the last pass, across the DO_JUMP item, is a run from the source (it leaves the
    # source along the jump leg too, as the lap arrived there, then turns on to 8)
    assert np.dot(tangent(by_last[6], 1.0), jump) > 1 - 1e-6
    assert by_first[6]["node_seqs"][:2] == [6, 8]
    assert np.dot(tangent(by_first[6], 0.0), jump) > 1 - 1e-6
    # and the curvature bound holds on those runs all the same (scipy, dense sampling)
    for run in (by_last[3], by_first[3], by_last[6], by_first[6]):
        H = run["horizontal"]
        sp = BSpline(np.array(H["knots"]), np.array(H["control_points"]), H["degree"])
        u = np.linspace(0, 1, 20001)
        assert _curvature(sp, u).max() <= Limits(airspeed_m_s=22.0).k_h_1_m * (1 + 1e-6)


def test_an_out_and_back_too_tight_to_smooth_is_kept_as_drawn():
    from uavspline import Mission, MissionItem
    # 15 m out and straight back: shorter than the straight an outside turn needs beyond the
    # far waypoint (300 m out and back now gets a bulb there: uavspline.geometry.turns, single corners)
    pts = [(-35.0, 149.0), (-35.000135, 149.0), (-35.0, 149.0)]
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=500.0)]
    items += [MissionItem(seq=0, command=NAV_WAYPOINT, lat_deg=a, lon_deg=b, alt_m=100.0) for a, b in pts]
    m = Mission.from_items(items)
    # (the segment method's behaviour; the fidelity turns fly it as a loop: tests/test_turnplan.py)
    res = uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), max_items=0, turns="outside")
    assert res.mission == m
    assert any("left as drawn" in w for w in res.warnings)
    with pytest.raises(InfeasibleError, match="left as drawn"):
        uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), max_items=0, strict=True, turns="outside")


def test_a_zig_zag_back_onto_its_start_too_tight_to_smooth_is_kept_as_drawn():
    # out 31 m and back, twice, ending where it starts: the segment method bounds every
    # reversal down until the whole run is its one end point. That crashed (IndexError, a
    # traceback) before; now the run is left as drawn with its warning (hypothesis found it,
    # tests/test_excursion_limit.py)
    from uavspline import Mission, MissionItem
    lat = [-35.0, -35.000279, -35.0, -35.000279, -35.0]
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=-35.0, lon_deg=149.0, alt_m=500.0)]
    items += [MissionItem(seq=0, command=NAV_WAYPOINT, lat_deg=a, lon_deg=149.0, alt_m=100.0) for a in lat]
    m = Mission.from_items(items)
    for turns in ("inside", "outside"):
        res = uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), max_items=0, turns=turns)
        assert res.mission == m
        assert any("left as drawn" in w for w in res.warnings)


def _spline(run):
    H = run["horizontal"]
    return BSpline(np.array(H["knots"]), np.array(H["control_points"]), H["degree"])


@pytest.mark.parametrize("takeoff_en", [None, (0.0, 150.0)], ids=["takeoff-0/0", "takeoff-placed"])
def test_the_leg_from_a_takeoff_to_a_jump_target_joins_the_circuit_without_a_corner(takeoff_en):
    # home, a takeoff, then the circuit T=3 -> 4 -> 5 -> S=6 flown three times (DO_JUMP to T):
    # the leg from the takeoff (a run of two nodes) climbs out straight towards T, then turns
    # to arrive at T along the direction the circuit's curve leaves T
    from uavspline import LocalFrame, Mission, MissionItem
    from uavspline.mission.model import NAV_LAND, NAV_TAKEOFF
    from uavspline.mission.pipeline import climb_out_m
    f0 = LocalFrame(-35.363262, 149.165237)
    lim = Limits(airspeed_m_s=22.0, bank_max_deg=30.0)

    def wp(e, n, cmd=NAV_WAYPOINT, alt=100.0):
        la, lo, _ = f0.enu_to_geodetic([e], [n], 0.0)
        return MissionItem(seq=0, command=cmd, frame=3, lat_deg=float(la[0]), lon_deg=float(lo[0]), alt_m=alt)

    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=0, lat_deg=-35.363262, lon_deg=149.165237,
                         alt_m=584.0),
             MissionItem(seq=0, command=NAV_TAKEOFF, frame=3, param1=15.0, alt_m=40.0) if takeoff_en is None
             else wp(*takeoff_en, NAV_TAKEOFF, 40.0),
             wp(-1200.0, 900.0), wp(-1200.0, -1200.0), wp(1200.0, -1200.0), wp(1200.0, 900.0),
             MissionItem(seq=0, command=DO_JUMP, frame=0, param1=2.0, param2=2.0),
             wp(0.0, 400.0, NAV_LAND, 0.0)]
    m = Mission.from_items(items)
    res = uavspline.smooth_mission(m, lim)
    runs = res.report["runs"]
    leg = next(r for r in runs if r["node_seqs"] == [1, 2])
    circuit = next(r for r in runs if r["first_seq"] == 2)
    sp, nxt = _spline(leg), _spline(circuit)
    e, n, _ = res.frame.geodetic_to_enu(m.items[2].lat_deg, m.items[2].lon_deg, 0.0)
    T = np.array([float(e), float(n)])
    # from home (ArduPlane ignores the takeoff's lat/lon) along home -> T, to T exactly
    assert np.allclose(sp(0.0), [0.0, 0.0], atol=1e-6) and np.allclose(sp(1.0), T, atol=1e-6)
    d0 = sp(0.0, 1)
    assert np.dot(d0 / np.hypot(*d0), T / np.hypot(*T)) > 1 - 1e-9
    # tangent-continuous with the circuit at T (not the jump leg's direction: the circuit's
    # curve leaves T as it can)
    d1, d2 = sp(1.0, 1), nxt(0.0, 1)
    assert np.dot(d1 / np.hypot(*d1), d2 / np.hypot(*d2)) > 1 - 1e-9
    # within the bound (scipy, dense sampling) and straight over the climb-out
    u = _params(sp.t)
    assert _curvature(sp, u).max() <= lim.k_h_1_m * (1 + 1e-6)
    climb = climb_out_m(m, 1, 0, math.radians(res.report["limits"]["climb_deg"]))
    assert climb > 100.0
    pts = sp(u)
    t0 = T / np.hypot(*T)
    on = pts @ t0 <= climb
    on &= np.cumsum(~on) == 0
    assert np.abs(pts[on] @ np.array([-t0[1], t0[0]])).max() < 1e-6
    # the dense waypoints sit between the takeoff and T; the jump still targets T
    out = res.mission.items
    t_out = next(i for i, it in enumerate(out) if it.seq > 1 and it.lat_deg == m.items[2].lat_deg)
    assert out[1].command == NAV_TAKEOFF and t_out > 2
    assert all(it.command == NAV_WAYPOINT for it in out[2:t_out])
    jump = next(it for it in out if it.command == DO_JUMP)
    assert int(jump.param1) == t_out and jump.param2 == 2.0
    uavspline.validate_mission(res.mission)


def test_an_options_record_smooths_as_the_same_options_by_name(tmp_path):
    path = SAMPLES / "survey-short-lanes.waypoints"
    m, by_name = _smooth(path, 22.0, turns="outside", max_items=100, tolerance_m=1.5, pins=[7])
    lim = Limits(airspeed_m_s=22.0)
    opts = uavspline.SmoothOptions(turns="outside", max_items=100, tolerance_m=1.5, pins=[7])
    record = uavspline.smooth_mission(m, lim, opts)
    # a record with some options replaced by name, and a generator of pins (read once)
    mixed = uavspline.smooth_mission(m, lim, uavspline.SmoothOptions(turns="inside", max_items=100),
                                     turns="outside", tolerance_m=1.5, pins=(p for p in [7]))
    files = []
    for i, res in enumerate((by_name, record, mixed)):
        out = tmp_path / f"{i}.waypoints"
        uavspline.write_mission(res.mission, out)
        files.append(out.read_bytes())
        assert json.dumps(res.report, sort_keys=True) == json.dumps(by_name.report, sort_keys=True)
    assert files[0] == files[1] == files[2]
    assert opts.pins == (7,) and by_name.report["turns"] == "outside"
    assert by_name.tolerance_m > 1.5  # the budget coarsened it: the option was read


@pytest.mark.parametrize("options, says", [
    ({"tolerance_m": -1.0}, "tolerance_m must be a positive number of metres, got -1.0"),
    ({"tolerance_v_m": float("nan")}, "tolerance_v_m must be a positive number of metres, got nan"),
    ({"max_items": 2.5}, "max_items must be a whole number >= 0 (0 = unlimited), got 2.5"),
    ({"turns": "sideways"}, "turns must be one of ('fidelity', 'outside', 'inside'), got 'sideways'"),
    ({"max_deviation_m": 0.0}, "max_deviation_m must be a positive number of metres, got 0.0"),
    ({"max_excursion_m": -3.0}, "max_excursion_m must be a positive number of metres, got -3.0"),
    ({"lane_order": "random"}, "lane_order must be one of ('as-drawn', 'alternate', 'shortest'), got 'random'"),
    ({"min_spacing_m": 50.0, "max_spacing_m": 10.0}, "need 0 <= min_spacing_m < max_spacing_m, got 50.0, 10.0"),
])
def test_bad_options_are_refused_when_made_naming_the_value(options, says):
    from uavspline.errors import InputError

    with pytest.raises(InputError) as made:
        uavspline.SmoothOptions(**options)
    assert str(made.value) == says
    m = uavspline.read_mission(SAMPLES / "circuit-sharp.waypoints")
    with pytest.raises(InputError) as by_name:
        uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), **options)
    assert str(by_name.value) == says
    with pytest.raises(InputError, match="options must be a SmoothOptions"):
        uavspline.smooth_mission(m, Limits(airspeed_m_s=22.0), 1.0)
