"""Choosing a vehicle among several: real MAVSDK vehicles with different system ids all sending
to one client port on 127.0.0.1 (as several vehicles behind one telemetry link or a GCS router).

The client picks the first autopilot heartbeat by default, the requested system with
``--target-system``, names the system ids it heard when the requested one never appears, and
transfers missions with its vehicle only: the other vehicle is kept busy serving another
client meanwhile, so its mission messages (addressed to the same ground-station id) reach our
port during the transfer, and every mission is checked afterwards by an independent download.
"""
from __future__ import annotations

import dataclasses

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from uavspline import cli, read_mission
from uavspline.errors import LinkError
from uavspline.mavlink.link import connect, open_connection, wait_vehicle
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.sim import SimVehicle, free_udp_port
from uavspline.mavlink.transfer import TransferConfig, compare_missions, download_mission, upload_mission, verify_mission

REPO = Path(__file__).resolve().parents[1]
# loopback timeouts, with retries enough to outlast a MAVSDK server's 2.5 s session hold (it
# ignores a new transfer while it still waits for a client's last ACK); on a loaded machine the
# default 5 x 0.3 s sometimes ran out while the other vehicle was kept busy
CFG = dataclasses.replace(TransferConfig.fast(), retries=15)
BUSY_CFG = dataclasses.replace(CFG, download_window=1)
VEHICLES = (7, 9)
MISSION_TYPES = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_INT",
                 "MISSION_REQUEST", "MISSION_ACK"}


def mission_for(sysid: int, n: int = 120, shift: float = 0.0) -> Mission:
    """Same seqs and commands for every vehicle, different positions: a mixed-up item shows."""
    lat0 = -35.30 - 0.01 * sysid - shift
    items = [MissionItem(seq=i, command=16, frame=3, lat_deg=lat0 + 1.1e-4 * i,
                         lon_deg=149.10 + 0.01 * sysid + 9e-5 * i, alt_m=60.0 + sysid + i % 40)
             for i in range(n)]
    return Mission.from_items(items)


@pytest.fixture(scope="module")
def fleet():
    """Vehicles 7 and 9 sending to one client port; yields (client URL, {sysid: SimVehicle})."""
    port = free_udp_port()
    sims = {s: SimVehicle(system_id=s, mission=mission_for(s), listen_url=f"udpout://127.0.0.1:{port}")
            for s in VEHICLES}
    started = []
    try:
        for sim in sims.values():
            started.append(sim.start())
        yield f"udpin:127.0.0.1:{port}", sims
    finally:
        for sim in started:
            sim.stop()


@pytest.fixture
def reset_missions(fleet):
    """Put every vehicle's original mission back after a test that changed one."""
    yield
    url, _ = fleet
    for s in VEHICLES:
        with connect(url, target_system=s, heartbeat_timeout_s=5) as ln:
            upload_mission(ln, mission_for(s), CFG)
            verify_mission(ln, mission_for(s), CFG)


def held(url: str, sysid: int) -> Mission:
    """The oracle: a fresh link to ``sysid`` and a plain download."""
    with connect(url, target_system=sysid, heartbeat_timeout_s=5) as ln:
        assert ln.target_system == sysid
        return download_mission(ln, CFG).mission


class Busy:
    """Keep ``sim`` serving downloads to another client (same ground-station id 255, over an
    extra connection of that vehicle) until stopped. MAVSDK sends every message on all its
    connections, so the other vehicle's MISSION_COUNT / MISSION_ITEM_INT addressed to system
    255 also arrive on the shared client port."""

    def __init__(self, sim: SimVehicle):
        self.sim = sim
        self.port = free_udp_port()
        self.handle = None
        self.stop_event = threading.Event()
        self.first_done = threading.Event()
        self.downloads = 0
        self.errors: list[str] = []
        self.thread = threading.Thread(target=self._run, name="busy-client", daemon=True)

    def _run(self) -> None:
        try:
            with connect(f"udpout:127.0.0.1:{self.port}", heartbeat_timeout_s=5) as ln:
                while not self.stop_event.is_set():
                    try:
                        # one request at a time: a download lasts longer than the pause
                        # between two, so the other vehicle's traffic overlaps our transfer
                        download_mission(ln, BUSY_CFG)
                        self.downloads += 1
                        self.first_done.set()
                    except Exception as exc:  # reported by the test
                        self.errors.append(str(exc))
        except Exception as exc:
            self.errors.append(str(exc))
        finally:
            self.first_done.set()

    def __enter__(self) -> "Busy":
        self.handle = self.sim.add_connection(f"udpin://127.0.0.1:{self.port}")
        self.thread.start()
        assert self.first_done.wait(15), "busy client never finished a download"
        assert self.downloads > 0, self.errors
        return self

    def __exit__(self, *exc) -> None:
        self.stop_event.set()
        self.thread.join(15)
        self.sim.remove_connection(self.handle)
        assert not self.thread.is_alive()


def count_foreign(link, other: int) -> list[int]:
    """Wrap ``link.recv_match`` and ``link.decode_datagram`` (the transfer loops' raw-frame
    path decodes every datagram it does not take through it, another vehicle's included):
    count mission messages from system ``other`` addressed to us."""
    box = [0]

    def counting(real):
        def recording(*a, **kw):
            msg = real(*a, **kw)
            if (msg is not None and msg.get_srcSystem() == other and msg.get_type() in MISSION_TYPES
                    and getattr(msg, "target_system", None) == link.source_system):
                box[0] += 1
            return msg
        return recording

    link.recv_match = counting(link.recv_match)
    if hasattr(link, "decode_datagram"):
        link.decode_datagram = counting(link.decode_datagram)
    return box


