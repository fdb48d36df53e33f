"""Windowed downloads (TransferConfig.download_window): several MISSION_REQUEST_INT in flight.

Against the MAVSDK vehicle (uavspline.mavlink.sim) over 127.0.0.1, through the relay, whose hook sees every
packet in the order it passes: the requests in flight at any moment are the requests that went up
minus the items that came back. One request at a time never has more than one in flight; the
window has several. Loss, duplicates and reordering must still end with the vehicle's mission,
item for item. The PX4 rule (only the next seq, else MAV_MISSION_ERROR) and ArduPilot's stateless
answers come from the scripted peer (no PX4 or ArduPilot here to produce them)."""
from __future__ import annotations

import threading
import time
from dataclasses import replace

import pytest

from uavspline.mavlink.link import connect
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.relay import Faults, Relay
from uavspline.mavlink.sim import SimVehicle
from uavspline.mavlink.transfer import (
    DOWNLOAD_WINDOW_MODES,
    TransferConfig,
    compare_missions,
    download_mission,
    download_window,
    upload_mission,
    verify_mission,
)

from _scripted_peer import ScriptedVehicle

MSG_REQUEST_INT, MSG_ITEM_INT, MSG_REQUEST_LIST = 51, 73, 43
CFG = TransferConfig(reply_timeout_s=0.5, retries=8)


def mission(n: int, lat0: float = -35.30) -> Mission:
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.3632620, lon_deg=149.1652370, alt_m=584.0)]
    items += [MissionItem(seq=i, command=16, frame=3, lat_deg=lat0 + i * 1.234567e-5,
                          lon_deg=149.16 + i * 1e-5, alt_m=80.0 + i % 40) for i in range(1, n)]
    return Mission.from_items(items)


def seq_of(msgid: int, data: bytes) -> int | None:
    if msgid == MSG_ITEM_INT:  # after params 1-4, x, y, z in the payload
        return int.from_bytes(data[10 + 28:10 + 30], "little")
    if msgid == MSG_REQUEST_INT:  # first in the payload
        return int.from_bytes(data[10:12], "little")
    return None


class Tap:
    """Relay hook: every mission packet as (direction, msgid, seq), in passing order; optionally
    drops the first packet ``drop`` picks, or calls ``also`` on each one."""

    def __init__(self, drop=None, also=None):
        self.seen: list[tuple[str, int, int | None]] = []
        self.times: list[float] = []
        self.drop, self.also, self.dropped = drop, also, []
        self.lock = threading.Lock()

    def __call__(self, direction, msgid, relay, data=b""):
        seq = seq_of(msgid, data)
        with self.lock:
            self.seen.append((direction, msgid, seq))
            self.times.append(time.monotonic())
        if self.also is not None:
            self.also(direction, msgid, seq, relay, data)
        if self.drop is not None and not self.dropped and self.drop(direction, msgid, seq):
            self.dropped.append((direction, msgid, seq))
            return True
        return False

    def when(self, direction, msgid, seq):
        return [t for (d, m, s), t in zip(self.seen, self.times) if (d, m, s) == (direction, msgid, seq)]

    def count(self, direction, msgid, seq=None):
        return sum(1 for d, m, s in self.seen if d == direction and m == msgid and (seq is None or s == seq))

    def most_in_flight(self) -> int:
        """Largest number of item requests past the relay whose item had not come back yet."""
        flight = most = 0
        for d, m, _ in self.seen:
            if d == "up" and m == MSG_REQUEST_INT:
                flight += 1
            elif d == "down" and m == MSG_ITEM_INT:
                flight = max(0, flight - 1)
            most = max(most, flight)
        return most


def linger() -> None:
    """Let the relay deliver the final ACK (a MAVSDK server without it stays busy for 2.5 s)."""
    time.sleep(0.2)


@pytest.fixture(scope="module")
def big():
    m = mission(1000)
    with SimVehicle(mission=m) as sim:
        yield sim, m


# --- which vehicles get a window ---------------------------------------------------------

def test_window_only_where_the_server_source_allows_it():
    cfg = TransferConfig(download_window=8)
    assert download_window(cfg, "generic") == 8  # MAVSDK's server: go-back-N
    assert download_window(cfg, "ardupilot") == 8  # stateless answers: selective
    assert download_window(cfg, "px4") == 1  # an unexpected seq aborts the download
    assert download_window(replace(cfg, download_window=1), "generic") == 1
    assert DOWNLOAD_WINDOW_MODES == {"ardupilot": "selective", "generic": "go-back"}


