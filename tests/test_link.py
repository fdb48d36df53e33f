"""Opening links: clear errors for no heartbeat, a port in use, a missing serial device."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink import mavutil

from uavspline.errors import LinkError
from uavspline.mavlink.link import VehicleState, connect, flavour_of, open_connection
from uavspline.mavlink.sim import free_udp_port


def test_no_heartbeat_is_a_link_error_within_the_timeout():
    port = free_udp_port()
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="no heartbeat"):
        connect(f"udpout:127.0.0.1:{port}", heartbeat_timeout_s=0.6)
    assert time.monotonic() - t0 < 5


def test_port_in_use_is_a_link_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LinkError, match="in use"):
            connect(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=0.5)


def test_missing_serial_device_is_a_link_error(tmp_path):
    with pytest.raises(LinkError, match="does not exist"):
        connect(str(tmp_path / "ttyUSB9"), heartbeat_timeout_s=0.5)


def test_flavours_and_auto_detection():
    assert flavour_of(3) == "ardupilot" and flavour_of(12) == "px4" and flavour_of(0) == "generic"
    armed_auto = VehicleState(autopilot=3, vehicle_type=1, base_mode=128 | 1, custom_mode=10, system_status=4)
    assert armed_auto.flying_in_auto("ardupilot")
    assert not VehicleState(3, 1, 1, 10, 4).flying_in_auto("ardupilot")     # disarmed
    assert not VehicleState(3, 1, 129, 11, 4).flying_in_auto("ardupilot")   # RTL
    px4_mission = (4 << 24) | (4 << 16)
    assert VehicleState(12, 1, 129, px4_mission, 4).flying_in_auto("px4")
    assert not VehicleState(12, 1, 129, (3 << 24) | (4 << 16), 4).flying_in_auto("px4")  # AUTO.LOITER


def _reuseaddr_udp_listener(host: str = "127.0.0.1") -> socket.socket:
    """A UDP listener as pymavlink, MAVProxy and most ground stations open one: SO_REUSEADDR."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind((host, 0))
    return s


@pytest.mark.parametrize("holder_host", ["127.0.0.1", "0.0.0.0"])
def test_udp_port_held_by_a_reuseaddr_listener_fails_fast_and_steals_nothing(holder_host):
    # On Linux two SO_REUSEADDR sockets share a UDP port silently; pymavlink sets the option,
    # so without care the second listener binds, never hears the vehicle and times out.
    with _reuseaddr_udp_listener(holder_host) as holder:
        port = holder.getsockname()[1]
        t0 = time.monotonic()
        with pytest.raises(LinkError, match=rf"port {port} is already in use") as err:
            connect(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=5.0)
        assert time.monotonic() - t0 < 1.0  # not the heartbeat timeout
        assert "\n" not in str(err.value)
        # the datagrams still reach the process that holds the port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for i in range(5):
                tx.sendto(b"hello %d" % i, ("127.0.0.1", port))
        holder.settimeout(1.0)
        got = [holder.recv(64) for _ in range(5)]
        assert got == [b"hello %d" % i for i in range(5)]


def test_udp_port_held_by_a_pymavlink_ground_station_is_a_link_error():
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=200)
    try:
        with pytest.raises(LinkError, match=rf"port {port} is already in use"):
            connect(f"udp:127.0.0.1:{port}", heartbeat_timeout_s=5.0)
    finally:
        gcs.close()


def test_our_listener_is_exclusive_and_still_answers_its_peer():
    port = free_udp_port()
    conn = open_connection(f"udpin:127.0.0.1:{port}")
    try:
        assert conn.port.getsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR) == 0
        # a listener started after us cannot share the port either
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as late:
            late.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            with pytest.raises(OSError):
                late.bind(("127.0.0.1", port))
        # and the link works as a udpin server: hears a peer, answers it at its address
        peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=7)
        try:
            peer.mav.heartbeat_send(1, 3, 0, 0, 0)
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
            assert msg is not None and msg.get_srcSystem() == 7
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            back = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
            assert back is not None and back.get_srcSystem() == 255
        finally:
            peer.close()
    finally:
        conn.close()
    # closed: the port is free again at once (UDP has no TIME_WAIT)
    open_connection(f"udpin:127.0.0.1:{port}").close()


