"""Fidelity of the planned path, segment-method turns against fidelity turns, per mission.

Run from the repo root: ``python benchmarks/bench_turns.py``. For every mission in
``missions/``, ``../shared/missions-real/`` and, when the environment variable
``UAVSPLINE_AP_MISSIONS`` names a directory, the ArduPlane missions of ArduPilot's test suite
kept there (``*.txt`` / ``*.waypoints``; the project does not ship them), smooths it with
``--turns outside`` (the segment method, the default before) and ``--turns fidelity`` (the
default now), for a 22 m/s aircraft at two turn radii: the 45 degree formula (49.4 m) and the
command line's default airframe (its real turn rate, :mod:`uavspline.flight.airframe`), and prints the
fidelity of the planned mission to the drawn one (docs/fidelity.md): the excursion in turn
radii, the length ratio, the worst drawn waypoint's distance, the mean and worst share of the
legs >= 200 m followed along their line. For the test-suite directory it then prints issue 12's
count: the share of missions within x1.4 of the drawn length and two turn radii of the legs,
and the medians; and over every mission with long legs, how much of them is followed (the mean
of the missions' means and of their worst legs, how many have no long leg under 40 %).
"""
from __future__ import annotations

import math
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavspline import InfeasibleError, Limits, read_mission, smooth_mission  # noqa: E402
from uavspline.geometry.arcs import PEAK_FACTOR  # noqa: E402
from uavspline.errors import UavsplineError  # noqa: E402

DIRS = [("missions", ROOT / "missions"), ("missions-real", ROOT / ".." / "shared" / "missions-real")]
TURNS = ("outside", "fidelity")


def limits_sets():
    from uavspline.flight.airframe import DEFAULT_AIRFRAME

    base = Limits(airspeed_m_s=22.0)
    return [("45 deg formula", base), ("default airframe", base.with_airframe(DEFAULT_AIRFRAME))]


def score(path: Path, limits, turns: str):
    """(excursion in turn radii, length ratio, worst waypoint m, mean share, worst share) or a
    reason string."""
    try:
        mission = read_mission(str(path))
        res = smooth_mission(mission, limits, max_items=0, turns=turns)
    except (InfeasibleError, UavsplineError) as exc:
        return f"fails: {str(exc)[:60]}"
    f = res.fidelity
    if f is None or f.length_ratio is None:
        return "nothing to score"
    radius = res.report["limits"]["turn_radius_m"]
    w = f.worst_waypoint
    mean = f.leg_share_mean
    worst = f.worst_leg
    return (f.excursion_m / radius, f.length_ratio, w.distance_m if w else 0.0,
            mean if mean is not None else float("nan"), worst.share if worst else float("nan"))


def cell(v) -> str:
    if isinstance(v, str):
        return v
    exc, ratio, wp, mean, worst = v
    return f"{exc:.1f} R, x{ratio:.2f}, wp {wp:.0f} m, legs {100 * mean:.0f}/{100 * worst:.0f} %"


def main() -> None:
    dirs = list(DIRS)
    ap = os.environ.get("UAVSPLINE_AP_MISSIONS")
    if ap:
        dirs.append(("ArduPilot test suite", Path(ap)))
    for lname, limits in limits_sets():
        print(f"\n## {lname}: turn radius {1 / limits.k_h_1_m:.1f} m")
        print("| mission | " + " | ".join(f"--turns {t}" for t in TURNS) + " |")
        print("|---|" + "---|" * len(TURNS))
        suite = {t: [] for t in TURNS}
        every = {t: [] for t in TURNS}
        for dname, d in dirs:
            if not d.is_dir():
                print(f"| ({d} absent: skipped) |")
                continue
            files = sorted(d.glob("*.waypoints")) + sorted(d.glob("*.txt"))
            for path in files:
                row = [score(path, limits, t) for t in TURNS]
                print(f"| {dname}/{path.name} | " + " | ".join(cell(v) for v in row) + " |")
                for t, v in zip(TURNS, row):
                    if not isinstance(v, str):
                        every[t].append(v)
                if dname == "ArduPilot test suite":
                    for t, v in zip(TURNS, row):
                        if not isinstance(v, str):
                            suite[t].append(v)
        for t in TURNS:
            rows = suite[t]
            if not rows:
                continue
            ok = sum(1 for exc, ratio, *_ in rows if ratio <= 1.4 and exc <= 2.0)
            # the fidelity turns plan at PEAK_FACTOR / k_max: two of those radii
            ok_plan = sum(1 for exc, ratio, *_ in rows if ratio <= 1.4 and exc <= 2.0 * PEAK_FACTOR)
            print(f"test suite, --turns {t}: {ok} of {len(rows)} within x1.4 and 2 turn radii "
                  f"({100 * ok / len(rows):.0f} %; {ok_plan} within 2 planning radii of {PEAK_FACTOR:g} R); "
                  f"median x{statistics.median(r[1] for r in rows):.2f}, "
                  f"{statistics.median(r[0] for r in rows):.1f} turn radii")
        for t in TURNS:
            # the missions with long legs, every folder: how much of them is flown along the line
            rows = [r for r in every[t] if not math.isnan(r[3])]
            if not rows:
                continue
            fine = sum(1 for r in rows if r[4] >= 0.4)
            print(f"long legs, --turns {t}, {len(rows)} missions with legs >= 200 m: followed "
                  f"{100 * statistics.mean(r[3] for r in rows):.1f} % on average, each mission's worst "
                  f"{100 * statistics.mean(r[4] for r in rows):.1f} % on average, {fine} with none under 40 %; "
                  f"mean length x{statistics.mean(r[1] for r in rows):.3f}")


if __name__ == "__main__":
    main()
