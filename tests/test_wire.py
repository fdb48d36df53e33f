"""uavspline.mavlink.wire against pymavlink as the oracle: the frames it writes are byte-identical to
pymavlink's, the messages it decodes equal pymavlink's decode, and everything it must not
handle (bad CRC, signed, MAVLink 1, several frames per datagram, other messages) is left to
pymavlink — also through a real UDP Link."""
from __future__ import annotations

import math
import os
import socket
import struct
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v10 import ardupilotmega as v10  # noqa: E402

from uavspline.mavlink.link import Link, VehicleState, open_connection  # noqa: E402
from uavspline.mavlink.wire import MISSION_MESSAGES, FrameReader, FrameWriter  # noqa: E402

D = mavutil.mavlink


class Capture:
    def __init__(self):
        self.frames: list[bytes] = []

    def write(self, buf) -> None:
        self.frames.append(bytes(buf))


def twins(src=(255, 190)):
    """Two MAVLink objects with the same ids: pymavlink sends on one, FrameWriter on the other."""
    a, b = Capture(), Capture()
    return (D.MAVLink(a, srcSystem=src[0], srcComponent=src[1]), a,
            D.MAVLink(b, srcSystem=src[0], srcComponent=src[1]), b)


u8 = st.integers(0, 255)
u16 = st.integers(0, 65535)
i32 = st.integers(-2**31, 2**31 - 1)
f32 = st.one_of(st.floats(width=32, allow_nan=False), st.just(0.0), st.just(float("nan")))

item_fields = st.fixed_dictionaries(dict(
    target_system=u8, target_component=u8, seq=u16, frame=u8, command=u16, current=u8,
    autocontinue=u8, param1=f32, param2=f32, param3=f32, param4=f32, x=i32, y=i32, z=f32,
    mission_type=u8))


def fields_of(msg) -> dict:
    return {n: getattr(msg, n) for n in msg.get_fieldnames()}


def same_fields(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])) or a[k] == b[k] for k in a)


@settings(max_examples=200, deadline=None)
@given(fields=item_fields)
def test_item_frames_are_byte_identical_to_pymavlink(fields):
    pm, pa, fm, fb = twins()
    FrameWriter.for_mav(fm).send("MISSION_ITEM_INT", dict(fields))
    pm.mission_item_int_send(**fields)
    assert fb.frames == pa.frames
    assert fm.seq == pm.seq == 1 and fm.total_bytes_sent == pm.total_bytes_sent


def test_every_mission_message_and_the_sequence_wrap():
    pm, pa, fm, fb = twins((7, 1))
    w = FrameWriter.for_mav(fm)
    for i in range(300):  # past the 8-bit packet sequence number
        pm.mission_request_int_send(1, 1, i, 0)
        w.send("MISSION_REQUEST_INT", dict(target_system=1, target_component=1, seq=i, mission_type=0))
        pm.mission_ack_send(1, 1, i % 16, 0)
        w.send("MISSION_ACK", dict(target_system=1, target_component=1, type=i % 16, mission_type=0))
        pm.mission_count_send(1, 1, i, 0)
        w.send("MISSION_COUNT", dict(target_system=1, target_component=1, count=i, mission_type=0))
    pm.mission_request_list_send(1, 1, 0)
    w.send("MISSION_REQUEST_LIST", dict(target_system=1, target_component=1, mission_type=0))
    pm.mission_clear_all_send(1, 1, 0)
    w.send("MISSION_CLEAR_ALL", dict(target_system=1, target_component=1, mission_type=0))
    assert fb.frames == pa.frames and len(fb.frames) == 902
    assert fm.seq == pm.seq == 902 % 256


@settings(max_examples=200, deadline=None)
@given(fields=item_fields, seq=u8, src=st.tuples(u8, u8))
def test_decoded_items_equal_pymavlink_decode(fields, seq, src):
    enc = D.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    enc.seq = seq
    frame = bytes(enc.mission_item_int_encode(**fields).pack(enc))
    ours = FrameReader.for_mav(D.MAVLink(None)).decode(frame)
    theirs = D.MAVLink(None).decode(bytearray(frame))
    assert ours is not None and ours.get_type() == theirs.get_type() == "MISSION_ITEM_INT"
    assert same_fields(fields_of(ours), fields_of(theirs))
    assert same_fields(fields_of(ours), fields)  # and both equal what was sent
    assert (ours.get_srcSystem(), ours.get_srcComponent(), ours.get_seq()) == (src[0], src[1], seq)
    assert bytes(ours.get_msgbuf()) == frame == bytes(theirs.get_msgbuf())


