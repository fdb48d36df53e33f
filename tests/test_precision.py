"""Vehicle storage precision: ArduPilot's centimetre altitudes, one-byte radii, 1e-7 degrees.

The emulation is checked against its definition (float32 arithmetic cut toward zero, written
out here independently with the struct module) and, where ``../shared/sitl/arduplane`` exists,
against real ArduPlane: what it holds after an upload is what ``mission_to_vehicle_precision``
says, and a one-centimetre change is still caught by the verification.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavspline.mission.model import Mission, MissionItem
from uavspline.mission.precision import (
    ardupilot_alt_cm_stored,
    ardupilot_wire_alt,
    byte_field,
    mission_to_vehicle_precision,
    snap_ardupilot_readback,
)
from uavspline.mavlink.transfer import compare_missions, _item_diffs, _rows_surely_equal


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _stored_cm_reference(z: float) -> int:
    """ArduPilot's ``(int32)(packet.z * 100.0f)`` by hand: float32 z, float32 product, trunc."""
    prod = _f32(_f32(z) * _f32(100.0))  # a float32 product is the exact product rounded once
    return int(prod)  # int() cuts toward zero, as the C conversion does


@settings(max_examples=500, deadline=None)
@given(st.floats(-2000.0, 20000.0))
def test_stored_cm_matches_the_reference(z):
    assert ardupilot_alt_cm_stored(z) == _stored_cm_reference(z)


def test_stored_cm_cuts_toward_zero_as_measured_on_arduplane():
    # measured on ArduPlane 4.7 SITL: 84.20883 sent, 84.20 held; -3.456 sent, -3.45 held
    assert ardupilot_alt_cm_stored(84.20883) == 8420
    assert ardupilot_alt_cm_stored(-3.456) == -345


def test_plain_centimetres_are_not_always_kept_but_wire_values_are():
    cm = np.arange(-200_000, 2_000_000, 7, dtype=np.int64)
    lost = ardupilot_alt_cm_stored(cm / 100.0) != cm
    assert lost.any()  # the reason ardupilot_wire_alt exists: cm / 100 itself loses some
    # every centimetre from -2 km to 20 km is kept exactly when sent as its wire value
    every = np.arange(-200_000, 2_000_000, dtype=np.int64)
    wire = np.array([ardupilot_wire_alt(c / 100.0) for c in every.tolist()])
    assert np.array_equal(ardupilot_alt_cm_stored(wire), every)


@settings(max_examples=500, deadline=None)
@given(st.floats(-2000.0, 20000.0))
def test_wire_alt_stores_the_nearest_centimetre(alt):
    want = round(alt * 100.0)
    assert _stored_cm_reference(ardupilot_wire_alt(alt)) == want
    # and the read-back (float32 of cm / 100) snaps back to the same centimetre
    back = _f32(want / 100.0)
    it = snap_ardupilot_readback(MissionItem(seq=1, command=16, alt_m=back))
    assert it.alt_m == want / 100.0


@pytest.mark.parametrize("v, held", [(52.6, 52.0), (300.0, 255.0), (7.9, 7.0), (-1.2, 255.0),
                                     (-0.5, 0.0), (0.0, 0.0), (255.9, 255.0)])
def test_byte_fields_as_arduplane_holds_them(v, held):
    # measured on ArduPlane 4.7 SITL for NAV_WAYPOINT param2/param3: 52.6 -> 52, 300 -> 255,
    # 7.9 -> 7, -1.2 -> 255 (uint16 wrap, then MIN(255))
    assert byte_field(v) == held


_pos = st.builds(
    MissionItem, seq=st.just(1), command=st.sampled_from([16, 19, 21, 22, 189, 178, 177]),
    frame=st.sampled_from([0, 3, 10]), param2=st.floats(-10, 400), param3=st.floats(-10, 400),
    lat_deg=st.floats(-89, 89), lon_deg=st.floats(-179, 179), alt_m=st.floats(-500, 9000))


