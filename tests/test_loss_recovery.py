"""Loss recovery from measured round trips (TransferConfig.adaptive): the download re-requests a
lost item after an RTT-based time, the upload re-sends the item just sent when the vehicle's next
request is late. Against the MAVSDK vehicle through the relay on 127.0.0.1, one packet dropped
on purpose, every outcome checked by downloading what the vehicle holds."""
from __future__ import annotations

import time

import pytest

from uavspline.mavlink.link import connect
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.relay import Faults, Relay
from uavspline.mavlink.sim import SimVehicle
from uavspline.mavlink.transfer import (
    RetryTimer,
    TransferConfig,
    compare_missions,
    download_mission,
    upload_mission,
)

MSG_REQUEST_INT, MSG_ITEM_INT, MSG_ACK = 51, 73, 47
N = 10
# Setup transfers outlast a MAVSDK server session still open from the test before (2.5 s).
PATIENT = TransferConfig(reply_timeout_s=0.5, retries=8)
UP = TransferConfig(reply_timeout_s=0.5, retries=8, final_ack_timeout_s=1.0)


def item_seq(data: bytes) -> int:
    """seq of a MAVLink 2 MISSION_ITEM_INT frame (after params 1-4, x, y, z in the payload)."""
    return int.from_bytes(data[10 + 28:10 + 30], "little")


def request_seq(data: bytes) -> int:
    """seq of a MAVLink 2 MISSION_REQUEST_INT frame (first in the payload)."""
    return int.from_bytes(data[10:12], "little")


def mission(n: int, lat0: float) -> Mission:
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.3632620, lon_deg=149.1652370, alt_m=584.0)]
    items += [MissionItem(seq=i, command=16, frame=3, lat_deg=lat0 + i * 1.234567e-4,
                          lon_deg=149.16 + i * 1e-4, alt_m=80.0 + i) for i in range(1, n)]
    return Mission.from_items(items)


class Tap:
    """A relay hook: records (time, direction, msgid, seq) of every mission packet and drops
    the first one that ``drop(direction, msgid, seq)`` picks."""

    def __init__(self, drop=None):
        self.drop = drop
        self.dropped = []
        self.seen = []

    def __call__(self, direction, msgid, relay, data=b""):
        if msgid == MSG_ITEM_INT:
            seq = item_seq(data)
        elif msgid == MSG_REQUEST_INT:
            seq = request_seq(data)
        else:
            seq = None
        self.seen.append((time.monotonic(), direction, msgid, seq))
        if self.drop is not None and not self.dropped and self.drop(direction, msgid, seq):
            self.dropped.append((direction, msgid, seq))
            return True
        return False

    def count(self, direction, msgid, seq=None):
        return sum(1 for _, d, m, s in self.seen if d == direction and m == msgid and (seq is None or s == seq))


@pytest.fixture(scope="module")
def sim():
    with SimVehicle() as vehicle:
        yield vehicle


def linger() -> None:
    """Let the relay deliver a download's final ACK before it closes: a vehicle that never
    gets it keeps its session open for 2.5 s and ignores the next test's MISSION_COUNT."""
    time.sleep(0.2)


def held(sim) -> Mission:
    with connect(sim.client_url) as d:
        return download_mission(d, PATIENT).mission


# --- the timer itself -----------------------------------------------------------------------

def test_retry_timer_follows_rfc6298():
    t = RetryTimer(initial_s=0.25, floor_s=0.0, ceiling_s=10.0, granularity_s=0.0)
    assert t.timeout() == 0.25  # no sample yet
    t.sample(0.1)  # srtt 0.1, rttvar 0.05
    assert t.timeout() == pytest.approx(0.3)
    t.sample(0.1)  # rttvar 0.75*0.05 = 0.0375
    assert t.timeout() == pytest.approx(0.25)
    t.sample(0.3)  # rttvar 0.028125 + 0.05, srtt 0.0875 + 0.0375
    assert t.srtt == pytest.approx(0.125) and t.rttvar == pytest.approx(0.078125)
    assert t.timeout() == pytest.approx(0.4375)


def test_retry_timer_floor_ceiling_and_backoff():
    t = RetryTimer(initial_s=0.25, floor_s=0.05, ceiling_s=1.0)
    assert t.timeout(2) == 1.0  # 0.25 * 4, capped
    t.sample(0.0001)
    assert t.timeout() == 0.05  # floor
    assert t.timeout(1) == 0.1 and t.timeout(3) == 0.4 and t.timeout(6) == 1.0


# --- download ---------------------------------------------------------------------------------

def test_download_re_requests_a_lost_item_after_the_measured_round_trip_not_the_fixed_timeout(sim):
    m = mission(N, -35.30)
    with connect(sim.client_url) as link:
        assert upload_mission(link, m, PATIENT).acked
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_ITEM_INT and seq == 5)
    # 50 ms each way: a 0.1 s round trip, well under the configured 1 s re-request time.
    # One request at a time (a window sees the gap sooner: tests/test_download_window.py)
    cfg = TransferConfig(reply_timeout_s=1.5, item_timeout_s=1.0, download_window=1)
    with Relay(sim.port, Faults(delay_s=0.05), Faults(delay_s=0.05), hook=tap) as relay, \
            connect(relay.client_url) as link:
        res = download_mission(link, cfg)
        linger()
    assert tap.dropped == [("down", MSG_ITEM_INT, 5)]
    assert compare_missions(m, res.mission) == [] and len(res.mission) == N
    # exactly one request more than items: the lost one, and no spurious re-request
    assert tap.count("up", MSG_REQUEST_INT) == N + 1 and tap.count("up", MSG_REQUEST_INT, 5) == 2
    assert res.re_requests == 1
    # the re-request came after the round trip had passed, long before the fixed 1 s
    t5 = [t for t, d, msgid, seq in tap.seen if d == "up" and msgid == MSG_REQUEST_INT and seq == 5]
    assert 0.1 <= t5[1] - t5[0] < 0.5
    assert 0.1 <= res.retry_timeout_s < 0.5


