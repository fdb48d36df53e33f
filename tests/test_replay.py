"""The transfer client against real ArduPilot answers replayed from protocol-exchanges.tlog."""
from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path

import pytest

from uavspline.errors import TransferError
from uavspline.mavlink.logs import read_tlog
from uavspline.mission.model import Mission
from uavspline.mavlink.replay import ReplayLink, mission_before, read_exchanges
from uavspline.mavlink.safeupload import safe_upload
from uavspline.mavlink.transfer import TransferConfig, download_mission, upload_mission

REC = Path(__file__).resolve().parent.parent / "sitl_logs" / "protocol-exchanges.tlog"
CFG = TransferConfig.fast()
FAST = 0.05  # recorded delays x 0.05


@functools.lru_cache(maxsize=None)
def exchanges():
    return {e.number: e for e in read_exchanges(REC)}


@functools.lru_cache(maxsize=None)
def log():
    return read_tlog(REC)


def recorded_upload(pred):
    return next(t for t in log().uploads if pred(t))


def test_exchanges_found():
    ex = exchanges()
    assert [ex[k].label.split()[1] for k in range(1, 8)] == list("1234567")
    assert ex[2].steps[0].key == ("MISSION_COUNT", 529)


def test_replaying_the_ground_side_reproduces_the_vehicle_exactly():
    # the oracle: the recorded ground messages, sent through the peer, get exactly the recorded
    # vehicle answers and nothing is flagged
    ex = exchanges()[6]
    link = ReplayLink(ex, time_scale=0.0)
    for st in ex.steps:
        link.mav.send(st.ground)
    got = []
    while (m := link.recv_match(blocking=False)) is not None:
        got.append((m.get_type(), getattr(m, "seq", getattr(m, "type", None))))
    want = [(a.get_type(), getattr(a, "seq", getattr(a, "type", None)))
            for st in ex.steps for _, a in st.answers]
    assert got == want and link.flags == [] and link.unconsumed() == []


def test_empty_mission_download():
    link = ReplayLink(exchanges()[1], time_scale=FAST)
    res = download_mission(link, CFG)
    assert len(res.mission) == 0 and link.flags == []


def test_529_item_upload_answers_mission_request_with_item_int_and_download():
    mission = recorded_upload(lambda t: t.count == 529).mission
    link = ReplayLink(exchanges()[2], time_scale=FAST)
    up = upload_mission(link, mission, CFG)
    assert up.acked and up.count == 529
    asked = {m.get_type() for m in link.delivered if m.get_type().startswith("MISSION_REQUEST")}
    answered = {m.get_type() for m in link.sent if m.get_type().startswith("MISSION_ITEM")}
    assert asked == {"MISSION_REQUEST"}      # ArduPilot asks with the deprecated message
    assert answered == {"MISSION_ITEM_INT"}  # the client answers with the INT form
    # The recording is of one request at a time, each answered after its own recorded delay:
    # several requests in flight would get their answers out of order (no real link reorders)
    down = download_mission(link, replace(CFG, download_window=1)).mission
    assert len(down) == 529
    assert [(i.command, i.lat_deg, i.lon_deg) for i in down.items[1:]] == \
        [(i.command, i.lat_deg, i.lon_deg) for i in mission.items[1:]]
    assert link.flags == []


def test_download_with_int_requests_is_flagged_not_invented():
    # exchange 3 recorded MISSION_REQUEST (float items); the client asks with MISSION_REQUEST_INT
    link = ReplayLink(exchanges()[3], time_scale=FAST)
    with pytest.raises(TransferError, match="item 0 of 529 not received"):
        download_mission(link, CFG)
    assert ("unanswered", "MISSION_REQUEST_INT 0") in link.flags


def test_no_space_is_a_clear_error():
    home = log().uploads[0].mission.items[0]
    big = Mission.from_items([home] * 60000)
    link = ReplayLink(exchanges()[4], time_scale=FAST)
    with pytest.raises(TransferError) as ei:
        upload_mission(link, big, CFG)
    assert ei.value.code == 4 and "more items than the vehicle can store" in str(ei.value)
    assert link.flags == []


def test_do_jump_to_zero_rejected():
    mission = recorded_upload(lambda t: t.result == 1).mission
    assert mission.items[-1].command == 177 and mission.items[-1].param1 == 0
    link = ReplayLink(exchanges()[5], time_scale=FAST)
    with pytest.raises(TransferError) as ei:
        upload_mission(link, mission, CFG)
    assert ei.value.code == 1 and ei.value.seq == 4
    assert link.flags == []


def test_invalid_sequence_tolerated():
    mission = recorded_upload(lambda t: 13 in t.interim_acks).mission
    # ordered replay: the vehicle's side exactly as recorded, INVALID_SEQUENCE included
    link = ReplayLink(exchanges()[6], time_scale=FAST, mode="ordered")
    # no RTT-based resends here: the recorded 1 s re-request, scaled by FAST, is 50 ms, the
    # resend time's floor, so a resend would race it and add sends the recording does not have
    up = upload_mission(link, mission, replace(CFG, item_resends=0))
    acks = [int(m.type) for m in link.delivered if m.get_type() == "MISSION_ACK"]
    assert acks == [13, 0] and up.acked
    # the one place the client differs from the recorded ground side is flagged
    assert [f for f in link.flags if f[0] == "seq differs"] == [
        ("seq differs", "MISSION_ITEM_INT 1 where the recording has 2")]


def _silent_case():
    rec = recorded_upload(lambda t: t.result == 15)
    assert rec.missing_seqs == (3, 4, 5)
    sent = list(rec.received)
    extra = [replace(sent[-1], lat_deg=sent[-1].lat_deg + 0.001 * k) for k in (1, 2, 3)]
    return Mission.from_items(sent + extra), mission_before(REC, exchanges()[7])


def test_silent_upload_leaves_a_mixed_mission():
    new, old = _silent_case()
    link = ReplayLink(exchanges()[7], time_scale=FAST)
    with pytest.raises(TransferError) as ei:
        upload_mission(link, new, CFG)
    assert ei.value.code == 15
    # the vehicle never heard items 3-5: recorded re-requests, then OPERATION_CANCELLED
    assert ("unanswered", "MISSION_ITEM_INT 3") in link.flags
    held = download_mission(link, CFG).mission
    same_new = [held.items[i] == new.items[i] for i in range(1, 6)]
    same_old = [held.items[i] == old.items[i] for i in range(1, 6)]
    # items 1-2 are the new upload's, 3-5 the old mission's: the mixed mission
    assert same_new == [True, True, False, False, False]
    assert same_old[2:] == [True, True, True]


def test_safe_upload_restores_the_backup_after_the_silent_upload():
    new, old = _silent_case()
    link = ReplayLink(exchanges()[7], time_scale=FAST, fallback=True, holds=old)
    out = safe_upload(link, new, None, CFG)
    assert out.status == "restored" and "OPERATION_CANCELLED" in out.error
    assert out.backup == old
    # the recording has no restore: that part is answered by the fallback and flagged as such
    kinds = {k for k, _ in link.flags}
    assert "fallback" in kinds
    assert ("fallback", "MISSION_COUNT 6") in link.flags
    # and what the vehicle holds now is the original, item for item
    held = download_mission(link, CFG).mission
    assert [(i.command, i.lat_deg, i.lon_deg, i.alt_m) for i in held.items[1:]] == \
        [(i.command, i.lat_deg, i.lon_deg, i.alt_m) for i in old.items[1:]]
