"""The flight model against real ArduPlane SITL: the same missions flown by both.

Run from the repo root: ``python benchmarks/bench_model_vs_sitl.py [--jobs 2] [--speedup 30]
[--time 900] [MISSION ...]`` (default: every mission in ``missions/`` and
``../shared/missions-real/``). Needs ``../shared/sitl/arduplane`` (or ``$UAVSPLINE_SITL_BINARY``).

Each mission is flown as drawn and smoothed for the vehicle (the library call ``process``
makes: limits from the SITL vehicle's parameters AIRSPEED_CRUISE 22, ROLL_LIMIT_DEG 45,
NAVL1_PERIOD 15, the default airframe), once in SITL (booted at the mission's home, plane.parm
defaults, no wind) and once in the model (``FlyParams.arduplane_sitl`` with the same
parameters, for SITL's flight time). Both flights are scored the same way
(``uavspline.flight.score.score_flight`` against the mission the vehicle held): p95 distance to the
mission and the share of time at >= 95 % of the roll limit. Printed per flight: both values,
their ratio, and whether they agree within max(3 m, 25 %) (p95) and max(0.03, 25 %) (roll
share). Also the p95 distance of the smoothed flights to the *planned path*.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline.mission.formats import read_mission  # noqa: E402

#: The SITL vehicle's parameters that the smoothing and the model read (plane.parm + the flight's).
VEHICLE = {"AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 45.0, "NAVL1_PERIOD": 15.0, "NAVL1_DAMPING": 0.75,
           "WP_RADIUS": 50.0, "TECS_CLMB_MAX": 5.0, "TECS_SINK_MAX": 5.0}


def agree(a: float, b: float, floor: float) -> bool:
    return abs(a - b) <= max(floor, 0.25 * max(abs(a), abs(b)))


def path_distance_p95(result, flight) -> float:
    """p95 distance of the flown track to the planned path, on the first pass through the
    dense waypoints (uavspline.geometry.placement)."""
    from uavspline.geometry.placement import first_pass_on_runs, track_to_path_m

    m = first_pass_on_runs(result, flight.progress, flight.track.t_s)
    if m.sum() < 10:
        return float("nan")
    return float(np.percentile(track_to_path_m(result, flight.track.lat_deg[m], flight.track.lon_deg[m]), 95))


def fly_both(path: Path, smoothed: bool, speedup: float, time_limit: float) -> dict:
    from uavspline import smooth_mission
    from uavspline.flight.airframe import DEFAULT_AIRFRAME
    from uavspline.flight.flysim import FlyParams, fly
    from uavspline.mission.limits import Limits
    from uavspline.mavlink.logs import read_tlog
    from uavspline.flight.score import score_flight
    from uavspline.flight.sitl import fly_mission

    drawn = read_mission(path)
    result = None
    mission = drawn
    if smoothed:
        limits = Limits.from_params(VEHICLE).with_airframe(DEFAULT_AIRFRAME)
        result = smooth_mission(drawn, limits)
        mission = result.mission
    with tempfile.TemporaryDirectory(prefix="bench-model-sitl-") as tmp:
        t0 = time.perf_counter()
        flight = fly_mission(mission, Path(tmp) / "f.tlog", speedup=speedup, time_limit_s=time_limit,
                             params={k: v for k, v in VEHICLE.items() if k != "AIRSPEED_CRUISE"})
        wall = time.perf_counter() - t0
        log = read_tlog(flight.tlog_path)
    held = flight.held
    s_sitl = score_flight(log, plan=held)
    params = FlyParams.from_autopilot(VEHICLE).__dict__
    model = FlyParams.arduplane_sitl(**{k: params[k] for k in (
        "airspeed_m_s", "roll_limit_deg", "wp_radius_m", "navl1_period_s", "navl1_damping",
        "climb_max_m_s", "sink_max_m_s")}, max_time_s=max(30.0, flight.record.flight_time_s))
    sim = fly(held, model)
    s_model = score_flight(sim, plan=held)
    row = {"mission": path.name, "kind": "smoothed" if smoothed else "drawn", "items": len(held),
           "flight_s": flight.record.flight_time_s, "end": flight.record.end, "wall_s": wall,
           "sitl_p95": s_sitl.distance_p95_m, "model_p95": s_model.distance_p95_m,
           "sitl_roll": s_sitl.roll_saturation, "model_roll": s_model.roll_saturation}
    if result is not None:
        row["sitl_path_p95"] = path_distance_p95(result, log)
        row["model_path_p95"] = path_distance_p95(result, sim)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("missions", nargs="*", type=Path)
    ap.add_argument("--jobs", type=int, default=2, help="flights in parallel (default 2)")
    ap.add_argument("--speedup", type=float, default=30.0)
    ap.add_argument("--time", type=float, default=900.0, help="flight-time limit per flight, s")
    args = ap.parse_args(argv)
    missions = args.missions or (sorted((ROOT / "missions").glob("*.waypoints"))
                                 + sorted((ROOT.parent / "shared" / "missions-real").glob("*.waypoints")))
    import os

    from uavspline.flight.sitl import find_binary

    shared = ROOT.parent / "shared" / "sitl" / "arduplane"
    if shared.exists():
        os.environ.setdefault("UAVSPLINE_SITL_BINARY", str(shared))
    try:
        find_binary()
    except Exception as exc:  # noqa: BLE001 - one line, then out
        print(f"no ArduPlane SITL: {exc}")
        return 30
    jobs = [(m, s) for m in missions for s in (False, True)]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(fly_both, m, s, args.speedup, args.time) for m, s in jobs]
        rows = []
        for (m, s), f in zip(jobs, futures):
            try:
                rows.append(f.result())
            except Exception as exc:  # noqa: BLE001 - a mission SITL cannot fly is reported, not fatal
                rows.append({"mission": m.name, "kind": "smoothed" if s else "drawn", "error": str(exc)})
    print(f"{'mission':<30} {'kind':<9} {'flight':>7}  {'p95 SITL':>8} {'model':>7} {'ratio':>6} {'ok':>3}"
          f"  {'roll SITL':>9} {'model':>6} {'ratio':>6} {'ok':>3}  {'path p95 SITL/model':>19}")
    n_ok = n = 0
    for r in rows:
        if "error" in r:
            print(f"{r['mission']:<30} {r['kind']:<9} error: {r['error'][:80]}")
            continue
        ok_d = agree(r["sitl_p95"], r["model_p95"], 3.0)
        ok_r = agree(r["sitl_roll"], r["model_roll"], 0.03)
        n += 1
        n_ok += ok_d and ok_r
        ratio_r = r["model_roll"] / r["sitl_roll"] if r["sitl_roll"] > 0 else float("nan")
        path = (f"{r['sitl_path_p95']:.1f} / {r['model_path_p95']:.1f}" if "sitl_path_p95" in r else "")
        print(f"{r['mission']:<30} {r['kind']:<9} {r['flight_s']:6.0f}s  {r['sitl_p95']:7.1f}m {r['model_p95']:6.1f}m"
              f" {r['model_p95'] / max(r['sitl_p95'], 1e-9):6.2f} {'yes' if ok_d else 'NO':>3}"
              f"  {100 * r['sitl_roll']:8.1f}% {100 * r['model_roll']:5.1f}% {ratio_r:6.2f} {'yes' if ok_r else 'NO':>3}"
              f"  {path:>19}")
    print(f"{n_ok} of {n} flights agree on both (p95 within max(3 m, 25 %), roll share within "
          f"max(3 points, 25 %)); {time.perf_counter() - t0:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