def test_download_with_adaptive_off_keeps_the_fixed_item_timeout(sim):
    m = mission(N, -35.31)
    with connect(sim.client_url) as link:
        assert upload_mission(link, m, PATIENT).acked
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_ITEM_INT and seq == 5)
    cfg = TransferConfig(reply_timeout_s=1.5, item_timeout_s=0.6, adaptive=False, download_window=1)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = download_mission(link, cfg)
        linger()
    assert compare_missions(m, res.mission) == []
    t5 = [t for t, d, msgid, seq in tap.seen if d == "up" and msgid == MSG_REQUEST_INT and seq == 5]
    assert len(t5) == 2 and t5[1] - t5[0] >= 0.6 and res.retry_timeout_s is None


# --- upload -----------------------------------------------------------------------------------

def test_upload_resends_a_lost_item_before_the_vehicle_re_requests_it(sim):
    m = mission(N, -35.32)
    tap = Tap(lambda d, msgid, seq: d == "up" and msgid == MSG_ITEM_INT and seq == 4)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = upload_mission(link, m, UP)
    assert tap.dropped == [("up", MSG_ITEM_INT, 4)]
    assert res.acked and res.resends >= 1
    assert tap.count("up", MSG_ITEM_INT, 4) == 2
    # MAVSDK's server re-requests after 0.5 s; our resend came first, so it asked only once
    assert tap.count("down", MSG_REQUEST_INT, 4) == 1
    assert compare_missions(m, held(sim)) == []


def test_upload_after_a_lost_request_sends_the_awaited_item_without_the_vehicle_asking_again(sim):
    m = mission(N, -35.33)
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_REQUEST_INT and seq == 4)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = upload_mission(link, m, UP)
    assert tap.dropped == [("down", MSG_REQUEST_INT, 4)]
    assert res.acked
    # item 3 went out twice (the resend: the vehicle had it, a harmless duplicate) and item 4
    # once, unasked as far as we know: it was what the vehicle waited for ...
    assert tap.count("up", MSG_ITEM_INT, 3) == 2 and tap.count("up", MSG_ITEM_INT, 4) == 1
    # ... so it never had to ask for 4 again, and stored every item once, in order
    assert tap.count("down", MSG_REQUEST_INT, 4) == 1
    got = held(sim)
    assert len(got) == N and compare_missions(m, got) == []


def test_upload_without_resend_next_leaves_a_lost_request_to_the_vehicle(sim):
    m = mission(N, -35.36)
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_REQUEST_INT and seq == 4)
    cfg = TransferConfig(reply_timeout_s=0.5, retries=8, final_ack_timeout_s=1.0, item_resend_next=False)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = upload_mission(link, m, cfg)
    assert res.acked
    assert tap.count("up", MSG_ITEM_INT, 3) == 2  # the resend alone: a duplicate the vehicle ignores
    assert tap.count("down", MSG_REQUEST_INT, 4) == 2  # the vehicle asked again itself
    got = held(sim)
    assert len(got) == N and compare_missions(m, got) == []


def test_upload_never_sends_the_last_item_unasked(sim):
    m = mission(N, -35.37)
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_REQUEST_INT and seq == N - 1)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = upload_mission(link, m, UP)
    assert tap.dropped == [("down", MSG_REQUEST_INT, N - 1)]
    assert res.acked
    assert tap.count("up", MSG_ITEM_INT, N - 2) == 2  # resent (the vehicle ignores it) ...
    assert tap.count("up", MSG_ITEM_INT, N - 1) == 1  # ... but the last item only when asked
    assert tap.count("down", MSG_REQUEST_INT, N - 1) == 2
    assert compare_missions(m, held(sim)) == []


def test_upload_never_resends_the_last_item_while_waiting_for_a_lost_final_ack(sim):
    m = mission(N, -35.34)
    tap = Tap(lambda d, msgid, seq: d == "down" and msgid == MSG_ACK)
    cfg = TransferConfig(reply_timeout_s=0.3, item_timeout_s=0.25, final_ack_timeout_s=0.8)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = upload_mission(link, m, cfg)
    assert tap.dropped == [("down", MSG_ACK, None)]
    assert res.acked is False
    assert tap.count("up", MSG_ITEM_INT, N - 1) == 1
    assert compare_missions(m, held(sim)) == []


def test_upload_with_resends_off_leaves_recovery_to_the_vehicle(sim):
    m = mission(N, -35.35)
    tap = Tap(lambda d, msgid, seq: d == "up" and msgid == MSG_ITEM_INT and seq == 4)
    cfg = TransferConfig(reply_timeout_s=1.5, item_resends=0)
    with Relay(sim.port, hook=tap) as relay, connect(relay.client_url) as link:
        res = upload_mission(link, m, cfg)
    assert res.acked and res.resends == 0
    assert tap.count("down", MSG_REQUEST_INT, 4) == 2  # the vehicle's own re-request
    assert compare_missions(m, held(sim)) == []
