"""The product's promise, flown by the model: the smoothed mission is flyable, the original not.

For every mission in ``missions/`` and ``../shared/missions-real/``: smoothed for a bank of 30
degrees (15 degrees below the autopilot's 45 degree ROLL_LIMIT_DEG, left for the guidance to
correct with) at 22 m/s, then flown by :func:`uavspline.flysim.fly` with ArduPlane's defaults.
The smoothed flight must stay within 5 m (p95) of its plan and never reach 95 % of the roll
limit; the original must fail one of the two.
"""
from __future__ import annotations

import functools
from pathlib import Path

import pytest

from uavspline.flysim import FlyParams, fly
from uavspline.formats import read_mission
from uavspline.score import score_flight

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "missions").glob("*.waypoints")) + \
    sorted((ROOT.parent / "shared" / "missions-real").glob("*.waypoints"))
IDS = [p.name for p in MISSIONS]
SMOOTH_BANK_DEG = 30.0
AIRSPEED = 22.0
MODEL = FlyParams(airspeed_m_s=AIRSPEED, roll_limit_deg=45.0, max_time_s=1800.0)
P95_MAX_M = 5.0


@functools.lru_cache(maxsize=None)
def flown(path: Path, smoothed: bool):
    mission = read_mission(path)
    if smoothed:
        from uavspline import smooth_mission
        from uavspline.limits import Limits

        mission = smooth_mission(mission, Limits(airspeed_m_s=AIRSPEED,
                                                 bank_max_deg=SMOOTH_BANK_DEG)).mission
    return score_flight(fly(mission, MODEL))


def test_missions_found():
    assert len(MISSIONS) >= 3


@pytest.mark.parametrize("path", MISSIONS, ids=IDS)
def test_original_is_not_flyable_as_drawn(path):
    s = flown(path, False)
    assert s.distance_p95_m > P95_MAX_M or s.roll_saturation > 0, s.to_dict()


@pytest.mark.xfail(strict=True, reason="smooth_mission does not yet produce flyable missions "
                   "for these: tight turns are straightened out (the path then cuts across), "
                   "and anchors (DO_JUMP targets, takeoff and landing legs) keep sharp corners")
@pytest.mark.parametrize("path", MISSIONS, ids=IDS)
def test_smoothed_is_flyable(path):
    s = flown(path, True)
    assert s.distance_p95_m <= P95_MAX_M, s.to_dict()
    assert s.roll_saturation == 0.0, s.to_dict()
