"""Protocol fault cases (docs/mission-protocol.md) against a tiny scripted pymavlink vehicle:
only the cases no real implementation produces on demand."""
from __future__ import annotations

import time

import pytest

from uavspline.errors import TransferError
from uavspline.mavlink.link import connect
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.transfer import TransferConfig, download_mission, upload_mission

from _scripted_peer import ScriptedVehicle

CFG = TransferConfig(reply_timeout_s=0.25, retries=3, final_ack_timeout_s=2.0, max_repeats=5)


def mission(n: int = 6) -> Mission:
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.3632620, lon_deg=149.1652370, alt_m=584.0)]
    items += [MissionItem(seq=i, command=16, frame=3, lat_deg=-35.36 + i * 1e-4, lon_deg=149.16,
                          alt_m=80.0) for i in range(1, n)]
    return Mission.from_items(items)


def run_upload(script, n=6, cfg=CFG):
    with ScriptedVehicle(script) as v, connect(v.client_url, heartbeat_timeout_s=5) as link:
        assert link.flavour == "ardupilot"
        try:
            return v, upload_mission(link, mission(n), cfg), None
        except TransferError as exc:
            time.sleep(0.1)  # let the peer record our cancel ACK
            return v, None, exc


def test_mission_request_instead_of_int_is_answered_with_item_int():
    v, res, err = run_upload({"request": "MISSION_REQUEST"})
    assert err is None and res.acked
    assert v.items_received == list(range(6))
    assert [it["x"] for it in v.items] == [round(it.lat_deg * 1e7) for it in mission(6).items]


@pytest.mark.parametrize("code", [1, 2, 3, 4, 5, 10, 12, 15])
def test_error_ack_mid_upload_aborts_with_code_and_seq(code):
    v, res, err = run_upload({"error_at": (3, code)})
    assert res is None and err.code == code and err.seq == 3
    assert "MAV_MISSION_" in str(err) and "seq 3" in str(err)


@pytest.mark.parametrize("code", [4, 14])
def test_no_space_or_denied_on_count_aborts_without_retry(code):
    v, res, err = run_upload({"count_ack": code})
    assert err.code == code and err.seq is None
    assert v.counts_received == 1
    assert "on MISSION_COUNT" in str(err)


def test_mid_upload_invalid_sequence_and_stale_denied_are_tolerated():
    v, res, err = run_upload({"ack_13_at": 2, "denied_at": 4})
    assert err is None and res.acked


def test_accepted_before_all_items_is_a_protocol_error():
    v, res, err = run_upload({"accept_early_at": 2})
    assert err is not None and "protocol error" in str(err) and err.seq == 3


def test_request_beyond_count_aborts():
    v, res, err = run_upload({"request_beyond": True})
    assert err is not None and err.seq == 6 and "requested seq 6" in str(err)
    assert 15 in v.acks_received  # we told the vehicle we cancelled


def test_requests_that_jump_ahead_are_served_without_moving_our_pointer():
    v, res, err = run_upload({"order": [0, 3, 1, 2, 5, 4], "request": "MISSION_REQUEST_INT"})
    assert err is None and res.acked
    assert v.items_received == [0, 3, 1, 2, 5, 4]


def test_the_same_seq_requested_forever_fails_after_max_repeats():
    v, res, err = run_upload({"repeat_seq": 1})
    assert err is not None and err.seq == 1 and "times in a row" in str(err)
    assert v.items_received.count(1) == CFG.max_repeats + 1


def test_vehicle_silent_mid_upload_fails():
    t0 = time.monotonic()
    v, res, err = run_upload({"silent_after": 2})
    assert err is not None and err.seq == 2 and "stopped requesting" in str(err)
    assert time.monotonic() - t0 < 10


def test_late_final_ack_is_waited_for_without_resending_the_last_item():
    v, res, err = run_upload({"final_ack_delay": 1.0})
    assert err is None and res.acked
    assert v.items_received == list(range(6))  # nothing resent while waiting


def test_lost_final_ack_is_reported_as_unacked_not_as_success():
    v, res, err = run_upload({"no_final_ack": True})
    assert err is None and res.acked is False and res.count == 6


def test_stray_messages_from_other_systems_and_mission_types_are_ignored():
    v, res, err = run_upload({"stray": True})
    assert err is None and res.acked
    assert v.items_received == list(range(6))


def test_download_error_ack_aborts():
    with ScriptedVehicle({"download_ack": 1}) as v, connect(v.client_url) as link:
        with pytest.raises(TransferError) as exc:
            download_mission(link, CFG)
    assert exc.value.code == 1


def test_download_of_count_zero_acks_and_returns_empty():
    with ScriptedVehicle() as v, connect(v.client_url) as link:
        res = download_mission(link, CFG)
        time.sleep(0.1)
    assert len(res.mission) == 0 and v.acks_received == [0]


def test_no_reply_to_count_leaves_the_vehicle_unchanged_and_fails_after_retries():
    # count_ack of an unknown code would answer; instead: a vehicle that ignores MISSION_COUNT
    with ScriptedVehicle({"count_ack": None}) as v:
        v.script.pop("count_ack")
        v.script["silent_after"] = -1
        v._request = lambda seq: None  # it hears COUNT but never requests anything
        with connect(v.client_url) as link:
            with pytest.raises(TransferError) as exc:
                upload_mission(link, mission(), CFG)
    assert "no reply to MISSION_COUNT" in str(exc.value) and "unchanged" in str(exc.value)
    assert v.counts_received == CFG.retries + 1
