"""The product's main job against real ArduPlane SITL: ``uavspline process --connect tcp:...``
verifies on every mission of ``missions/`` and ``../shared/missions-real/`` (SITL booted at the
mission's home, the mission preloaded), the vehicle then holds what ``-o`` saved, item for item at
the vehicle's precision; round trips of 1 and 600 items, 700 refused (this SITL stores 625), and
``process`` smoothing again for fewer items when the vehicle has no room; an upload cut mid-way is
restored and verified. Skipped with the reason where ../shared/sitl/arduplane is absent."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from _arduplane import MISSIONS, REPO, SPEEDUP, require_sitl
from uavspline.mission.formats import read_mission
from uavspline.mission.model import FRAME_GLOBAL, NAV_WAYPOINT, Mission, MissionItem
from uavspline.flight.sitl import SitlInstance, mission_home
from tests.project_data import real_missions

pytestmark = pytest.mark.sitl

MISSION_FILES = sorted(MISSIONS.glob("*.waypoints")) + real_missions()


def _process(url, *args, timeout=180):
    return subprocess.run([sys.executable, "-m", "uavspline", "process", "--connect", url, *map(str, args)],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


def _stored(it: MissionItem) -> tuple:
    """What ArduPlane keeps of an item, as integers: command, lat/lon in 1e-7 deg, altitude in cm,
    param1-4 as float32 (the independent reading of the precision the vehicle stores)."""
    return (it.command, round(it.lat_deg * 1e7), round(it.lon_deg * 1e7), round(it.alt_m * 100),
            tuple(np.float32(getattr(it, f"param{k}")).tobytes() for k in range(1, 5)))


def assert_holds(held: Mission, saved: Mission) -> None:
    assert len(held) == len(saved)
    # item 0 is the vehicle's own home; every other item as saved, at the vehicle's precision
    diffs = [(i, _stored(a), _stored(b)) for i, (a, b) in enumerate(zip(held.items[1:], saved.items[1:]), 1)
             if _stored(a) != _stored(b)]
    assert not diffs, diffs[:5]


@pytest.mark.parametrize("path", MISSION_FILES, ids=lambda p: p.name)
def test_process_verifies_on_arduplane_and_the_vehicle_holds_what_it_saved(path, tmp_path):
    binary = require_sitl()
    drawn = read_mission(path)
    out = tmp_path / "smoothed.waypoints"
    with SitlInstance(binary, home=mission_home(drawn), speedup=SPEEDUP) as sitl:
        sitl.upload(drawn)
        r = _process(sitl.serial1_url, "-o", out, "--backup", tmp_path / "backup.waypoints")
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr
        assert "verified" in r.stdout.splitlines()[-1]
        held = sitl.download()
    saved = read_mission(out)
    assert len(saved) > len(drawn)  # it was smoothed (dense waypoints), not passed through
    assert_holds(held, saved)


def _dense(n_items: int) -> Mission:
    """Home at CMAC then n-1 waypoints on a spiral at fractional altitudes (stored to the cm)."""
    k = np.arange(n_items - 1)
    lat = -35.363262 + 1e-4 * np.sin(k / 7.0) * (1 + k / 100.0)
    lon = 149.165237 + 1e-4 * np.cos(k / 7.0) * (1 + k / 100.0)
    alt = np.round(60.0 + 0.37 * k, 2)
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL, lat_deg=-35.363262,
                         lon_deg=149.165237, alt_m=584.0)]
    items += [MissionItem(seq=0, command=NAV_WAYPOINT, frame=3, lat_deg=round(float(a), 7),
                          lon_deg=round(float(b), 7), alt_m=float(c)) for a, b, c in zip(lat, lon, alt)]
    return Mission.from_items(items)


@pytest.mark.parametrize("n_items", [1, 600])
def test_round_trip_through_arduplane(sitl_session, n_items):
    from uavspline.mavlink.transfer import download_mission, upload_mission

    m = _dense(n_items)
    res = upload_mission(sitl_session.link, m)
    assert res.acked and res.count == n_items
    held = download_mission(sitl_session.link).mission
    assert_holds(held, m)


def test_params_in_x_y_reach_arduplane_as_drawn(sitl_session):
    # ArduPilot reads x / y of DO_DIGICAM_CONTROL / _CONFIGURE and NAV_SCRIPT_TIME as plain
    # integers (uint8, int16): sent as degrees * 1e7, a shot command 1 was held as 128 and a
    # script argument 13 as -23424, and the verification failed (rust-aerobatics)
    from uavspline.mavlink.transfer import download_mission, upload_mission, verify_mission
    from tests.test_transfer import _params_in_xy

    # (not its MAV_FRAME_MISSION DO_CHANGE_SPEED: ArduPilot keeps no x / y for that command)
    m = Mission.from_items([it for it in _params_in_xy().items if it.command != 178], has_home=True)
    assert upload_mission(sitl_session.link, m).acked
    verify_mission(sitl_session.link, m)
    held = download_mission(sitl_session.link).mission
    assert [(it.command, it.lat_deg, it.lon_deg) for it in held.items[2:5]] == \
        [(203, 1.0, 2.0), (202, 3.0, 0.0), (42702, 13.0, 17.0)]


def test_700_items_are_refused_at_once_and_the_vehicle_keeps_its_mission(sitl_session):
    # this ArduPlane SITL build stores 625 items (HAL storage): a 700-item upload gets NO_SPACE
    # on MISSION_COUNT, before anything is truncated
    from uavspline.errors import TransferError
    from uavspline.mavlink.transfer import download_mission, upload_mission

    before = _dense(50)
    upload_mission(sitl_session.link, before)
    with pytest.raises(TransferError) as ei:
        upload_mission(sitl_session.link, _dense(700))
    assert ei.value.code == 4  # MAV_MISSION_NO_SPACE
    assert_holds(download_mission(sitl_session.link).mission, before)


def test_an_upload_cut_mid_way_is_restored_and_verified(tmp_path):
    """Every MISSION_ITEM_INT from seq 10 of the smoothed mission's uploads is lost on the link
    (the restore's upload, of another item count, goes through): process must put the original
    back, verified, and say so (exit 20)."""
    from uavspline.mavlink.relay import TcpRelay

    binary = require_sitl()
    drawn = read_mission(MISSIONS / "circuit-sharp.waypoints")
    state = {"count": None}

    def cut(direction, msg, relay):
        if direction != "up":
            return False
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            state["count"] = msg.count
        return (kind == "MISSION_ITEM_INT" and state["count"] not in (None, len(drawn))
                and msg.seq >= 10)

    with SitlInstance(binary, home=mission_home(drawn), speedup=SPEEDUP) as sitl:
        sitl.upload(drawn)
        original = sitl.download()  # as the vehicle stores it (LAND's param4, its home)
        with TcpRelay(int(sitl.serial1_url.rsplit(":", 1)[1]), hook=cut) as relay:
            r = _process(relay.client_url, "--backup", tmp_path / "backup.waypoints", "--timeout", "0.5",
                         "--retries", "2")
        held = sitl.download()
    assert r.returncode == 20, r.stdout[-2000:] + r.stderr
    assert "the original mission was restored and verified" in r.stderr
    assert relay.counts["up"]["dropped"] > 0
    assert held.items[1:] == original.items[1:]  # item 0: the vehicle's home, its own to move


def _zigzag(n_legs: int, leg_m: float = 250.0) -> Mission:
    """Home at CMAC, then waypoints zig-zagging +-34 degrees about east (68 degree corners)."""
    import math

    from uavspline.mission.geo import LocalFrame

    f = LocalFrame(-35.363262, 149.165237)
    e = n = 0.0
    items = [MissionItem(seq=0, command=NAV_WAYPOINT, frame=FRAME_GLOBAL, lat_deg=-35.363262,
                         lon_deg=149.165237, alt_m=584.0)]
    for k in range(n_legs):
        h = 0.6 if k % 2 == 0 else -0.6
        e, n = e + leg_m * math.cos(h), n + leg_m * math.sin(h)
        la, lo, _ = f.enu_to_geodetic(e, n, 0.0)
        items.append(MissionItem(seq=0, command=NAV_WAYPOINT, frame=3, lat_deg=round(float(la), 7),
                                 lon_deg=round(float(lo), 7), alt_m=100.0))
    return Mission.from_items(items)


def test_process_smooths_again_for_fewer_items_when_the_vehicle_has_no_room(tmp_path):
    # 120 sharp corners smooth to ~950 items; process assumes ArduPilot's 700, this SITL holds
    # 625: NO_SPACE (the vehicle keeps its mission), then again for fewer, until it fits
    binary = require_sitl()
    drawn = _zigzag(120)
    out = tmp_path / "smoothed.waypoints"
    with SitlInstance(binary, home=mission_home(drawn), speedup=SPEEDUP) as sitl:
        sitl.upload(drawn)
        r = _process(sitl.serial1_url, "-o", out, "--backup", tmp_path / "backup.waypoints", timeout=420)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr
        assert "verified" in r.stdout.splitlines()[-1]
        assert (r.stdout + r.stderr).count("no room for") >= 1, r.stdout[-3000:] + r.stderr[-2000:]
        held = sitl.download()
    saved = read_mission(out)
    assert 400 < len(saved) <= 625
    assert_holds(held, saved)


def test_process_with_an_explicit_budget_does_not_shrink_it(tmp_path):
    # --max-items is the user's word: a NO_SPACE then is the error (restored, exit 20), not a retry
    binary = require_sitl()
    drawn = _zigzag(120)
    with SitlInstance(binary, home=mission_home(drawn), speedup=SPEEDUP) as sitl:
        sitl.upload(drawn)
        r = _process(sitl.serial1_url, "--max-items", 700, "--backup", tmp_path / "backup.waypoints", timeout=300)
        held = sitl.download()
    assert r.returncode == 20, r.stdout[-2000:] + r.stderr
    assert "no room for" not in r.stdout + r.stderr
    assert "NO_SPACE" in r.stdout + r.stderr
    assert len(held) == len(drawn)  # the original, restored