def test_every_mission_message_type_decodes_like_pymavlink():
    enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [enc.mission_request_int_encode(255, 190, 513, 0), enc.mission_request_encode(255, 190, 3, 0),
              enc.mission_ack_encode(255, 190, 13, 0), enc.mission_count_encode(255, 190, 1000, 0),
              enc.mission_item_encode(255, 190, 2, 3, 16, 0, 1, 0, 0, 0, 0, -35.25, 149.5, 80.0, 0),
              enc.mission_request_list_encode(1, 1, 0), enc.mission_clear_all_encode(1, 1, 0),
              enc.mission_item_int_encode(255, 190, 4, 3, 16, 0, 1, 0, 0, 0, 0, -352500000, 1495000000, 80.0, 0),
              enc.mission_count_encode(0, 0, 0, 0)]  # all-zero payload: one byte kept
    reader = FrameReader.for_mav(D.MAVLink(None))
    seen = set()
    for m in frames:
        frame = bytes(m.pack(enc))
        ours, theirs = reader.decode(frame), D.MAVLink(None).decode(bytearray(frame))
        assert ours is not None and ours.get_type() == theirs.get_type()
        assert same_fields(fields_of(ours), fields_of(theirs))
        seen.add(ours.get_type())
    assert seen == set(MISSION_MESSAGES)


def test_frames_for_pymavlink_are_left_to_it():
    enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
    reader = FrameReader.for_mav(D.MAVLink(None))
    good = bytes(enc.mission_request_int_encode(255, 190, 5, 0).pack(enc))
    assert reader.decode(good) is not None
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    assert reader.decode(bad_crc) is None
    assert reader.decode(good + good) is None          # two frames in one datagram
    assert reader.decode(good[:-3]) is None            # truncated
    assert reader.decode(bytes(enc.heartbeat_encode(1, 3, 0, 0, 0).pack(enc))) is None  # not ours to decode
    enc1 = v10.MAVLink(None, srcSystem=1, srcComponent=1)
    assert reader.decode(bytes(enc1.mission_request_int_encode(255, 190, 5).pack(enc1))) is None  # MAVLink 1
    signer = D.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(32)
    signer.signing.sign_outgoing = True
    signer.signing.link_id = 1
    signer.signing.timestamp = 1
    assert reader.decode(bytes(signer.mission_request_int_encode(255, 190, 5, 0).pack(signer))) is None
    assert FrameWriter.for_mav(signer) is None        # signing: pymavlink sends
    checking = D.MAVLink(None)
    checking.signing.secret_key = bytes(32)
    assert FrameReader.for_mav(checking).decode(good) is None  # signatures required: pymavlink checks
    assert FrameWriter.for_mav(v10.MAVLink(Capture())) is None


def test_unknown_extension_bytes_are_kept_in_the_buffer():
    """A MISSION_ACK longer than this dialect's (MAVLink 2 opaque_id): fields decoded, raw kept."""
    from uavspline.mavlink.transfer import opaque_id_of

    spec = D.MAVLink_mission_ack_message
    payload = struct.pack("<BBBB", 255, 190, 0, 0) + struct.pack("<I", 0xDEADBEEF)
    enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
    m = spec(255, 190, 0, 0)
    frame = bytes(m._pack(enc, spec.crc_extra, payload))  # pymavlink frames it
    ours, theirs = FrameReader.for_mav(D.MAVLink(None)).decode(frame), D.MAVLink(None).decode(bytearray(frame))
    assert ours is not None and same_fields(fields_of(ours), fields_of(theirs))
    assert opaque_id_of(ours) == opaque_id_of(theirs) == 0xDEADBEEF


def _listening_link_and_peer():
    """A ``udpin`` Link on a free 127.0.0.1 port (target system 1, heartbeats off), its port,
    and a plain UDP socket to play the vehicle; the caller closes both."""
    conn = open_connection(f"udpin:127.0.0.1:{_free_port()}")
    port = conn.port.getsockname()[1]
    link = Link(conn, 1, 1, VehicleState(3, 1, 0, 0, 0), heartbeat_interval_s=3600)
    link._last_hb = time.monotonic()
    return link, port, socket.socket(socket.AF_INET, socket.SOCK_DGRAM)