def test_the_sim_announces_a_generic_autopilot_so_it_gets_the_go_back_window(big):
    sim, _ = big
    with connect(sim.client_url) as link:
        assert link.state.autopilot == 0 and link.flavour == "generic"


# --- loss-free ------------------------------------------------------------------------------

def test_windowed_download_of_1000_items_equals_the_mission_with_several_requests_in_flight(big):
    sim, m = big
    tap = Tap()
    # re-request times >= 0.5 s: a loaded machine's pause of the relay thread is no loss here
    clean = replace(CFG, item_timeout_s=1.0, min_retry_timeout_s=0.5)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = verify_mission(link, m, clean)  # download + compare; raises on any difference
        linger()
    assert compare_missions(m, res.mission) == [] and len(res.mission) == 1000
    assert 2 <= tap.most_in_flight() <= CFG.download_window  # one at a time would be 1
    assert res.window > 1
    # no request or item more than one at a time would send on a clean link
    assert tap.count("up", MSG_REQUEST_INT) == 1000 and res.re_requests == 0
    assert tap.count("down", MSG_ITEM_INT) == 1000
    assert [s for d, msg, s in tap.seen if d == "up" and msg == MSG_REQUEST_INT] == list(range(1000))


def test_window_1_asks_for_one_item_at_a_time(big):
    sim, m = big
    tap = Tap()
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = download_mission(link, replace(CFG, download_window=1))
        linger()
    assert compare_missions(m, res.mission) == []
    assert tap.most_in_flight() == 1 and res.window == 1
    assert tap.count("up", MSG_REQUEST_INT) == 1000


def test_a_px4_link_asks_for_one_item_at_a_time(big):
    sim, m = big
    tap = Tap()
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        link.flavour = "px4"  # the same server, handled as PX4 would have to be
        res = download_mission(link, CFG, has_home=False)
        linger()
    assert compare_missions(m, res.mission) == []
    assert tap.most_in_flight() == 1 and res.window == 1


# --- loss ------------------------------------------------------------------------------------

def test_a_lost_item_is_asked_for_again_as_soon_as_a_later_one_arrives():
    m = mission(60)
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_ITEM_INT and seq == 5)
    # 20 ms each way, re-request times >= 0.3 s: a re-request within 0.2 s came from the gap
    cfg = replace(CFG, item_timeout_s=1.0, min_retry_timeout_s=0.3)
    with SimVehicle(mission=m) as sim, \
            Relay(sim.port, Faults(delay_s=0.02), Faults(delay_s=0.02), hook=tap) as relay, \
            connect(relay.client_url) as link:
        res = download_mission(link, cfg)
        linger()
    assert tap.dropped == [("down", MSG_ITEM_INT, 5)]
    assert compare_missions(m, res.mission) == []
    t5 = tap.when("up", MSG_REQUEST_INT, 5)
    assert len(t5) == 2 and t5[1] - t5[0] < 0.2
    # go-back-N (MAVSDK): the seqs after 5 asked again in order, to walk its pointer forward
    assert tap.count("up", MSG_REQUEST_INT, 6) == 2
    assert 1 <= res.re_requests <= 2 * CFG.download_window
    assert tap.count("up", MSG_REQUEST_LIST) == 1  # no restart


def test_a_late_duplicate_request_that_moves_mavsdk_back_is_walked_past_without_a_restart(big):
    """MAVSDK's server answers a request behind its pointer and moves the pointer back there; it
    then ignores every request ahead. A late duplicate of request 5 does exactly that."""
    sim, m = big
    injected = []

    def late_duplicate(direction, msgid, seq, relay, data):
        if direction == "up" and msgid == MSG_REQUEST_INT and seq == 5 and not injected:
            injected.append(seq)
            threading.Timer(0.05, relay._vehicle_sock.sendto, (data, relay.vehicle_addr)).start()

    tap = Tap(also=late_duplicate)
    with Relay(sim.port, Faults(delay_s=0.002), Faults(delay_s=0.002), hook=tap) as relay, \
            connect(relay.client_url) as link:
        res = verify_mission(link, m, CFG)
        linger()
    assert injected == [5]
    assert compare_missions(m, res.mission) == []
    assert tap.count("up", MSG_REQUEST_LIST) == 1  # walked past, no restart
    assert res.re_requests >= 1