def _cli(*argv: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uavspline", *argv], capture_output=True,
                          text=True, timeout=timeout,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_cli_download_on_a_port_in_use_prints_one_line_and_the_link_exit_code(tmp_path):
    out = tmp_path / "m.waypoints"
    with _reuseaddr_udp_listener() as holder:
        port = holder.getsockname()[1]
        t0 = time.monotonic()
        r = _cli("download", "--connect", f"udpin:127.0.0.1:{port}", "--heartbeat-timeout", "8",
                 "-o", str(out))
        elapsed = time.monotonic() - t0
    assert r.returncode == LinkError.exit_code, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavspline: error:"), r.stderr
    assert f"port {port} is already in use" in lines[0]
    assert elapsed < 8.0  # failed before the heartbeat timeout (start-up of python included)
    assert not out.exists()


def test_tcpin_port_in_use_is_a_link_error_naming_the_port():
    with socket.socket() as holder:
        holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        t0 = time.monotonic()
        for host in ("127.0.0.1", "0.0.0.0"):
            with pytest.raises(LinkError, match=rf"port {port} is already in use"):
                connect(f"tcpin:{host}:{port}", heartbeat_timeout_s=5.0)
        assert time.monotonic() - t0 < 1.0


def test_tcp_connection_refused_is_one_attempt_and_silent(capfd):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: connecting is refused
        t0 = time.monotonic()
        with pytest.raises(LinkError, match=rf"connection refused.*port {port}"):
            connect(f"tcp:127.0.0.1:{port}", heartbeat_timeout_s=5.0)
        assert time.monotonic() - t0 < 1.0  # pymavlink's retries sleep a second each
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # ... and print "... sleeping" on stdout


def test_cli_missing_serial_device_is_one_line(tmp_path):
    dev = tmp_path / "ttyUSB7"
    r = _cli("download", "--connect", str(dev), "-o", str(tmp_path / "m.waypoints"))
    assert r.returncode == LinkError.exit_code
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not exist" in lines[0] and str(dev) in lines[0], r.stderr


def test_a_regular_file_is_not_a_serial_device(tmp_path):
    # pymavlink would open it as a telemetry log and wait in it for a heartbeat forever
    f = tmp_path / "mission.waypoints"
    f.write_text("QGC WPL 110\n")
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="not a serial device"):
        connect(str(f), heartbeat_timeout_s=5.0)
    assert time.monotonic() - t0 < 1.0


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_serial_link_over_a_pseudo_terminal_finds_the_vehicle():
    # a pty is a real tty: pyserial opens it as it opens /dev/ttyUSB0
    pytest.importorskip("serial")
    master, slave = os.openpty()
    path = os.ttyname(slave)
    stop = threading.Event()

    class _Out:
        def write(self, buf):
            os.write(master, buf)

    def vehicle():
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        mav = mavlink2.MAVLink(_Out(), srcSystem=42, srcComponent=1)
        while not stop.is_set():
            mav.heartbeat_send(1, 3, 0, 0, 0)  # fixed wing, ArduPilot
            try:  # drain what the ground station writes, so the pty never fills
                os.set_blocking(master, False)
                os.read(master, 4096)
            except (BlockingIOError, OSError):
                pass
            stop.wait(0.1)

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()
    try:
        with connect(path, baud=57600, heartbeat_timeout_s=5.0) as link:
            assert (link.target_system, link.target_component) == (42, 1)
            assert link.flavour == "ardupilot"
    finally:
        stop.set()
        t.join(2)
        os.close(master)
        os.close(slave)