def test_udp_link_receives_mixed_datagrams_in_order():
    """Over a real socket: single mission frames (fast path), a datagram with three frames,
    a MAVLink 1 frame and a corrupted one (pymavlink), all in order, nothing lost or doubled."""
    link, port, peer = _listening_link_and_peer()
    try:
        enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
        enc1 = v10.MAVLink(None, srcSystem=1, srcComponent=1)
        f = lambda m, e=enc: bytes(m.pack(e))  # noqa: E731
        datagrams = [
            f(enc.mission_request_int_encode(255, 190, 0, 0)),
            f(enc.heartbeat_encode(1, 3, 0, 0, 0)) + f(enc.mission_request_int_encode(255, 190, 1, 0))
            + f(enc.mission_ack_encode(255, 190, 13, 0)),
            f(enc1.mission_request_encode(255, 190, 2), enc1),
            f(enc.mission_request_int_encode(255, 190, 99, 0))[:-1] + b"\x00",  # bad CRC
            f(enc.mission_request_int_encode(255, 190, 3, 0)),
        ]
        for d in datagrams:
            peer.sendto(d, ("127.0.0.1", port))
        got = []
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and len(got) < 6:
            m = link.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_type() != "BAD_DATA":
                got.append((m.get_type(), getattr(m, "seq", getattr(m, "type", None))))
        assert got == [("MISSION_REQUEST_INT", 0), ("HEARTBEAT", 1), ("MISSION_REQUEST_INT", 1),
                       ("MISSION_ACK", 13), ("MISSION_REQUEST", 2), ("MISSION_REQUEST_INT", 3)]
        assert link.recv_match(blocking=True, timeout=0.05) is None
        assert link.conn.clients  # udpin: the peer's address was learnt (replies go there)
    finally:
        peer.close()
        link.close()


def _free_port() -> int:
    from uavspline.mavlink.sim import free_udp_port

    return free_udp_port()


