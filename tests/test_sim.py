"""The simulated vehicle's own bookkeeping (uavspline.mavlink.sim), against real uploads over 127.0.0.1."""
from __future__ import annotations

import time

from uavspline.mavlink.link import connect
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.sim import SimVehicle
from uavspline.mavlink.transfer import TransferConfig, upload_mission


def _mission(n: int) -> Mission:
    return Mission.from_items([MissionItem(seq=i, command=16, frame=3, lat_deg=-35.3 + 1e-5 * i,
                                           lon_deg=149.1, alt_m=80.0) for i in range(n)])


def test_sim_counts_each_uploaded_mission_and_its_items():
    """The preload and every upload are counted with their item count (read from MAVSDK's
    C struct, without converting the mission into Python objects)."""
    with SimVehicle(mission=_mission(3)) as sim:
        assert sim.stats().missions_received == 1 and sim.stats().last_count == 3
        with connect(sim.client_url) as link:
            for k, n in enumerate((7, 250), start=2):
                assert upload_mission(link, _mission(n), TransferConfig.fast()).acked
                deadline = time.monotonic() + 2.0
                while sim.stats().missions_received < k and time.monotonic() < deadline:
                    time.sleep(0.01)  # MAVSDK calls back on its own thread, after the ACK
                assert sim.stats().missions_received == k and sim.stats().last_count == n
