"""Opening links: clear errors for no heartbeat, a port in use, a missing serial device."""
from __future__ import annotations

import socket
import time

import pytest

from uavspline.errors import LinkError
from uavspline.link import VehicleState, connect, flavour_of
from uavspline.sim import free_udp_port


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