@settings(max_examples=300, deadline=None)
@given(_pos, st.sampled_from(["ardupilot", "px4", "generic"]))
def test_vehicle_precision_is_idempotent_and_within_half_a_unit(it, flavour):
    home = MissionItem(seq=0, command=16, frame=0)
    m = Mission((home, it), has_home=True)
    q = mission_to_vehicle_precision(m, flavour)
    assert mission_to_vehicle_precision(q, flavour) == q
    a = q.items[1]
    assert abs(a.lat_deg - it.lat_deg) <= 0.5e-7 + 1e-15 and abs(a.lon_deg - it.lon_deg) <= 0.5e-7 + 1e-13
    assert round(a.lat_deg * 1e7) == a.lat_deg * 1e7 or abs(round(a.lat_deg * 1e7) - a.lat_deg * 1e7) < 1e-6
    assert abs(a.alt_m - it.alt_m) <= 0.005 + 1e-9
    if flavour == "ardupilot" and it.command == 16:
        assert a.param2 == byte_field(it.param2) and a.param3 == byte_field(it.param3)
        # what ArduPilot stores from the wire value is the kept centimetre
        assert ardupilot_alt_cm_stored(ardupilot_wire_alt(a.alt_m)) == round(a.alt_m * 100)
    else:
        assert a.param2 == it.param2


def test_verification_catches_one_centimetre_and_accepts_the_read_back():
    sent = MissionItem(seq=1, command=16, frame=3, lat_deg=-35.1, lon_deg=149.2, alt_m=38.67)
    held = MissionItem(**{**sent.__dict__, "alt_m": _f32(38.67)})
    one_cm_low = MissionItem(**{**sent.__dict__, "alt_m": _f32(38.66)})
    home = MissionItem(seq=0, command=16, frame=0)
    exp = Mission((home, sent))
    assert compare_missions(exp, Mission((home, held)), "ardupilot") == []
    diffs = compare_missions(exp, Mission((home, one_cm_low)), "ardupilot")
    assert len(diffs) == 1 and "item 1: z" in diffs[0] and "centimetres" in diffs[0]
    # the vectorised pre-check agrees with the rules on both
    assert _rows_surely_equal([sent], [held], True)[0]
    assert not _rows_surely_equal([sent], [one_cm_low], True)[0]
    assert _item_diffs(1, sent, one_cm_low, True)


# --- real ArduPlane (the shared session SITL of conftest.py; skipped where it is absent) -----

def test_arduplane_holds_what_vehicle_precision_says(sitl_session):
    """Upload odd values to real ArduPlane, read them back: the held mission is the mission at
    ArduPilot precision, item for item; verification passes on it and fails on a 1 cm change."""
    from uavspline.mavlink.link import connect
    from uavspline.mavlink.transfer import VerificationError, download_mission, upload_mission, verify_mission

    home = sitl_session.home
    rng = np.random.default_rng(7)
    items = [MissionItem(seq=0, command=16, frame=0, lat_deg=home.lat_deg, lon_deg=home.lon_deg,
                         alt_m=home.alt_m)]
    for i in range(1, 41):
        items.append(MissionItem(
            seq=i, command=16, frame=3, param2=float(rng.uniform(-3, 300)),
            param3=float(rng.uniform(-3, 20)),
            lat_deg=home.lat_deg + float(rng.uniform(-0.01, 0.01)),
            lon_deg=home.lon_deg + float(rng.uniform(-0.01, 0.01)),
            alt_m=float(rng.uniform(-20, 400))))
    mission = Mission(tuple(items), has_home=True)
    with connect(sitl_session.serial1_url) as link:
        assert link.flavour == "ardupilot"
        upload_mission(link, mission)
        held = download_mission(link).mission
        verify_mission(link, mission)  # raw floats: compared at the vehicle's precision
        kept = mission_to_vehicle_precision(mission, "ardupilot")
        verify_mission(link, kept)
        for a, b in zip(kept.items[1:], held.items[1:]):
            assert (a.lat_deg, a.lon_deg, a.alt_m, a.param2, a.param3) == \
                   (b.lat_deg, b.lon_deg, b.alt_m, b.param2, b.param3), (a, b)
        off = list(kept.items)
        off[17] = MissionItem(**{**off[17].__dict__, "alt_m": off[17].alt_m + 0.01})
        with pytest.raises(VerificationError, match="item 17: z"):
            verify_mission(link, Mission(tuple(off), has_home=True))
