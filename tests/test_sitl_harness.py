"""uavspline.flight.sitl: finding the binary, claiming instances, booting, recording and stopping real
ArduPlane SITL (the tests that boot it skip where ../shared/sitl/arduplane is absent)."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pyproj import Geod

from _arduplane import REPO, SPEEDUP, require_sitl, short_mission
from uavspline.errors import SitlError
from uavspline.mission.model import FRAME_GLOBAL, NAV_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem
from uavspline.flight.sitl import (
    BINARY_ENV,
    SitlInstance,
    allocate_instance,
    find_binary,
    mission_home,
    serial0_port,
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by its parent) counts as gone
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


# --- finding the binary ---------------------------------------------------------------------

def test_no_binary_given_names_the_option_and_the_variable(monkeypatch):
    monkeypatch.delenv(BINARY_ENV, raising=False)
    with pytest.raises(SitlError) as ei:
        find_binary(None)
    assert "--binary" in str(ei.value) and BINARY_ENV in str(ei.value)
    assert ei.value.exit_code == 30


def test_missing_and_non_executable_binaries_are_named(tmp_path, monkeypatch):
    with pytest.raises(SitlError, match="does not exist"):
        find_binary(tmp_path / "nope")
    plain = tmp_path / "plain"
    plain.write_text("not a program")
    plain.chmod(0o644)
    monkeypatch.setenv(BINARY_ENV, str(plain))
    with pytest.raises(SitlError, match=rf"{plain}.*\${BINARY_ENV}.*not an executable"):
        find_binary(None)


def test_a_binary_that_exits_at_boot_is_one_error_and_leaves_nothing(tmp_path):
    fake = tmp_path / "arduplane"
    fake.write_text("#!/bin/sh\necho 'Unknown option --model'\nexit 3\n")
    fake.chmod(0o755)
    inst = SitlInstance(fake, boot_timeout_s=10)
    with pytest.raises(SitlError, match=r"exited with code 3 during boot: its last output: Unknown option"):
        inst.start()
    assert not inst.workdir.exists()
    # the instance number is free again
    again = allocate_instance(range(inst.instance, inst.instance + 1))
    again.release()


# --- instances ------------------------------------------------------------------------------

def test_instances_are_never_shared_between_holders():
    a = allocate_instance(range(200, 204))
    b = allocate_instance(range(200, 204))
    try:
        assert a.instance != b.instance
    finally:
        a.release()
        b.release()


def test_an_instance_locked_by_another_process_or_whose_port_is_taken_is_skipped():
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent("""
            import sys, time
            from uavspline.flight.sitl import allocate_instance
            lock = allocate_instance(range(210, 211))
            print(lock.instance, flush=True)
            time.sleep(30)
        """)], cwd=REPO, stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    listener = socket.socket()
    try:
        assert holder.stdout.readline().strip() == "210"
        listener.bind(("0.0.0.0", serial0_port(211)))
        listener.listen(1)
        lock = allocate_instance(range(210, 213))
        try:
            assert lock.instance == 212
        finally:
            lock.release()
    finally:
        listener.close()
        holder.kill()
        holder.wait()


def test_no_free_instance_is_an_error():
    a = allocate_instance(range(220, 221))
    try:
        with pytest.raises(SitlError, match="no free SITL instance in 220-220"):
            allocate_instance(range(220, 221))
    finally:
        a.release()


def test_serial0_buffer_keeps_reading_a_peer_that_our_side_leaves_unread():
    """SITL blocks on a full TCP socket (its whole simulation stops): the hop must keep its
    writes flowing while our side reads nothing, keep the newest bytes, and pass ours through."""
    import threading

    from uavspline.flight.sitl import Serial0Buffer

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    hop = Serial0Buffer(server.getsockname()[1], cap_bytes=1 << 20)
    hop.connect_upstream()
    peer, _ = server.accept()
    sent = []

    def write():  # 16 MB, far beyond every socket buffer on the way
        chunk = bytes(range(256)) * 256
        for i in range(256):
            peer.sendall(chunk)
            sent.append(i)

    writer = threading.Thread(target=write, daemon=True)
    ours = socket.create_connection(("127.0.0.1", hop.port))
    try:
        writer.start()
        writer.join(timeout=30)
        assert not writer.is_alive() and len(sent) == 256  # never blocked on us
        assert hop.dropped_bytes > 0
        ours.sendall(b"to the vehicle")
        peer.settimeout(5)
        assert peer.recv(100) == b"to the vehicle"
        ours.settimeout(5)
        got = b""
        while len(got) < (1 << 20) - (1 << 17):
            got += ours.recv(1 << 16)
        assert got[:256] in (bytes(range(256))[k:] + bytes(range(256))[:k] for k in range(256))
    finally:
        ours.close()
        peer.close()
        hop.stop()
        server.close()


# --- home -----------------------------------------------------------------------------------

def _wp(lat, lon, alt=100.0, command=NAV_WAYPOINT, frame=3):
    return MissionItem(seq=0, command=command, frame=frame, lat_deg=lat, lon_deg=lon, alt_m=alt)


def test_home_is_the_home_item_heading_along_the_first_leg_after_takeoff():
    m = Mission.from_items([_wp(-35.0, 149.0, 600.0, frame=FRAME_GLOBAL),
                            _wp(-35.01, 149.0, 50.0, command=NAV_TAKEOFF),  # not flown to
                            _wp(-34.99, 149.01), _wp(-34.98, 149.0)])
    h = mission_home(m)
    az, _, _ = Geod(ellps="WGS84").inv(149.0, -35.0, 149.01, -34.99)
    assert (h.lat_deg, h.lon_deg, h.alt_m, h.source) == (-35.0, 149.0, 600.0, "home item")
    assert h.heading_deg == pytest.approx(az % 360, abs=0.2)


def test_home_at_0_0_falls_back_to_the_first_positioned_item():
    m = Mission.from_items([_wp(0.0, 0.0, 0.0, frame=FRAME_GLOBAL), _wp(-35.0, 149.0), _wp(-35.0, 149.01)])
    h = mission_home(m)
    assert (h.lat_deg, h.lon_deg, h.alt_m, h.source) == (-35.0, 149.0, 0.0, "first positioned item")
    assert h.heading_deg == pytest.approx(90.0, abs=0.1)
    with pytest.raises(SitlError, match="no positioned item"):
        mission_home(Mission.from_items([_wp(0.0, 0.0, frame=FRAME_GLOBAL)]))


# --- real ArduPlane -------------------------------------------------------------------------

@pytest.mark.sitl
def test_session_instance_takes_params_and_missions_and_records_both_directions(sitl_session, tmp_path):
    from pymavlink import mavutil

    from uavspline.mavlink.params import read_params
    from uavspline.flight.sitl import TRANSFER_SPEEDUP

    sitl = sitl_session
    # booted at SPEEDUP, waiting at the transfer speed (ArduPlane's protocol timeouts in flight time)
    assert read_params(sitl.link, ["SIM_SPEEDUP"]).values == {"SIM_SPEEDUP": TRANSFER_SPEEDUP}
    assert sitl.speedup == SPEEDUP > TRANSFER_SPEEDUP
    sitl.set_params({"WP_RADIUS": 40.0})
    m = Mission.from_items([_wp(-35.363262, 149.165237, 584.0, frame=FRAME_GLOBAL),
                            _wp(-35.36, 149.165237, 100.25), _wp(-35.36, 149.17, 120.0)])
    sitl.upload(m)  # verified by read-back inside
    held = sitl.download()
    assert [(it.command, round(it.lat_deg * 1e7), round(it.lon_deg * 1e7), round(it.alt_m * 100))
            for it in held.items[1:]] == [
        (it.command, round(it.lat_deg * 1e7), round(it.lon_deg * 1e7), round(it.alt_m * 100))
        for it in m.items[1:]]
    sitl.tlog.flush()
    conn = mavutil.mavlink_connection(str(sitl.tlog_path))
    seen = {}
    stamps = []
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        seen.setdefault(msg.get_srcSystem(), set()).add(msg.get_type())
        stamps.append(msg._timestamp)
    conn.close()
    assert {"PARAM_SET", "MISSION_COUNT", "MISSION_ITEM_INT", "HEARTBEAT"} <= seen[255]
    assert {"PARAM_VALUE", "MISSION_REQUEST", "MISSION_ACK", "GLOBAL_POSITION_INT", "ATTITUDE"} <= seen[1] \
        or {"PARAM_VALUE", "MISSION_REQUEST_INT", "MISSION_ACK", "GLOBAL_POSITION_INT", "ATTITUDE"} <= seen[1]
    assert abs(stamps[-1] - time.time()) < 600 and stamps == sorted(stamps)


@pytest.mark.sitl
def test_stop_terminates_the_process_and_removes_its_directory():
    binary = require_sitl()
    with SitlInstance(binary, speedup=SPEEDUP) as sitl:
        pid, workdir = sitl.pid, sitl.workdir
        assert _alive(pid) and workdir.is_dir()
        assert sitl.serial1_url == f"tcp:127.0.0.1:{5762 + 10 * sitl.instance}"
    assert not _alive(pid) and not workdir.exists()


def _default_sigint():
    """In the child before it runs: Ctrl-C's default. A test run started in the background by a
    shell without job control inherits SIGINT ignored, and Python then keeps it ignored, so the
    owner never saw the Ctrl-C this test sends (it failed so, not the product)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.sitl
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_to_the_owner_stops_sitl(sig):
    binary = require_sitl()
    owner = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import time
            from uavspline.flight.sitl import SitlInstance
            with SitlInstance({str(binary)!r}, speedup={SPEEDUP}) as sitl:
                print(sitl.pid, sitl.workdir, flush=True)
                time.sleep(60)
        """)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)}, preexec_fn=_default_sigint)
    try:
        line = owner.stdout.readline().split()
        assert line, owner.stderr.read()
        pid, workdir = int(line[0]), Path(line[1])
        assert _alive(pid)
        owner.send_signal(sig)
        owner.wait(timeout=20)
        deadline = time.monotonic() + 10
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _alive(pid) and not workdir.exists()
    finally:
        if owner.poll() is None:
            owner.kill()
            owner.wait()


@pytest.mark.sitl
def test_fly_mission_flies_to_mission_complete_and_records_the_held_mission(tmp_path):
    from uavspline.mavlink.logs import read_tlog
    from uavspline.flight.sitl import fly_mission

    binary = require_sitl()
    m = short_mission()
    flight = fly_mission(m, tmp_path / "f.tlog", binary=binary, speedup=SPEEDUP, time_limit_s=600)
    assert flight.record.end == "mission complete", flight.record.statustexts
    assert flight.home.source == "home item"
    log = read_tlog(flight.tlog_path)
    # the last download before the flight is the held mission, the same as the harness's
    held = [t.mission for t in log.downloads if t.mission is not None][-1]
    assert [it.command for it in held.items] == [it.command for it in m.items]
    assert held.items[1:] == flight.held.items[1:]
    # flight time from the vehicle's clock: ~1.6 km at 22 m/s plus the climb-out
    assert 50 < flight.record.flight_time_s < 300
    t = log.track.t_s
    assert len(t) > 5 * flight.record.flight_time_s  # 10 Hz asked; some before the fix lack lat/lon


@pytest.mark.sitl
def test_fly_mission_stops_at_the_flight_time_limit(tmp_path):
    from uavspline.flight.sitl import fly_mission

    binary = require_sitl()
    seen = []
    flight = fly_mission(short_mission(), tmp_path / "f.tlog", binary=binary, speedup=SPEEDUP,
                         time_limit_s=20, progress=lambda done, total: seen.append((done, total)))
    assert flight.record.end == "time limit"
    assert 20 <= flight.record.flight_time_s < 21
    # the progress callback follows the flight time in AUTO, against the limit
    done = [d for d, _ in seen]
    assert done[0] == 0.0 and done == sorted(done) and done[-1] == flight.record.flight_time_s
    assert {t for _, t in seen} == {20}