def until_foreign_traffic(link, box, timeout_s: float = 6.0) -> None:
    """Receive until the other vehicle's mission messages reach us, then reset the count.

    MAVSDK sends a message addressed to system 255 only on connections where it has heard
    system 255: the other vehicle must first have heard our heartbeat (sent to every address
    our port heard from, once a second while receiving)."""
    deadline = time.monotonic() + timeout_s
    while box[0] == 0:
        assert time.monotonic() < deadline, "the other vehicle's traffic never reached our port"
        link.recv_match(blocking=True, timeout=0.1)
    box[0] = 0


def test_default_is_the_first_autopilot_heartbeat(fleet):
    url, _ = fleet
    conn = open_connection(url)
    gcs = mavutil.mavlink_connection(url.replace("udpin", "udpout"), source_system=200)
    try:
        order: list[tuple[int, int]] = []
        real = conn.recv_match

        def recording(*a, **kw):
            msg = real(*a, **kw)
            if msg is not None and msg.get_type() == "HEARTBEAT":
                order.append((msg.get_srcSystem(), msg.autopilot))
            return msg

        conn.recv_match = recording
        # another ground station on the same port: heard, but never chosen
        gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        sysid, compid, state = wait_vehicle(conn, 5.0, None, url)
    finally:
        gcs.close()
        conn.close()
    autopilots = [s for s, ap in order if ap != mavutil.mavlink.MAV_AUTOPILOT_INVALID]
    assert sysid == autopilots[0] and sysid in VEHICLES and compid == 1
    assert state.vehicle_type == 1  # the fixed wing MAVSDK vehicle, not the ground station
    with connect(url, heartbeat_timeout_s=5) as ln:
        assert ln.target_system in VEHICLES


@pytest.mark.parametrize("target", VEHICLES)
def test_download_from_the_requested_vehicle_while_the_other_is_busy(fleet, target):
    url, sims = fleet
    other = next(s for s in VEHICLES if s != target)
    with Busy(sims[other]) as busy, connect(url, target_system=target, heartbeat_timeout_s=5) as ln:
        assert ln.target_system == target
        foreign = count_foreign(ln, other)
        until_foreign_traffic(ln, foreign)
        got = [download_mission(ln, CFG).mission for _ in range(3)]
    assert not busy.errors
    assert foreign[0] > 0, "the other vehicle sent nothing during the transfer: nothing tested"
    for m in got:
        assert compare_missions(mission_for(target), m) == []


@pytest.mark.parametrize("target", VEHICLES)
def test_upload_goes_to_the_requested_vehicle_only(fleet, reset_missions, target):
    url, sims = fleet
    other = next(s for s in VEHICLES if s != target)
    new = mission_for(target, n=150, shift=0.05)
    with Busy(sims[other]) as busy, connect(url, target_system=target, heartbeat_timeout_s=5) as ln:
        foreign = count_foreign(ln, other)
        until_foreign_traffic(ln, foreign)
        res = upload_mission(ln, new, CFG)
        verify_mission(ln, new, CFG)
    assert not busy.errors
    assert res.acked and res.count == 150
    assert foreign[0] > 0, "the other vehicle sent nothing during the transfer: nothing tested"
    assert compare_missions(new, held(url, target)) == []
    assert compare_missions(mission_for(other), held(url, other)) == []  # untouched


def test_a_system_id_never_heard_is_a_clear_error_naming_the_ones_heard(fleet):
    url, _ = fleet
    t0 = time.monotonic()
    with pytest.raises(LinkError) as exc:
        connect(url, target_system=5, heartbeat_timeout_s=3.0)
    assert time.monotonic() - t0 < 6
    text = str(exc.value)
    assert "system id 5" in text and "--target-system" in text
    assert "7 (component 1)" in text and "9 (component 1)" in text


def test_cli_download_with_target_system(fleet, tmp_path, capsys):
    url, _ = fleet
    out = tmp_path / "nine.waypoints"
    rc = cli.main(["download", "--connect", url, "--target-system", "9", "-o", str(out), "-q"])
    assert rc == 0
    assert compare_missions(mission_for(9), read_mission(out)) == []
    rc = cli.main(["download", "--connect", url, "--target-system", "5", "--heartbeat-timeout", "2.5",
                   "-o", str(tmp_path / "five.waypoints")])
    err = capsys.readouterr().err
    assert rc == LinkError.exit_code and "system id 5" in err and "7 (component 1)" in err
    assert not (tmp_path / "five.waypoints").exists()


def test_sim_command_system_id(tmp_path):
    """``uavspline sim --system-id 12`` as a process, next to an in-process vehicle 3."""
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "uavspline", "sim", "--listen", f"udpout:127.0.0.1:{port}",
                             "--system-id", "12"], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with SimVehicle(system_id=3, listen_url=f"udpout://127.0.0.1:{port}"):
            with connect(url, target_system=12, heartbeat_timeout_s=15) as ln:
                got = download_mission(ln, CFG).mission
            with connect(url, target_system=3, heartbeat_timeout_s=5) as ln:
                assert len(download_mission(ln, CFG).mission) == 0
        from uavspline.commands._link import bundled_sim_mission

        bundled, _ = bundled_sim_mission()
        assert bundled is not None and len(got) == len(bundled)
        assert compare_missions(bundled, got) == []
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
    assert "system 12" in out, (out, err)