@pytest.mark.parametrize("loss,seed", [(0.0, 1), (0.1, 2), (0.2, 3), (0.3, 4)])
def test_lossy_duplicating_reordering_link_still_ends_with_the_mission(loss, seed):
    m = mission(30, lat0=-35.20 - loss)
    f = Faults(drop=loss, duplicate=0.05, reorder=0.05, reorder_delay_s=0.01)
    with SimVehicle(mission=m) as sim:
        tap = Tap()
        with Relay(sim.port, f, f, seed=seed, hook=tap) as relay, connect(relay.client_url) as link:
            # restarts: a duplicated MISSION_REQUEST_LIST can wedge MAVSDK's server (any window)
            res = verify_mission(link, m, replace(CFG, restarts=4))
            linger()
    assert compare_missions(m, res.mission) == [] and len(res.mission) == 30
    if loss:
        assert relay.counts["up"]["dropped"] and relay.counts["down"]["dropped"]
    assert tap.most_in_flight() >= 2


# --- the other servers' rules (scripted peer) ---------------------------------------------------

def stored(v: ScriptedVehicle, m: Mission) -> None:
    with connect(v.client_url, heartbeat_timeout_s=5) as link:
        assert upload_mission(link, m, CFG).acked


def test_a_vehicle_that_aborts_on_an_unexpected_seq_is_served_again_one_at_a_time():
    """A generic vehicle following PX4's rule: a lost request makes the next one unexpected, it
    answers MAV_MISSION_ERROR; the download starts over with one request at a time."""
    m = mission(30)
    with ScriptedVehicle({"download_strict": True, "request": "MISSION_REQUEST_INT"}) as v:
        stored(v, m)
        tap = Tap(lambda d, msgid, seq: d == "up" and msgid == MSG_REQUEST_INT and seq == 3)
        with Relay(v.port, hook=tap) as relay, connect(relay.client_url) as link:
            link.flavour = "generic"
            res = download_mission(link, CFG, has_home=False)
            linger()  # the peer records our final ACK
    assert compare_missions(m, res.mission) == []
    assert v.acks_received[-1] == 0  # the second download ended accepted
    assert v.request_lists == 2 and res.window == 1


def test_ardupilot_stateless_answers_let_a_lost_item_be_asked_for_alone():
    m = mission(30)
    with ScriptedVehicle({"request": "MISSION_REQUEST_INT"}) as v:
        stored(v, m)
        tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_ITEM_INT and seq == 5)
        with Relay(v.port, hook=tap) as relay, connect(relay.client_url) as link:
            assert link.flavour == "ardupilot"
            res = download_mission(link, CFG)
            linger()
    assert compare_missions(m, res.mission, "ardupilot") == []
    assert tap.most_in_flight() >= 2
    assert tap.count("up", MSG_REQUEST_INT, 5) == 2
    assert tap.count("up", MSG_REQUEST_INT) == 31  # only the lost one again (selective)


# --- the raw item path ------------------------------------------------------------------------

def test_items_read_from_raw_frames_are_the_items_pymavlink_messages_give():
    """The windowed download reads MISSION_ITEM_INT from the frame's bytes (no message object);
    the items must be the ones item_from_msg makes of the decoded message, field for field."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    from uavspline.mavlink.transfer import _item_maker, item_from_msg
    from uavspline.mavlink.wire import FrameReader

    class Sink:
        def __init__(self):
            self.frames = []

        def write(self, b):
            self.frames.append(bytes(b))

    sink = Sink()
    tx = mavutil.mavlink.MAVLink(sink, srcSystem=1, srcComponent=1)
    rx = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    reader = FrameReader.for_mav(rx)
    unpack, names = reader.unpacker("MISSION_ITEM_INT")
    make = _item_maker(names)
    cases = [(5, 3, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, -353632620, 1491652370, 584.0),
             (0, 0, 16, 1, 1, 1.5, -2.25, 3e-8, float("nan"), 0, 0, -0.0),
             (65535, 1, 22, 0, 0, 1e30, -1e-30, 7.0, 0.0, 12345, -67890, 1e4),  # local frame: 1e4
             (7, 10, 178, 0, 1, 0.0, 25.0, -1.0, 0.0, 2**31 - 1, -2**31, 0.0)]
    for seq, frame, cmd, cur, ac, p1, p2, p3, p4, x, y, z in cases:
        tx.mission_item_int_send(255, 190, seq, frame, cmd, cur, ac, p1, p2, p3, p4, x, y, z, 0)
        data = sink.frames[-1]
        want = item_from_msg(reader.decode(data))
        got = make(unpack(data))
        assert type(got) is type(want)
        for f in ("seq", "command", "frame", "current", "param1", "param2", "param3", "param4",
                  "lat_deg", "lon_deg", "alt_m", "autocontinue"):
            a, b = getattr(got, f), getattr(want, f)
            assert (a == b or (a != a and b != b)) and type(a) is type(b), f