def test_a_signing_link_sends_through_pymavlink():
    """With signing on, the transfer's senders fall back to pymavlink: frames carry valid signatures."""
    from types import SimpleNamespace

    from uavspline.mission.model import MissionItem
    from uavspline.mavlink.transfer import _item_sender, _request_sender

    key = bytes(range(32))
    cap = Capture()
    mav = D.MAVLink(cap, srcSystem=255, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id, mav.signing.timestamp = 1, 1
    link = SimpleNamespace(mav=mav)
    items = (MissionItem(seq=0, command=16, frame=3, lat_deg=-35.1, lon_deg=149.2, alt_m=80.0),)
    send, _prepare = _item_sender(link, items, 1, 1)
    send(0)
    _request_sender(link, 1, 1)(7)
    checker = D.MAVLink(None)
    checker.signing.secret_key = key
    msgs = [checker.decode(bytearray(f)) for f in cap.frames]
    assert [m.get_type() for m in msgs] == ["MISSION_ITEM_INT", "MISSION_REQUEST_INT"]
    assert all(m.get_signed() for m in msgs) and msgs[0].x == -351000000 and msgs[1].seq == 7


def test_payload_maker_matches_pymavlink():
    pm, pa, fm, fb = twins()
    make = FrameWriter.for_mav(fm).payload_maker("MISSION_REQUEST_INT", {"target_system": 3, "target_component": 1,
                                                                        "mission_type": 0}, "seq")
    w = FrameWriter.for_mav(fm)
    for seq in (0, 1, 255, 256, 65535):
        pm.mission_request_int_send(3, 1, seq, 0)
        w.send_payload("MISSION_REQUEST_INT", make(seq))
    assert fb.frames == pa.frames


def test_item_payloads_of_the_transfer_match_pymavlink():
    """The upload's packed items (tuple_packer + _wire_tuple) equal pymavlink's frames."""
    from types import SimpleNamespace

    from uavspline.mission.model import MissionItem
    from uavspline.mavlink.transfer import _item_sender, item_to_wire

    items = (MissionItem(seq=9, command=16, frame=3, param1=1.5, param4=float("nan"), lat_deg=-35.123456789,
                         lon_deg=149.98765432, alt_m=584.09),
             MissionItem(seq=0, command=21, frame=1, lat_deg=12.3456, lon_deg=-7.5, alt_m=-3.25),  # local frame
             MissionItem(seq=5, command=178, frame=2, param2=22.0, param3=-1.0))
    pm, pa, fm, fb = twins()
    send, _prepare = _item_sender(SimpleNamespace(mav=fm), items, 1, 1)
    for seq in (0, 1, 2, 1):
        send(seq)
        pm.mission_item_int_send(1, 1, **{**item_to_wire(items[seq]), "seq": seq}, mission_type=0)
    assert fb.frames == pa.frames


def test_transfer_control_messages_match_pymavlink():
    """The transfer's MISSION_COUNT / CLEAR_ALL / REQUEST_LIST / ACK frames equal pymavlink's."""
    from types import SimpleNamespace

    from uavspline.mavlink.transfer import _Control

    pm, pa, fm, fb = twins((200, 190))
    fast = _Control(SimpleNamespace(mav=fm), 7, 1)
    assert FrameWriter.for_mav(fm) is not None  # the fast path is the one under test
    for i in range(300):  # past the 8-bit packet sequence number; counts past one byte
        pm.mission_count_send(7, 1, i * 7, 0)
        fast.count(i * 7)
        pm.mission_ack_send(7, 1, i % 16, 0)
        fast.ack(i % 16)
        pm.mission_request_list_send(7, 1, 0)
        fast.request_list()
        pm.mission_clear_all_send(7, 1, 0)
        fast.clear_all()
    assert fb.frames == pa.frames
    assert fm.seq == pm.seq and fm.total_bytes_sent == pm.total_bytes_sent


def test_discard_pending_drops_queued_datagrams_but_keeps_heartbeat_state():
    """Stale mission messages are dropped undecoded; the target's heartbeat still updates the
    vehicle state; what arrives afterwards is received as usual."""
    link, port, peer = _listening_link_and_peer()
    try:
        enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
        f = lambda m: bytes(m.pack(enc))  # noqa: E731
        stale = [f(enc.mission_request_int_encode(255, 190, i, 0)) for i in range(5)]
        stale.insert(2, f(enc.heartbeat_encode(1, 3, 128 | 4, 10, 4)))  # armed, AUTO, active
        stale.append(f(enc.mission_current_encode(3)))
        for d in stale:
            peer.sendto(d, ("127.0.0.1", port))
        time.sleep(0.2)  # all queued on loopback
        assert link.discard_pending() == len(stale)
        assert link.state.flying_in_auto("ardupilot")  # the heartbeat was read, not dropped
        assert link.conn.clients  # the peer's address was learnt
        assert link.recv_match(blocking=True, timeout=0.05) is None  # nothing left
        peer.sendto(f(enc.mission_request_int_encode(255, 190, 7, 0)), ("127.0.0.1", port))
        m = link.recv_match(blocking=True, timeout=2.0)
        assert m is not None and m.get_type() == "MISSION_REQUEST_INT" and m.seq == 7
    finally:
        peer.close()
        link.close()


def test_cached_control_messages_follow_a_change_of_signing():
    """transfer reuses a link's control-message framers between transfers; turning signing
    on afterwards must give signed frames (pymavlink's path), not the cached unsigned ones."""
    import io

    from pymavlink.dialects.v20 import common as mavlink2

    from uavspline.mavlink.transfer import _control_for

    buf = io.BytesIO()
    mav = mavlink2.MAVLink(buf, srcSystem=255, srcComponent=190)

    class _L:
        pass

    link = _L()
    link.mav = mav
    first = _control_for(link, 1, 1)
    assert _control_for(link, 1, 1) is first  # reused
    first.count(5)
    unsigned = buf.getvalue()
    assert unsigned[0] == 0xFD and unsigned[2] & 0x01 == 0  # incompat flags: not signed
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    buf.seek(0)
    buf.truncate()
    ctl = _control_for(link, 1, 1)
    assert ctl is not first
    ctl.count(5)
    signed = buf.getvalue()
    assert signed[0] == 0xFD and signed[2] & 0x01 == 1 and len(signed) == len(unsigned) + 13
    assert _control_for(link, 2, 1) is not ctl  # another target, other framers


request_fields = st.fixed_dictionaries(dict(target_system=u8, target_component=u8, seq=u16, mission_type=u8))


@settings(max_examples=200, deadline=None)
@given(fields=request_fields, seq=u8, src=st.tuples(u8, u8))
def test_unpacked_request_fields_equal_pymavlink_decode(fields, seq, src):
    """The upload's raw read of a MISSION_REQUEST_INT (FrameReader.unpacker) gives the fields
    pymavlink decodes, trailing-zero truncation included (seq 0, mission_type 0...)."""
    enc = D.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    enc.seq = seq
    frame = bytes(enc.mission_request_int_encode(**fields).pack(enc))
    mav = D.MAVLink(None)
    unpack, names = FrameReader.for_mav(mav).unpacker("MISSION_REQUEST_INT")
    values = unpack(frame)
    theirs = D.MAVLink(None).decode(bytearray(frame))
    assert values is not None and dict(zip(names, values)) == fields_of(theirs) == fields
    assert mav.total_packets_received == 1 and mav.total_bytes_received == len(frame)


def test_unpacker_leaves_everything_else_to_decode():
    """What the raw read must not take: bad CRC, another message, two frames, a truncated or
    MAVLink 1 frame, a signed one, a reader that checks signatures."""
    enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
    good = bytes(enc.mission_request_int_encode(255, 190, 5, 0).pack(enc))
    unpack, _names = FrameReader.for_mav(D.MAVLink(None)).unpacker("MISSION_REQUEST_INT")
    assert unpack(good) is not None
    assert unpack(good[:-1] + bytes([good[-1] ^ 0xFF])) is None
    assert unpack(bytes(enc.mission_request_encode(255, 190, 5, 0).pack(enc))) is None  # float request
    assert unpack(bytes(enc.mission_ack_encode(255, 190, 0, 0).pack(enc))) is None
    assert unpack(good + good) is None and unpack(good[:-3]) is None
    enc1 = v10.MAVLink(None, srcSystem=1, srcComponent=1)
    assert unpack(bytes(enc1.mission_request_int_encode(255, 190, 5).pack(enc1))) is None
    signer = D.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key, signer.signing.sign_outgoing = bytes(32), True
    signer.signing.link_id, signer.signing.timestamp = 1, 1
    assert unpack(bytes(signer.mission_request_int_encode(255, 190, 5, 0).pack(signer))) is None
    checking = D.MAVLink(None)
    checking.signing.secret_key = bytes(32)
    assert FrameReader.for_mav(checking).unpacker("MISSION_REQUEST_INT")[0](good) is None


@pytest.mark.parametrize("rcvtimeo", [True, False])
def test_upload_receiver_takes_the_same_messages_in_the_same_order_as_recv_match(rcvtimeo):
    """The upload loop's receiver (raw MISSION_REQUEST_INT frames, transfer._Rx.up_getter) over
    a real socket: a datagram of several frames, MAVLink 1, a bad CRC, another vehicle's
    request, one for another ground station, a fence request — the same messages come out, in
    order, as through recv_match and _Rx.get, and the heartbeat still updates the state."""
    from uavspline.mavlink.transfer import _UP_TYPES, _Rx, _up_value

    enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
    other = D.MAVLink(None, srcSystem=2, srcComponent=1)
    enc1 = v10.MAVLink(None, srcSystem=1, srcComponent=1)
    f = lambda m, e=enc: bytes(m.pack(e))  # noqa: E731
    datagrams = [
        f(enc.mission_request_int_encode(255, 190, 0, 0)),
        f(other.mission_request_int_encode(255, 190, 50, 0), other),  # another vehicle
        f(enc.heartbeat_encode(1, 3, 128 | 4, 10, 4)) + f(enc.mission_request_int_encode(255, 190, 1, 0))
        + f(enc.mission_ack_encode(255, 190, 13, 0)),
        f(enc.mission_request_int_encode(254, 190, 51, 0)),  # another ground station
        f(enc.mission_request_int_encode(255, 190, 52, 1)),  # a fence request
        f(enc1.mission_request_encode(255, 190, 2), enc1),
        f(enc.mission_request_int_encode(255, 190, 99, 0))[:-1] + b"\x00",  # bad CRC
        f(enc.mission_request_int_encode(0, 0, 3, 0)),  # broadcast target: ours too
        f(enc.mission_count_encode(255, 190, 7, 0)),
    ]
    expected = [("MISSION_REQUEST_INT", 0), ("MISSION_REQUEST_INT", 1), ("MISSION_ACK", 13),
                ("MISSION_REQUEST", 2), ("MISSION_REQUEST_INT", 3), ("MISSION_COUNT", None)]
    results = {}
    for how in ("raw", "recv_match"):
        link, port, peer = _listening_link_and_peer()
        link.use_rcvtimeo = rcvtimeo  # blocking recvfrom bounded by SO_RCVTIMEO, or poll
        try:
            for d in datagrams:
                peer.sendto(d, ("127.0.0.1", port))
            rx = _Rx(link)
            release = None
            if how == "raw":
                assert link.raw_ok
                get, release = rx.up_getter()
            else:
                def get(deadline, rx=rx):
                    msg = rx.get(deadline, _UP_TYPES)
                    return (None, None, None) if msg is None else _up_value(msg)
            got = []
            while len(got) < len(expected):
                t, val, _msg = get(time.monotonic() + 2.0)
                assert t is not None, got
                got.append((t, val))
            assert get(time.monotonic() + 0.05)[0] is None
            assert link.state.flying_in_auto("ardupilot")  # the heartbeat in the middle was read
            results[how] = got
            if release is not None:
                release()
                assert link.conn.port.gettimeout() == 0.0  # non-blocking again, as pymavlink wants
        finally:
            peer.close()
            link.close()
    assert results["raw"] == results["recv_match"] == expected


@pytest.mark.parametrize("rcvtimeo", [True, False])
def test_frame_receiver_keeps_its_deadline_and_leaves_the_socket_as_it_found_it(rcvtimeo):
    """Nothing arrives: None at the deadline (SO_RCVTIMEO runs late by scheduler ticks, so the
    last stretch is waited in poll), and after release() the socket is non-blocking again with
    no receive timeout left on it; a datagram sent meanwhile is still received."""
    link, port, peer = _listening_link_and_peer()
    link.use_rcvtimeo = rcvtimeo
    try:
        sock = link.conn.port
        recv, release = link.frame_receiver(frozenset({51}))
        for wait in (0.005, 0.05, 0.2):
            t0 = time.monotonic()
            assert recv(t0 + wait) is None
            late = time.monotonic() - (t0 + wait)
            assert 0 <= late < 0.1  # poll's ms granularity plus a loaded machine's scheduling
        enc = D.MAVLink(None, srcSystem=1, srcComponent=1)
        frame = bytes(enc.mission_request_int_encode(255, 190, 4, 0).pack(enc))
        peer.sendto(frame, ("127.0.0.1", port))
        assert recv(time.monotonic() + 2.0) == frame  # raw: id 51 asked for
        release()
        assert sock.gettimeout() == 0.0
        assert sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, 16) == bytes(16)
        with pytest.raises(BlockingIOError):
            sock.recvfrom(300)
    finally:
        peer.close()
        link.close()


