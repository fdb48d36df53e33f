"""Where the tests find real ArduPlane SITL, and how they skip without it.

The binary is read from ``../shared/sitl/arduplane`` relative to the repository root (every
developer machine and CI have it; a user's clone does not, and those tests skip with the reason).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from uavspline.mission.model import FRAME_GLOBAL, NAV_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem

REPO = Path(__file__).resolve().parents[1]
SITL_DIR = REPO.parent / "shared" / "sitl"
SITL_BINARY = SITL_DIR / "arduplane"
MISSIONS = REPO / "missions"
REAL_MISSIONS = REPO.parent / "shared" / "missions-real"
#: Fast enough to keep the suite short, slow enough for ArduPlane's 50 Hz loop on a busy machine.
SPEEDUP = 30.0


def have_sitl() -> bool:
    return SITL_BINARY.is_file()


def require_sitl() -> Path:
    """The binary's path, or skip the calling test with the reason."""
    if not have_sitl():
        pytest.skip(f"ArduPlane SITL not found at {SITL_BINARY} (the real autopilot these tests "
                    "fly; see ../shared/sitl/README.md)")
    return SITL_BINARY


def short_mission() -> Mission:
    """Home at CMAC, a takeoff, three waypoints (about 1.6 km, right angles): a minute of flight."""
    def wp(lat, lon, alt):
        return MissionItem(seq=0, command=NAV_WAYPOINT, frame=3, lat_deg=lat, lon_deg=lon, alt_m=alt)

    return Mission.from_items([
        MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL, lat_deg=-35.363262,
                    lon_deg=149.165237, alt_m=584.0),
        MissionItem(seq=0, command=NAV_TAKEOFF, frame=3, param1=15.0, alt_m=40.0),
        wp(-35.3590, 149.1652, 60.0), wp(-35.3590, 149.1700, 60.0), wp(-35.3630, 149.1700, 60.0)])
