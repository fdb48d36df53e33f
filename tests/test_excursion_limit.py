"""--max-excursion: the smoothed mission refused when it leaves the drawn legs by more than M,
checked against a brute-force distance oracle; its relation to --max-deviation (per corner)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from uavspline import InfeasibleError, read_mission
from uavspline.mission.fidelity import drawn_route, fidelity_frame
from uavspline.mission.geo import LocalFrame
from uavspline.mission.limits import Limits
from uavspline.mission.model import Mission, MissionItem
from uavspline.mission.pipeline import smooth_mission

REPO = Path(__file__).resolve().parents[1]
CIRCUIT = REPO / "missions" / "circuit-sharp.waypoints"
LIMITS = Limits.from_params({}, airspeed_m_s=22.0)
ORIGIN = (-35.363262, 149.165237)


def _oracle_excursion(original: Mission, smoothed: Mission) -> float:
    """Largest distance from the smoothed mission's route, every 0.5 m, to the drawn route:
    plain point-to-segment distances, every point against every segment."""
    frame = fidelity_frame(original)
    drawn = drawn_route(original, frame).points_en
    path = drawn_route(smoothed, frame).points_en
    pts = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        k = max(1, int(math.ceil(np.hypot(*(b - a)) / 0.5)))
        pts.extend(a + (b - a) * t for t in np.linspace(0, 1, k + 1)[1:])
    P = np.array(pts)
    best = np.full(len(P), np.inf)
    for a, b in zip(drawn[:-1], drawn[1:]):
        d = b - a
        L2 = float(d @ d)
        t = np.clip(((P - a) @ d) / L2, 0, 1) if L2 > 0 else np.zeros(len(P))
        best = np.minimum(best, np.hypot(*(P - a - t[:, None] * d).T))
    return float(best.max())


def test_max_excursion_refuses_exactly_beyond_the_oracle():
    m = read_mission(CIRCUIT)
    free = smooth_mission(m, LIMITS, turns="inside")
    e = _oracle_excursion(m, free.mission)
    assert e > 20
    ok = smooth_mission(m, LIMITS, turns="inside", max_excursion_m=e + 2.0)
    assert ok.report["max_excursion"]["excursion_m"] == pytest.approx(e, abs=1.0)
    with pytest.raises(InfeasibleError) as ei:
        smooth_mission(m, LIMITS, turns="inside", max_excursion_m=e - 2.0)
    msg = str(ei.value)
    assert msg.startswith(f"seq {ei.value.seq}: the smoothed path leaves the drawn legs by ")
    assert f"(--max-excursion {e - 2.0:g} m)" in msg and "\n" not in msg
    assert ei.value.exit_code == 4


def test_outside_u_turns_beyond_the_excursion_are_flown_inside():
    m = read_mission(CIRCUIT)
    out = smooth_mission(m, LIMITS, turns="outside")  # the segment method's U-turn bulbs
    assert out.report["outside_turns"]
    e_out = _oracle_excursion(m, out.mission)
    e_in = _oracle_excursion(m, smooth_mission(m, LIMITS, turns="inside").mission)
    assert e_in + 10 < e_out
    limit = 0.5 * (e_in + e_out)
    r = smooth_mission(m, LIMITS, max_excursion_m=limit, turns="outside")
    assert r.report["turns"] == "inside" and r.report["turns_forced"] == "inside"
    assert any("U-turns are flown inside" in w for w in r.warnings)
    assert _oracle_excursion(m, r.mission) <= limit


def _waypoints(points_en):
    f = LocalFrame(*ORIGIN)
    lat, lon, _ = f.enu_to_geodetic(np.array([p[0] for p in points_en]), np.array([p[1] for p in points_en]))
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=ORIGIN[0], lon_deg=ORIGIN[1], alt_m=584.0)]
    items += [MissionItem(seq=0, command=16, frame=3, lat_deg=float(a), lon_deg=float(o), alt_m=100.0)
              for a, o in zip(lat, lon)]
    return Mission.from_items(items)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.floats(-1500, 1500), st.floats(-1500, 1500)), min_size=3, max_size=7)
       .filter(lambda p: min(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(p[:-1], p[1:])) > 30))
def test_excursion_never_exceeds_the_per_corner_deviation(points):
    """Waypoints only (one run, no anchors): the nearest drawn leg is never further than the two
    at the corner, so --max-excursion M passes wherever --max-deviation M does (up to the
    tolerance between the dense route and the curve)."""
    m = _waypoints(points)
    try:
        r = smooth_mission(m, LIMITS, turns="inside")
    except InfeasibleError:
        return  # a run too tight to smooth: nothing to compare
    dev = max((c["deviation_m"] for run in r.report["runs"] for c in run.get("corner_deviation_m", ())), default=0.0)
    assert _oracle_excursion(m, r.mission) <= dev + r.tolerance_m + 0.5


def test_cli_max_excursion_exit_code_and_nothing_written(tmp_path, capsys):
    from uavspline.cli import main

    out = tmp_path / "o.waypoints"
    rc = main(["smooth", str(CIRCUIT), "-o", str(out), "--airspeed", "22", "--max-excursion", "10"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 4 and not out.exists() and list(tmp_path.iterdir()) == []
    assert len(err) == 1 and "--max-excursion 10 m" in err[0]
    # the old per-corner flag still refuses the same mission
    rc = main(["smooth", str(CIRCUIT), "-o", str(out), "--airspeed", "22", "--max-deviation", "10", "-q"])
    assert rc == 4 and not out.exists()


def test_process_max_excursion_uploads_nothing(tmp_path, capsys):
    from uavspline.cli import main
    from uavspline.mavlink.link import connect
    from uavspline.mavlink.sim import SimVehicle
    from uavspline.mavlink.transfer import TransferConfig, compare_missions, download_mission

    original = read_mission(CIRCUIT)
    out = tmp_path / "s.waypoints"
    with SimVehicle(mission=original) as sim:
        rc = main(["process", "--connect", sim.client_url, "--max-excursion", "10", "-o", str(out),
                   "--backup", str(tmp_path / "b.waypoints")])
        with connect(sim.client_url) as link:
            held = download_mission(link, TransferConfig.fast()).mission
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 4 and len(err) == 1 and "--max-excursion 10 m" in err[0]
    assert not out.exists() and compare_missions(original, held) == []