mission_items = st.builds(
    lambda frame, command, current, autocontinue, params, lat, lon, alt: __import__(
        "uavspline.mission", fromlist=["MissionItem"]).MissionItem(
        seq=0, command=command, frame=frame, current=current, autocontinue=autocontinue,
        param1=params[0], param2=params[1], param3=params[2], param4=params[3],
        lat_deg=lat, lon_deg=lon, alt_m=alt),
    frame=st.sampled_from([0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11, 20, 21]), command=u16,
    current=st.sampled_from([0, 1, True, False]), autocontinue=st.sampled_from([0, 1, True]),
    params=st.tuples(*[st.one_of(f32, st.integers(-1000, 1000)) for _ in range(4)]),
    lat=st.floats(-90, 90), lon=st.floats(-180, 180), alt=st.one_of(f32, st.integers(-500, 5000)))


@settings(max_examples=300, deadline=None)
@given(items=st.lists(mission_items, min_size=1, max_size=6))
def test_upload_item_frames_equal_pymavlink_for_any_item(items):
    """The upload's direct item packer (transfer._direct_item_packer) against pymavlink's
    mission_item_int_send of item_to_wire: ints and bools where floats are expected, local
    frames (x/y scaled 1e4), NaN and float32 extremes, every frame byte-identical."""
    from types import SimpleNamespace

    from uavspline.mavlink.transfer import _item_sender, item_to_wire

    items = tuple(items)
    pm, pa, fm, fb = twins()
    send, _prepare = _item_sender(SimpleNamespace(mav=fm), items, 1, 1)
    for seq in list(range(len(items))) + [0]:  # a resend reuses the packed item
        send(seq)
        pm.mission_item_int_send(1, 1, **{**item_to_wire(items[seq]), "seq": seq}, mission_type=0)
    assert fb.frames == pa.frames
