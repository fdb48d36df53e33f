"""Verification against what real ArduPilot stores: the 529-item upload of the recorded ArduPlane
SITL exchange (``sitl_logs/protocol-exchanges.tlog``) and its read-back."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from uavspline.mission.model import Mission
from uavspline.mavlink.transfer import compare_missions, item_from_msg

TLOG = Path(__file__).resolve().parents[1] / "sitl_logs" / "protocol-exchanges.tlog"


@pytest.fixture(scope="module")
def exchange2():
    if not TLOG.exists():
        pytest.skip("sitl_logs absent")
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(TLOG))
    phase, sent, held = 0, {}, {}
    while True:
        m = conn.recv_match()
        if m is None:
            break
        t = m.get_type()
        if t == "STATUSTEXT" and m.get_srcSystem() == 255 and m.text.startswith("GCS:"):
            phase = int(m.text.split()[1])
        elif phase == 2 and t == "MISSION_ITEM_INT":
            (sent if m.get_srcSystem() == 255 else held)[m.seq] = item_from_msg(m)
    assert len(sent) == len(held) == 529
    return (Mission(tuple(sent[i] for i in range(529))), Mission(tuple(held[i] for i in range(529))))


def test_real_ardupilot_read_back_verifies_with_the_ardupilot_rules(exchange2):
    sent, held = exchange2
    assert compare_missions(sent, held, flavour="ardupilot") == []


def test_the_same_read_back_differs_field_by_field_without_them(exchange2):
    sent, held = exchange2
    diffs = compare_missions(sent, held, flavour="generic")
    # home rewritten, DO_* frames set to 0, LOITER_TIME param3 / LAND param4 rewritten
    assert any(d.startswith("item 0: x") for d in diffs)
    assert any("frame" in d for d in diffs)
    assert any("param3" in d for d in diffs) and any("param4" in d for d in diffs)


def test_a_real_change_is_still_caught_with_the_ardupilot_rules(exchange2):
    from dataclasses import replace

    sent, held = exchange2
    items = list(held.items)
    items[300] = replace(items[300], alt_m=items[300].alt_m + 0.5)
    diffs = compare_missions(sent, Mission(tuple(items)), flavour="ardupilot")
    assert diffs and diffs[0].startswith("item 300: z")


def test_ardupilot_keeps_no_frame_for_items_without_a_location():
    # ArduPlane SITL reads a RETURN_TO_LAUNCH sent in frame 3 back in frame 0 (it stores no
    # Location for it); a position item's frame is its Location's and is still compared
    from uavspline.mission.model import MissionItem

    home = MissionItem(seq=0, command=16, frame=0, lat_deg=-35.36, lon_deg=149.16, alt_m=584.0)
    wp = MissionItem(seq=1, command=16, frame=3, lat_deg=-35.35, lon_deg=149.16, alt_m=80.0)
    rtl = MissionItem(seq=2, command=20, frame=3)
    sent = Mission((home, wp, rtl))
    held = Mission((home, wp, MissionItem(seq=2, command=20, frame=0)))
    assert compare_missions(sent, held, flavour="ardupilot") == []
    assert compare_missions(sent, held, flavour="generic") == ["item 2: frame sent 3, vehicle has 0"]
    moved = Mission((home, MissionItem(seq=1, command=16, frame=0, lat_deg=-35.35, lon_deg=149.16,
                                       alt_m=80.0), rtl))
    assert compare_missions(sent, moved, flavour="ardupilot") == ["item 1: frame sent 3, vehicle has 0"]
