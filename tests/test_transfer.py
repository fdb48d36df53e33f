"""The transfer client against a real peer: MAVSDK's MissionRawServer over UDP on 127.0.0.1."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from uavspline import read_mission
from uavspline.mavlink.link import connect
from uavspline.mission.model import Mission, MissionItem
from uavspline.mavlink.params import read_params
from uavspline.mavlink.sim import DEFAULT_PARAMS, SimVehicle
from uavspline.mavlink.transfer import (
    TransferConfig,
    compare_missions,
    download_mission,
    item_to_wire,
    upload_mission,
    verify_mission,
)
from tests.project_data import real_mission, real_missions

REPO = Path(__file__).resolve().parents[1]
MISSION_FILES = sorted(REPO.glob("missions/*.waypoints")) + real_missions()
CFG = TransferConfig.fast()



@pytest.fixture(scope="module")
def sim():
    with SimVehicle(params={**DEFAULT_PARAMS, "LIM_ROLL_CD": 4500.0}) as vehicle:
        yield vehicle


@pytest.fixture(scope="module")
def link(sim):
    with connect(sim.client_url, heartbeat_timeout_s=10) as ln:
        yield ln


def random_mission(n: int, seed: int) -> Mission:
    """Items with awkward values: 7-digit positions, non-representable altitudes, NaN params."""
    rng = np.random.default_rng(seed)
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=-35.3632621, lon_deg=149.1652374, alt_m=584.09)]
    for i in range(1, n):
        cmd = int(rng.choice([16, 16, 16, 178, 19, 22]))
        items.append(MissionItem(
            seq=i, command=cmd, frame=int(rng.choice([3, 6, 10])),
            param1=float(rng.uniform(0, 30)), param2=float(rng.integers(0, 100)),
            param3=float("nan") if cmd == 178 else 0.0, param4=float(rng.uniform(-180, 180)),
            lat_deg=float(rng.uniform(-89.9, 89.9)), lon_deg=float(rng.uniform(-179.9, 179.9)),
            alt_m=float(rng.uniform(-50, 3000)), autocontinue=int(rng.integers(0, 2))))
    return Mission.from_items(items, has_home=True)


def test_sim_reports_an_autopilot(link):
    assert link.target_system == 1 and link.target_component == 1
    assert link.flavour == "generic"
    assert link.state.vehicle_type == 1  # MAV_TYPE_FIXED_WING


@pytest.mark.parametrize("path", MISSION_FILES, ids=lambda p: p.name)
def test_round_trip_of_real_missions(link, path):
    mission = read_mission(path)
    res = upload_mission(link, mission, CFG)
    assert res.acked and res.count == len(mission)
    got = download_mission(link, CFG).mission
    assert len(got) == len(mission)
    assert compare_missions(mission, got) == []
    # the independent check: the raw wire integers and float32 values, field by field
    for a, b in zip(mission.items, got.items):
        wa, wb = item_to_wire(a), item_to_wire(b)
        assert (wa["x"], wa["y"], wa["command"], wa["frame"]) == (wb["x"], wb["y"], wb["command"], wb["frame"])
        assert np.float32(wa["z"]) == np.float32(wb["z"])
    assert got.has_home == mission.has_home


def test_thousand_items_round_trip(link):
    mission = random_mission(1000, seed=1)
    assert upload_mission(link, mission, CFG).acked
    res = verify_mission(link, mission, CFG)
    assert len(res.mission) == 1000
    # lat/lon survive as int 1e7 exactly
    for a, b in zip(mission.items, res.mission.items):
        assert round(a.lat_deg * 1e7) == round(b.lat_deg * 1e7)
        assert math.isnan(b.param3) == math.isnan(a.param3)


def test_empty_mission_clears_and_downloads(link):
    upload_mission(link, random_mission(5, seed=2), CFG)
    res = upload_mission(link, Mission.from_items([]), CFG)
    assert res.acked and res.count == 0
    got = download_mission(link, CFG).mission
    assert len(got) == 0 and got.items == ()


def test_verification_catches_a_different_mission(link):
    sent = random_mission(20, seed=3)
    upload_mission(link, sent, CFG)
    items = list(sent.items)
    items[7] = MissionItem(**{**items[7].__dict__, "lat_deg": items[7].lat_deg + 1e-7})
    with pytest.raises(Exception) as exc:
        verify_mission(link, Mission.from_items(items), CFG)
    assert "item 7: x" in str(exc.value)


def test_verification_reports_exactly_what_compare_missions_reports(link):
    """verify_mission packs the compare's rows while the items arrive; the outcome must be the
    same as comparing the downloaded mission afterwards, difference for difference."""
    from uavspline.mavlink.transfer import VerificationError

    sent = random_mission(40, seed=5)
    upload_mission(link, sent, CFG)
    got = download_mission(link, CFG).mission
    items = list(sent.items)
    items[3] = MissionItem(**{**items[3].__dict__, "alt_m": items[3].alt_m + 0.01})
    items[11] = MissionItem(**{**items[11].__dict__, "frame": {3: 6, 6: 3, 10: 11}[items[11].frame]})  # same ref
    items[20] = MissionItem(**{**items[20].__dict__, "param1": float("nan")})
    items[39] = MissionItem(**{**items[39].__dict__, "command": items[39].command + 1})
    expected = Mission.from_items(items, has_home=True)
    want = compare_missions(expected, got)
    assert [d.split(":")[0] for d in want] == ["item 3", "item 20", "item 39"]
    with pytest.raises(VerificationError) as exc:
        verify_mission(link, expected, CFG)
    assert exc.value.diffs == want
    assert verify_mission(link, sent, CFG).mission.items == got.items  # and the clean case passes


def test_progress_callback_counts_every_item(link):
    seen = []
    mission = random_mission(50, seed=4)
    upload_mission(link, mission, CFG, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (50, 50) and [d for d, _ in seen] == list(range(1, 51))
    seen.clear()
    download_mission(link, CFG, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (50, 50)


def test_params_read_by_name(link):
    res = read_params(link, ["AIRSPEED_CRUISE", "ROLL_LIMIT_DEG", "LIM_ROLL_CD", "NO_SUCH_PARAM"],
                      timeout_s=0.3, retries=1)
    assert res.values == {"AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 45.0, "LIM_ROLL_CD": 4500.0}
    assert res.missing == ("NO_SUCH_PARAM",)


def test_preloaded_mission_is_served(tmp_path):
    path = real_mission("flaps.waypoints")
    mission = read_mission(path)
    with SimVehicle(mission=mission) as vehicle, connect(vehicle.client_url) as ln:
        got = download_mission(ln, CFG).mission
    assert compare_missions(mission, got) == []


# --- the vectorised pre-check of compare_missions against its item-by-item rules -------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from uavspline.mavlink.transfer import _item_diffs, _rows_surely_equal  # noqa: E402

_values = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, 0.5, 10.5, 255.0, 300.0, -5.0, float("nan")]))
_items = st.builds(
    MissionItem, seq=st.just(1), command=st.sampled_from([16, 16, 19, 21, 22, 177, 178, 203, 42702]),
    frame=st.sampled_from([0, 1, 3, 5, 6, 10, 11, 2]), current=st.just(0),
    param1=_values, param2=_values, param3=_values, param4=_values,
    lat_deg=st.floats(-90, 90), lon_deg=st.floats(-180, 180), alt_m=_values,
    autocontinue=st.integers(0, 1))
_tweaks = st.sampled_from([None, ("lat_deg", 1e-7), ("lat_deg", 1e-9), ("lon_deg", -1e-7), ("alt_m", 1e-3),
                           ("alt_m", 1e-9), ("param1", 1.0), ("param2", 0.25), ("param3", 0.6), ("param4", 1e-12),
                           ("frame", 3), ("frame", 6), ("frame", 0), ("command", 1), ("autocontinue", 1), ("lat_deg", 1.0),
                           ("param2", float("nan"))])


def _tweak(it: MissionItem, tw) -> MissionItem:
    if tw is None:
        return it
    name, d = tw
    v = getattr(it, name)
    if name in ("frame",):
        v = d
    elif name in ("command", "autocontinue"):
        v = (v + d) % 2 if name == "autocontinue" else v + d
    elif isinstance(d, float) and math.isnan(d):
        v = d
    else:
        v = v + d
    return MissionItem(**{**it.__dict__, name: v})


@settings(max_examples=400, deadline=None)
@given(e=_items, tw=_tweaks)
def test_pre_check_never_hides_a_difference(e, tw):
    a = _tweak(e, tw)
    for ap in (False, True):
        if _rows_surely_equal([e], [a], ap)[0]:
            assert _item_diffs(0, e, a, ap) == [], (e, a, ap)
    if tw is None and all(math.isfinite(v) for v in (e.param1, e.param2, e.param3, e.param4, e.alt_m)):
        assert _rows_surely_equal([e], [a], False)[0]  # the fast path is taken, not bypassed


def _params_in_xy() -> Mission:
    """A camera shot (DO_DIGICAM_CONTROL x = 1, y = 2), a camera configuration, a script item
    (NAV_SCRIPT_TIME arg3 13, arg4 17), an item in MAV_FRAME_MISSION: x / y that are no position."""
    return Mission.from_items([
        MissionItem(seq=0, command=16, frame=0, lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0),
        MissionItem(seq=1, command=16, frame=3, lat_deg=-35.362, lon_deg=149.165, alt_m=80.0),
        MissionItem(seq=2, command=203, frame=0, lat_deg=1.0, lon_deg=2.0),
        MissionItem(seq=3, command=202, frame=0, param1=2.0, lat_deg=3.0),
        MissionItem(seq=4, command=42702, frame=0, param1=72.0, param3=300.0, param4=1.0, lat_deg=13.0, lon_deg=17.0),
        MissionItem(seq=5, command=178, frame=2, param2=20.0, lat_deg=5.0, lon_deg=-1.0),
        MissionItem(seq=6, command=16, frame=3, lat_deg=-35.361, lon_deg=149.166, alt_m=90.0)], has_home=True)


def test_x_y_that_are_no_position_go_as_the_plain_integer(link):
    m = _params_in_xy()
    wire = [item_to_wire(it) for it in m.items]
    assert [(w["x"], w["y"]) for w in wire[2:6]] == [(1, 2), (3, 0), (13, 17), (5, -1)]
    assert (wire[1]["x"], wire[1]["y"]) == (-353620000, 1491650000)  # a position: degrees * 1e7
    assert upload_mission(link, m, CFG).acked
    got = verify_mission(link, m, CFG).mission
    assert [(it.lat_deg, it.lon_deg) for it in got.items[2:6]] == [(1.0, 2.0), (3.0, 0.0), (13.0, 17.0), (5.0, -1.0)]
    # a shot command changed by one is reported as the integer the vehicle holds
    items = list(m.items)
    items[2] = MissionItem(**{**items[2].__dict__, "lat_deg": 0.0})
    assert compare_missions(Mission.from_items(items, has_home=True), got) == ["item 2: x sent 0, vehicle has 1"]


def test_compare_reports_the_same_as_before_on_a_real_round_trip_shape():
    sent = random_mission(300, seed=11)
    got = list(sent.items)
    got[5] = MissionItem(**{**got[5].__dict__, "alt_m": got[5].alt_m + 0.01})
    got[250] = MissionItem(**{**got[250].__dict__, "frame": {3: 6, 6: 3, 10: 11}[got[250].frame]})  # same reference
    diffs = compare_missions(sent, Mission.from_items(got, has_home=True))
    assert len(diffs) == 1 and diffs[0].startswith("item 5: z sent")


def test_items_from_messages_are_plain_mission_items():
    """item_from_msg's fast construction gives exactly what the constructor gives."""
    import dataclasses
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    from uavspline.mavlink.transfer import item_from_msg

    enc = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavutil.mavlink.MAVLink(None).decode(bytearray(enc.mission_item_int_encode(
        255, 190, 17, 3, 16, 0, 1, 1.5, 2.0, 0.0, float("nan"), -351234567, 1491234567, 100.5, 0).pack(enc)))
    got = item_from_msg(msg)
    want = MissionItem(seq=17, command=16, frame=3, current=0, param1=1.5, param2=2.0, param3=0.0,
                       param4=float("nan"), lat_deg=-35.1234567, lon_deg=149.1234567, alt_m=100.5, autocontinue=1)
    assert type(got) is MissionItem and got == want and hash(got) == hash(want)
    assert dataclasses.astuple(got)[:7] == dataclasses.astuple(want)[:7] and math.isnan(got.param4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        got.seq = 3
