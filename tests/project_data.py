"""Where the tests find real data: the project's own copy first, ``../shared`` only for what the
project does not ship.

The project ships two of the real missions (``sitl_logs/flaps.waypoints`` and
``sitl_logs/CMAC-grid.waypoints``, the missions of its SITL logs) and every SITL log it tests
on; a user's clone has no ``../shared``, so a test that reads those from there would skip
although the data is in the clone.
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The real missions the project ships (beside the SITL logs flown with them).
PROJECT_MISSIONS = ROOT / "sitl_logs"
#: The team's shared real missions (developer machines and CI only).
SHARED_MISSIONS = ROOT.parent / "shared" / "missions-real"


def real_mission(name: str) -> Path:
    """The real mission ``name``: the project's copy when it ships one, else ``../shared``'s
    (which may not exist: callers skip on a missing path)."""
    own = PROJECT_MISSIONS / name
    return own if own.exists() else SHARED_MISSIONS / name


def real_missions() -> list[Path]:
    """Every real mission there is, by name: the project's copies, then the ones only
    ``../shared`` has."""
    names = {p.name for p in PROJECT_MISSIONS.glob("*.waypoints")}
    if SHARED_MISSIONS.is_dir():
        names |= {p.name for p in SHARED_MISSIONS.glob("*.waypoints")}
    return [real_mission(n) for n in sorted(names)]
