"""The MAVLink mission transfer client: download, upload, verify.

Download and upload take a ``mission_type`` (MAV_MISSION_TYPE: :data:`MISSION_TYPE_MISSION`, the
default, :data:`MISSION_TYPE_FENCE`, :data:`MISSION_TYPE_RALLY`): the same protocol, every message
of the transfer carrying that type and messages of other types ignored. Verification is for the
mission only.

One state machine per direction, both driven by the vehicle's messages, after the MAVLink
mission protocol and the behaviour of QGroundControl, MAVSDK and ArduPilot
(``docs/mission-protocol.md``):

* **Upload**: ``MISSION_COUNT`` (``MISSION_CLEAR_ALL`` for an empty mission; resent on silence, ``retries`` times); then every in-range
  ``MISSION_REQUEST_INT`` *or* ``MISSION_REQUEST`` is answered with ``MISSION_ITEM_INT`` (always the
  INT form); our own pointer never moves on a request that jumps ahead; after the last item we
  wait up to ``final_ack_timeout_s`` for the final ``MISSION_ACK`` and never resend the last item.
  A mid-upload ``INVALID_SEQUENCE`` (ArduPilot, duplicated requests on a noisy link) and a stale
  ``DENIED`` are ignored; every other error ACK aborts at once. A request for seq >= count, the
  same seq requested more than ``max_repeats`` times in a row, or an ``ACCEPTED`` before every item
  was sent abort. A vehicle silent for ``retries`` reply timeouts mid-transfer makes the client
  start over (``restarts`` times) before failing. A ``MISSION_COUNT`` from the vehicle during an
  upload (a download whose final ACK it missed) is acknowledged so it accepts our upload.
  When the vehicle's next request is late (an RTT-based time, :class:`RetryTimer`) the item
  just sent is re-sent once, with the next one (never the last item).
* **Download**: ``MISSION_REQUEST_LIST`` (resent on silence), ``MISSION_COUNT`` (``opaque_id``
  kept), then ``MISSION_REQUEST_INT`` seq by seq (re-requested after an RTT-based time); duplicate and
  out-of-order items are dropped; ``MISSION_ACK(ACCEPTED)`` at the end.
* **Verify**: :func:`compare_missions` — lat/lon as int 1e7 exactly, altitude and params to float32
  precision, frames by altitude reference; with ArduPilot item 0 (home) is excluded and the fields
  ArduPilot does not store are not compared (:data:`ARDUPILOT_UNSTORED`).

Every failure is a :class:`~uavspline.errors.TransferError` with a human message, the
MAV_MISSION_RESULT ``code`` (when the vehicle sent one) and the ``seq`` concerned.

The connection abstraction
--------------------------
Every function takes ``link``: any object with

* ``recv_match(blocking=True, timeout=seconds)`` returning a pymavlink message or ``None``;
* ``mav``: a pymavlink ``MAVLink`` object (``mission_count_send``, ``mission_item_int_send``,
  ``mission_request_list_send``, ``mission_request_int_send``, ``mission_ack_send``; ``srcSystem``);
* ``target_system``, ``target_component`` (the vehicle), and optionally ``flavour``
  (``"ardupilot"``, ``"px4"``, ``"generic"``).

:class:`uavspline.mavlink.link.Link` is one; a replay peer or a test harness can be another. Messages are
used through ``get_type()``, ``get_srcSystem()``, ``get_srcComponent()``, their fields, and
``get_msgbuf()`` (for MAVLink 2 extension fields pymavlink's dialect may not decode).
"""
from __future__ import annotations

import itertools
import operator
import struct
import time
import weakref
from dataclasses import dataclass, field
from dataclasses import fields as dataclass_fields
from typing import Callable

import numpy as np

from uavspline.errors import TransferError
from uavspline.mission.model import (FRAME_ALT_REFERENCE, FRAME_MISSION, LOCAL_FRAMES, RAW_XY_COMMANDS, Mission,
                                     MissionItem, xy_scale)
from uavspline.mission.precision import (
    ARDUPILOT_BYTE_FIELDS,
    ARDUPILOT_LOCATION_COMMANDS,
    alt_cm,
    ardupilot_wire_alt,
    byte_field,
    snap_ardupilot_readback,
)

MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2

#: MAV_MISSION_RESULT → (name, what it means for the user).
MISSION_RESULTS: dict[int, tuple[str, str]] = {
    0: ("ACCEPTED", "mission accepted"),
    1: ("ERROR", "the vehicle rejected the mission (generic error; e.g. a DO_JUMP to an invalid item)"),
    2: ("UNSUPPORTED_FRAME", "the vehicle does not support an item's coordinate frame"),
    3: ("UNSUPPORTED", "the vehicle does not support an item's command"),
    4: ("NO_SPACE", "the mission has more items than the vehicle can store"),
    5: ("INVALID", "an item's parameters are invalid"),
    6: ("INVALID_PARAM1", "an item's param1 is invalid"),
    7: ("INVALID_PARAM2", "an item's param2 is invalid"),
    8: ("INVALID_PARAM3", "an item's param3 is invalid"),
    9: ("INVALID_PARAM4", "an item's param4 is invalid"),
    10: ("INVALID_PARAM5_X", "an item's param5 / latitude is invalid"),
    11: ("INVALID_PARAM6_Y", "an item's param6 / longitude is invalid"),
    12: ("INVALID_PARAM7", "an item's param7 / altitude is invalid"),
    13: ("INVALID_SEQUENCE", "an item arrived out of sequence"),
    14: ("DENIED", "the vehicle refused the transfer (busy, or not accepting missions now)"),
    15: ("OPERATION_CANCELLED", "the vehicle cancelled the transfer (it timed out waiting for us)"),
}
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15


#: (command, field) pairs ArduPilot does not store as sent, seen in real ArduPlane SITL
#: round trips (``sitl_logs/protocol-exchanges.tlog``) and in AP_Mission's 15-byte storage:
#: NAV_WAYPOINT keeps only integer acceptance / pass-by radii (<= 255 m), no hold time, no yaw;
#: LOITER_TIME's param3 and LAND's param4 come back rewritten.
ARDUPILOT_UNSTORED: frozenset[tuple[int, str]] = frozenset({
    (16, "param1"), (16, "param4"), (19, "param3"), (21, "param4"),
})


def result_message(code: int) -> str:
    name, text = MISSION_RESULTS.get(int(code), (f"RESULT_{code}", "unknown result code"))
    return f"MAV_MISSION_{name} ({code}): {text}"


@dataclass(frozen=True)
class TransferConfig:
    """Timeouts and retries of the transfer client.

    The defaults work over a 57600-baud telemetry radio: QGC's and the spec's 1.5 s reply
    timeout with 5 retries (MISSION_COUNT, MISSION_REQUEST_LIST, a vehicle silent mid-upload);
    their 250 ms for re-requesting a download item (``item_timeout_s``); 5 s for the final ACK (ArduPilot holds it until the mission
    checksum is computed, >= 0.5 s after the last item).

    ``restarts``: when the vehicle stalls mid-transfer (no request / no item for ``retries``
    timeouts), start the whole transfer again this many times before failing. A vehicle whose
    state machine was reset by a late duplicate MISSION_COUNT / MISSION_REQUEST_LIST (MAVSDK's
    server then ignores every further request "out of sequence") recovers only this way.

    Loss recovery from measured round trips (``adaptive``, see :class:`RetryTimer`): a download
    re-requests a lost item after ``srtt + 4 rttvar`` (at least ``min_retry_timeout_s``, at most
    ``item_timeout_s``, doubled on each retry of the same seq) instead of a fixed
    ``item_timeout_s``, with the same total patience per item as before. An upload re-sends
    the item just sent, ``item_resends`` times at most, when the vehicle's next request has not
    come within that time (never the last item: the vehicle would answer a finished upload's
    duplicate with an error). That is harmless where it was not lost: ArduPilot answers an item
    it did not ask for with a mid-upload INVALID_SEQUENCE (tolerated), PX4 and MAVSDK 4.1's
    server ignore it. Only one resend per item by default because MAVSDK's server restarts its
    own 0.5 s re-request timer on every item it receives, duplicates included.
    ``item_resend_next``: with that resend, also send the next item (never the last one). The
    vehicle has always asked for it by the time it arrives — its request was lost, or our item
    was and the resent one, received first, made it ask — so a lost request costs a round trip
    instead of the vehicle's re-request timer (0.5 s MAVSDK, 1 s ArduPilot); if both our item
    and its resend were lost the next one is ahead of what the vehicle expects, and ArduPilot
    answers INVALID_SEQUENCE (tolerated), PX4 and MAVSDK 4.1's server ignore it (checked).
    MISSION_COUNT
    and MISSION_REQUEST_LIST keep ``reply_timeout_s``: a duplicate of either resets MAVSDK's
    server.

    ``download_window``: at most this many MISSION_REQUEST_INT in flight during a download
    (1: one request at a time, the client before windowed downloads). Used only with the
    vehicles whose source shows it is safe (:data:`DOWNLOAD_WINDOW_MODES`: ArduPilot and the
    MAVSDK vehicle, not PX4); the window adapts to loss (halved on a loss, grown by one per
    window of items received in order); see :func:`_fetch_windowed`.

    ``session_settle_s``: after an upload that ended without its final ACK, how long the
    vehicle must have been silent on mission requests (each one answered, each one restarting
    the time) before its mission is downloaded for verification; None: the vehicle's own
    upload-session timeout plus a margin, by flavour (:data:`UPLOAD_SESSION_TIMEOUTS_S`,
    :func:`settle_upload_session`). Not used when the final ACK came (no wait added there).
    """

    reply_timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    final_ack_timeout_s: float = 5.0
    max_repeats: int = 10
    restarts: int = 2
    adaptive: bool = True
    min_retry_timeout_s: float = 0.05
    item_resends: int = 1
    item_resend_next: bool = True
    download_window: int = 32
    session_settle_s: float | None = None

    @classmethod
    def fast(cls) -> "TransferConfig":
        """Short timeouts for a loopback link (tests, the in-process simulator)."""
        return cls(reply_timeout_s=0.3, item_timeout_s=0.25, retries=5, final_ack_timeout_s=1.5)


class RetryTimer:
    """A retransmission timeout from measured round trips (Jacobson / Karels, RFC 6298).

    ``sample(rtt)`` feeds a round trip whose request went out once (Karn: a round with a
    retransmission is ambiguous and must not be sampled). :meth:`timeout` is
    ``srtt + max(4 rttvar, granularity)`` clamped to ``[floor_s, ceiling_s]``, doubled per
    retry (``attempt``) up to ``ceiling_s``; ``initial_s`` (clamped the same way) before the
    first sample.
    """

    __slots__ = ("srtt", "rttvar", "initial_s", "floor_s", "ceiling_s", "granularity_s", "samples",
                 "rto")

    def __init__(self, initial_s: float, floor_s: float, ceiling_s: float, granularity_s: float = 0.001):
        self.srtt: float | None = None
        self.rttvar = 0.0
        self.initial_s = float(initial_s)
        self.floor_s = float(floor_s)
        self.ceiling_s = max(float(ceiling_s), self.floor_s)
        self.granularity_s = float(granularity_s)
        self.samples = 0
        #: :meth:`timeout` of attempt 0, kept up to date (read on every round of a transfer)
        self.rto = min(max(self.initial_s, self.floor_s), self.ceiling_s)

    def sample(self, rtt_s: float) -> None:
        # plain comparisons, no min/max/abs calls: this runs inside the transfer loops
        r = rtt_s if rtt_s > 0.0 else 0.0
        srtt = self.srtt
        if srtt is None:
            srtt, var = r, r / 2
        else:
            d = srtt - r
            var = 0.75 * self.rttvar + 0.25 * (d if d >= 0.0 else -d)
            srtt = 0.875 * srtt + 0.125 * r
        self.srtt, self.rttvar = srtt, var
        self.samples += 1
        k = 4 * var
        rto = srtt + (k if k > self.granularity_s else self.granularity_s)
        if rto < self.floor_s:
            rto = self.floor_s
        self.rto = rto if rto < self.ceiling_s else self.ceiling_s

    def timeout(self, attempt: int = 0) -> float:
        return min(self.rto * (2 ** attempt), self.ceiling_s)


@dataclass(frozen=True)
class UploadResult:
    count: int
    acked: bool  # False: every item was sent but the final ACK never came (settle by verify)
    seconds: float
    items_sent: int  # including resends
    opaque_id: int | None = None
    resends: int = 0  # items re-sent unasked (the vehicle's next request was late)
    retry_timeout_s: float | None = None  # the RTT-based resend time at the end (adaptive)


@dataclass(frozen=True)
class DownloadResult:
    mission: Mission
    seconds: float
    opaque_id: int | None = None
    float_items: int = 0  # items that came as float MISSION_ITEM (less precise)
    re_requests: int = 0  # item requests sent again (lost request or lost item)
    retry_timeout_s: float | None = None  # the RTT-based re-request time at the end (adaptive)
    window: int = 1  # most requests in flight at once (1: one at a time)


# --- conversions --------------------------------------------------------------------------

def item_to_wire(it: MissionItem) -> dict:
    """MissionItem → MISSION_ITEM_INT fields (x, y as int32: :func:`~uavspline.mission.model.xy_scale`)."""
    s = xy_scale(it.frame, it.command)
    return dict(seq=int(it.seq), frame=int(it.frame), command=int(it.command),
                current=int(it.current), autocontinue=int(it.autocontinue),
                param1=float(it.param1), param2=float(it.param2), param3=float(it.param3),
                param4=float(it.param4), x=int(round(it.lat_deg * s)), y=int(round(it.lon_deg * s)),
                z=float(it.alt_m))


_WIRE_ITEM_NAMES = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
                    "param4", "x", "y", "z")


def _wire_tuple(it: MissionItem, seq: int) -> tuple:
    """:func:`item_to_wire` as a tuple in :data:`_WIRE_ITEM_NAMES` order, seq replaced."""
    s = xy_scale(it.frame, it.command)
    return (seq, int(it.frame), int(it.command), int(it.current), int(it.autocontinue),
            float(it.param1), float(it.param2), float(it.param3), float(it.param4),
            int(round(it.lat_deg * s)), int(round(it.lon_deg * s)), float(it.alt_m))


#: MISSION_ITEM_INT's fields in wire order (MAVLink 2 common.xml: the 4-byte fields first,
#: then the 2-byte, then the 1-byte ones) as :func:`_direct_item_packer` packs them; used only
#: when the installed dialect's generated class has exactly this order.
_ITEM_INT_WIRE_ORDER = ("param1", "param2", "param3", "param4", "x", "y", "z", "seq", "command",
                        "target_system", "target_component", "frame", "current", "autocontinue",
                        "mission_type")


def _direct_item_packer(spec, ts: int, tc: int, mission_type: int):
    """``pack(item, seq)``: the MISSION_ITEM_INT payload of ``item`` as seq ``seq`` — the same
    bytes as the tuple packer of :func:`_wire_tuple` (tested), without the intermediate tuple,
    its reordering and the star call (~1 µs of the ~3 µs an item takes; once per item, on
    the critical path of a loopback upload). None when the dialect's field order differs."""
    if spec.wire_names != _ITEM_INT_WIRE_ORDER:
        return None
    struct_pack = spec.unpacker.pack
    local, raw_xy = LOCAL_FRAMES, RAW_XY_COMMANDS

    def pack(it: MissionItem, seq: int) -> bytes:
        frame, command = int(it.frame), int(it.command)
        # xy_scale, inline: this runs once per item on a loopback upload's critical path
        s = 1.0 if command in raw_xy or frame == FRAME_MISSION else 1e4 if frame in local else 1e7
        raw = struct_pack(float(it.param1), float(it.param2), float(it.param3), float(it.param4),
                          int(round(it.lat_deg * s)), int(round(it.lon_deg * s)), float(it.alt_m),
                          seq, command, ts, tc, frame, int(it.current), int(it.autocontinue),
                          mission_type)
        return raw.rstrip(b"\0") or raw[:1]
    return pack


_ITEM_FIELDS = tuple(f.name for f in dataclass_fields(MissionItem))
# A frozen dataclass's __init__ sets each field through object.__setattr__ (~6 µs an item);
# filling __dict__ gives the identical object, as long as the class has no __post_init__
# and no __slots__ (checked here; otherwise the constructor is used).
_FAST_ITEM = (not hasattr(MissionItem, "__post_init__") and not hasattr(MissionItem, "__slots__")
              and _ITEM_FIELDS == ("seq", "command", "frame", "current", "param1", "param2", "param3",
                                   "param4", "lat_deg", "lon_deg", "alt_m", "autocontinue"))


def item_from_msg(msg) -> MissionItem:
    """MISSION_ITEM_INT (or float MISSION_ITEM) → MissionItem."""
    s = xy_scale(msg.frame, msg.command)
    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = msg.x / s, msg.y / s
    else:
        lat, lon = float(msg.x), float(msg.y)
    values = (int(msg.seq), int(msg.command), int(msg.frame), int(msg.current), float(msg.param1),
              float(msg.param2), float(msg.param3), float(msg.param4), lat, lon, float(msg.z),
              int(msg.autocontinue))
    if not _FAST_ITEM:
        return MissionItem(*values)
    it = object.__new__(MissionItem)
    it.__dict__.update(zip(_ITEM_FIELDS, values))
    return it


def _item_maker(wire_names: tuple):
    """``make(values)``: the :class:`~uavspline.mission.MissionItem` of a MISSION_ITEM_INT's field
    values in ``wire_names`` order, the same as :func:`item_from_msg` of its message."""
    i = {n: wire_names.index(n) for n in ("seq", "command", "frame", "current", "param1", "param2",
                                          "param3", "param4", "x", "y", "z", "autocontinue")}
    i_seq, i_cmd, i_frame, i_cur, i_p1, i_p2, i_p3, i_p4, i_x, i_y, i_z, i_ac = i.values()
    local, raw_xy, fast, fields, new = LOCAL_FRAMES, RAW_XY_COMMANDS, _FAST_ITEM, _ITEM_FIELDS, object.__new__

    def make(v: tuple) -> MissionItem:
        frame = v[i_frame]
        s = 1.0 if v[i_cmd] in raw_xy or frame == FRAME_MISSION else 1e4 if frame in local else 1e7  # xy_scale
        values = (v[i_seq], v[i_cmd], frame, v[i_cur], v[i_p1], v[i_p2], v[i_p3], v[i_p4],
                  v[i_x] / s, v[i_y] / s, v[i_z], v[i_ac])
        if not fast:
            return MissionItem(*values)
        it = new(MissionItem)
        it.__dict__.update(zip(fields, values))
        return it
    return make


def opaque_id_of(msg) -> int | None:
    """The MAVLink 2 ``opaque_id`` extension of MISSION_COUNT / MISSION_ACK, or None if absent.

    Read from the raw frame when the installed pymavlink dialect does not decode it.
    """
    val = getattr(msg, "opaque_id", None)
    if val is not None:
        return int(val) or None
    try:
        buf = bytes(msg.get_msgbuf())
    except Exception:
        return None
    if len(buf) < 10 or buf[0] != 0xFD:
        return None
    payload = buf[10:10 + buf[1]]
    start = {"MISSION_COUNT": 5, "MISSION_ACK": 4}.get(msg.get_type())
    if start is None or len(payload) <= start:
        return None  # MAVLink 2 truncates trailing zeros: no bytes there means 0 / not sent
    raw = (payload[start:start + 4] + b"\0\0\0\0")[:4]
    val = int.from_bytes(raw, "little")
    return val or None


# --- the receive loop -----------------------------------------------------------------------

def _mission_type(msg) -> int:
    return int(getattr(msg, "mission_type", 0) or 0)


class _Stall(TransferError):
    """The vehicle went silent mid-transfer (restartable)."""


def _with_restarts(once, cfg: TransferConfig):
    """Run a transfer; after a stall start it over, ``cfg.restarts`` times at most."""
    first: _Stall | None = None
    for attempt in range(cfg.restarts + 1):
        try:
            return once()
        except _Stall as exc:
            first = first or exc
            last = exc
        except TransferError as exc:
            if first is None:
                raise
            raise TransferError(f"{first.message}; then, restarting: {exc.message}",
                                code=exc.code, seq=first.seq) from None
    raise TransferError(f"{first.message} ({cfg.restarts} restarts tried; last: {last.message})"
                        if cfg.restarts else first.message, code=None, seq=first.seq)


class _Rx:
    """Receives messages from the target addressed to us, until a deadline.

    Only messages *from* the target system and component (``link.target_system`` /
    ``target_component``) and addressed to us (target system 0 or ours, target component 0 or
    ours) count: with several vehicles on one link, another vehicle's MISSION_REQUEST_INT or
    MISSION_ITEM_INT for the same seq, addressed to the same ground-station id, must never be
    taken for an answer (``tests/test_target_system.py``).
    """

    def __init__(self, link, mission_type: int = MISSION_TYPE_MISSION):
        self.link = link
        self.mt = int(mission_type)  # messages of another mission type are not ours
        self.ts = int(link.target_system)
        self.tc = int(link.target_component)
        self.me = int(getattr(link, "source_system", None) or link.mav.srcSystem)
        self.my_comp = int(getattr(link.mav, "srcComponent", 0) or 0)
        # sees every message a transfer loop passes over (verify_mission: a vehicle request)
        self.watch = _WATCHERS.get(id(link))

    def drain(self) -> None:
        """Drop what is already queued (stale messages from an earlier transfer)."""
        discard = getattr(self.link, "discard_pending", None)
        if discard is not None:
            discard()
            return
        for _ in range(10000):
            if self.link.recv_match(blocking=False) is None:
                return

    def get(self, deadline: float, types: frozenset):
        recv, ts, tc, me, my_comp, mt = (self.link.recv_match, self.ts, self.tc, self.me, self.my_comp,
                                         self.mt)
        monotonic = time.monotonic
        watch = self.watch
        while True:
            left = deadline - monotonic()
            if left <= 0:
                return None
            msg = recv(blocking=True, timeout=left)
            if msg is None:
                continue
            try:
                if msg.get_type() not in types:
                    if watch is not None:
                        watch(msg)
                    continue
                if msg.get_srcSystem() != ts or msg.get_srcComponent() != tc:
                    continue  # another vehicle / component: not ours to answer
                if getattr(msg, "target_system", 0) not in (0, me):
                    continue  # the vehicle answers another ground station
                if my_comp and getattr(msg, "target_component", 0) not in (0, my_comp):
                    continue  # ... or another component of ours (same system id)
                if _mission_type(msg) != mt:
                    continue  # another mission type's transfer (fence / rally / mission): left alone
            except Exception:  # a malformed stray message must never crash a transfer
                continue
            return msg

    def up_getter(self) -> tuple[Callable[[float], tuple], Callable[[], None]]:
        """``(get, release)`` for the upload loop: ``get(deadline)`` gives ``(type, value, msg)``
        of the next message :meth:`get` would return for :data:`_UP_TYPES` — ``value`` is the
        seq of a request, the result code of an ACK, None for a COUNT — or
        ``(None, None, None)`` at the deadline; ``release()`` when the upload is over.

        On a UDP link (``link.raw_ok``) a MISSION_REQUEST_INT, the one message of every
        round, is read from the raw frame (:meth:`uavspline.mavlink.link.Link.frame_receiver`,
        :meth:`uavspline.mavlink.wire.FrameReader.unpacker`: CRC, source, target and mission type
        checked as :meth:`get` checks them) without building a message object; every other
        datagram, and a frame that fails a check, takes :meth:`get`'s path.
        """
        get = self.get
        if not self._raw_ok():
            def get_slow(deadline: float) -> tuple:
                msg = get(deadline, _UP_TYPES)
                return (None, None, None) if msg is None else _up_value(msg)
            return get_slow, lambda: None
        fast, release, names = self._raw_getter("MISSION_REQUEST_INT", _UP_TYPES)
        i_seq = names.index("seq")

        def get_up(deadline: float) -> tuple:
            got = fast(deadline)
            if got is None:
                return None, None, None
            v, msg = got
            return _up_value(msg) if v is None else ("MISSION_REQUEST_INT", v[i_seq], msg)
        return get_up, release

    def down_getter(self) -> tuple[Callable[[float], object], Callable[[], None], Callable | None]:
        """``(get, release, make_item)`` for the item phase of a download: ``get(deadline)``
        gives the next message :meth:`get` would return for :data:`_DOWN_TYPES`, None at the
        deadline; ``release()`` when the download is over.

        On a UDP link (``link.raw_ok``) a MISSION_ITEM_INT, the one message of every item, comes
        back as ``(seq, values)``, the tuple of its field values (CRC, source, target and mission type checked as
        :meth:`get` checks them; :meth:`uavspline.mavlink.wire.FrameReader.unpacker`) without building
        a message object, and ``make_item(values)`` turns it into the same
        :class:`~uavspline.mission.MissionItem` as :func:`item_from_msg` (tested); elsewhere
        ``make_item`` is None and every item is a message.
        """
        get = self.get
        if not self._raw_ok():
            return (lambda deadline: get(deadline, _DOWN_TYPES)), (lambda: None), None
        fast, release, names = self._raw_getter("MISSION_ITEM_INT", _DOWN_TYPES)
        i_seq = names.index("seq")

        def get_down(deadline: float):
            got = fast(deadline)
            if got is None:
                return None
            v, msg = got
            return msg if v is None else (v[i_seq], v)
        return get_down, release, _item_maker(names)

    def _raw_ok(self) -> bool:
        return getattr(self.link, "frame_reader", None) is not None and getattr(self.link, "raw_ok", False)

    def _raw_getter(self, name: str, types: frozenset) -> tuple[Callable, Callable[[], None], tuple]:
        """``(get, release, names)`` reading message ``name`` from raw UDP frames.

        ``get(deadline)`` gives ``(values, frame)`` for a frame of ``name`` from the target,
        addressed to us, of the mission type (CRC, source, target and mission type checked as
        :meth:`get` checks them), ``(None, msg)`` for any other message :meth:`get` would return
        for ``types``, and None at the deadline. ``names`` are the fields of ``values``.
        """
        link = self.link
        reader = link.frame_reader
        unpack, names = reader.unpacker(name, framed=True)  # checked by recv
        i_ts, i_tc, i_mt = (names.index(f) for f in ("target_system", "target_component", "mission_type"))
        recv, release = link.frame_receiver(frozenset({reader.specs[name].msgid}))
        decode = link.decode_datagram
        ts, tc, me, my_comp, mt = self.ts, self.tc, self.me, self.my_comp, self.mt
        accept = self._accept

        def get_fast(deadline: float):
            while True:
                msg = recv(deadline)
                if msg is None:
                    return None
                if type(msg) is bytes:
                    if msg[5] == ts and msg[6] == tc:
                        v = unpack(msg)
                        if v is not None:
                            target = v[i_ts]
                            if ((target == 0 or target == me)
                                    and (not my_comp or v[i_tc] == 0 or v[i_tc] == my_comp)
                                    and v[i_mt] == mt):
                                return v, msg
                            continue  # another ground station's / another mission type's
                    msg = decode(msg)  # another vehicle's, or a bad CRC: as recv_match would
                    if msg is None:
                        continue
                if accept(msg, types):
                    return None, msg
        return get_fast, release, names

    def _accept(self, msg, types: frozenset) -> bool:
        """:meth:`get`'s filter: a message of ``types`` from the target, addressed to us."""
        try:
            if msg.get_type() not in types:
                if self.watch is not None:
                    self.watch(msg)
                return False
            if msg.get_srcSystem() != self.ts or msg.get_srcComponent() != self.tc:
                return False
            if getattr(msg, "target_system", 0) not in (0, self.me):
                return False
            if self.my_comp and getattr(msg, "target_component", 0) not in (0, self.my_comp):
                return False
            return _mission_type(msg) == self.mt
        except Exception:  # a malformed stray message must never crash a transfer
            return False


def _up_value(msg) -> tuple:
    t = msg.get_type()
    if t == "MISSION_ACK":
        return t, int(msg.type), msg
    if t == "MISSION_COUNT":
        return t, None, msg
    return t, int(msg.seq), msg


#: id(link) -> a callable that :class:`_Rx` hands every message its transfer loop passes over
#: (set by :func:`verify_mission` for the time of its download).
_WATCHERS: dict[int, Callable] = {}

_UP_TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT"})
_DOWN_TYPES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"})


def _cancel(link, mission_type: int = MISSION_TYPE_MISSION) -> None:
    """Tell the vehicle we give up (MISSION_ACK OPERATION_CANCELLED), best effort."""
    try:
        link.mav.mission_ack_send(link.target_system, link.target_component,
                                  MAV_MISSION_OPERATION_CANCELLED, mission_type)
    except Exception:
        pass


def _ardupilot_wire_items(items):
    """``items`` with each location altitude replaced by the ``z`` that makes ArduPilot store
    its nearest centimetre (:func:`uavspline.mission.precision.ardupilot_wire_alt`; ArduPilot cuts
    ``float32(z) * 100`` toward zero, so sending ``cm / 100`` itself loses a centimetre in
    about 6 % of cases). Only the wire sees these values; verification compares centimetres."""
    out = list(items)
    loc = ARDUPILOT_LOCATION_COMMANDS
    for i, it in enumerate(out):
        if it.command in loc:
            z = ardupilot_wire_alt(it.alt_m)
            if z != it.alt_m:
                out[i] = MissionItem(**{**it.__dict__, "alt_m": z})
    return out


def _item_sender(link, items, ts: int, tc: int, mission_type: int = MISSION_TYPE_MISSION):
    """``(send(seq), prepare(seq))``: MISSION_ITEM_INT for item ``seq`` (renumbered to its
    position); ``prepare`` converts and packs it ahead of its request.

    Each item is converted and packed once and reused for resends; frames go
    out through :class:`uavspline.mavlink.wire.FrameWriter`, or pymavlink's ``mission_item_int_send``
    where that cannot frame them (signing, MAVLink 1)."""
    from uavspline.mavlink.wire import FrameWriter

    if getattr(link, "flavour", "generic") == "ardupilot":
        items = _ardupilot_wire_items(items)
    tx = FrameWriter.for_mav(link.mav)
    cache: dict[int, object] = {}

    def wire(seq: int) -> dict:
        w = item_to_wire(items[seq])
        w["seq"] = seq
        return w

    if tx is None:
        def prepare(seq: int) -> dict:
            w = cache.get(seq)
            if w is None:
                w = cache[seq] = wire(seq)
            return w

        def send(seq: int) -> None:
            link.mav.mission_item_int_send(ts, tc, **prepare(seq), mission_type=mission_type)
        return send, prepare

    pack = _direct_item_packer(tx.specs["MISSION_ITEM_INT"], ts, tc, mission_type)
    if pack is None:
        tuple_pack = tx.tuple_packer("MISSION_ITEM_INT", _WIRE_ITEM_NAMES,
                                     {"target_system": ts, "target_component": tc,
                                      "mission_type": mission_type})

        def pack(it: MissionItem, seq: int) -> bytes:
            return tuple_pack(_wire_tuple(it, seq))
    send_frame = tx.sender("MISSION_ITEM_INT")
    packed: list = [None] * len(items)

    def prepare_fast(seq: int) -> bytes:
        p = packed[seq]
        if p is None:
            p = packed[seq] = pack(items[seq], seq)
        return p

    def send_fast(seq: int) -> None:
        p = packed[seq]
        send_frame(p if p is not None else prepare_fast(seq))
    return send_fast, prepare_fast


class _Control:
    """The transfer's control messages to the target (MISSION_COUNT, MISSION_CLEAR_ALL,
    MISSION_REQUEST_LIST, MISSION_ACK), framed by :class:`uavspline.mavlink.wire.FrameWriter` where it
    can (~10 µs instead of pymavlink's ~40 µs; each one is on the critical path: the vehicle
    waits for it), else through pymavlink's ``*_send``."""

    __slots__ = ("count", "clear_all", "request_list", "ack")

    def __init__(self, link, ts: int, tc: int, mission_type: int = MISSION_TYPE_MISSION):
        from uavspline.mavlink.wire import FrameWriter

        mav = link.mav
        tx = FrameWriter.for_mav(mav)
        mt = int(mission_type)
        if tx is None:
            self.count = lambda n: mav.mission_count_send(ts, tc, n, mt)
            self.clear_all = lambda: mav.mission_clear_all_send(ts, tc, mt)
            self.request_list = lambda: mav.mission_request_list_send(ts, tc, mt)
            self.ack = lambda code: mav.mission_ack_send(ts, tc, code, mt)
            return
        to = {"target_system": ts, "target_component": tc, "mission_type": mt}
        send = tx.send_payload
        make_count = tx.payload_maker("MISSION_COUNT", to, "count")
        make_ack = tx.payload_maker("MISSION_ACK", to, "type")
        clear_all = tx.payload_maker("MISSION_CLEAR_ALL", to, "mission_type")(mt)
        request_list = tx.payload_maker("MISSION_REQUEST_LIST", to, "mission_type")(mt)
        self.count = lambda n: send("MISSION_COUNT", make_count(n))
        self.clear_all = lambda: send("MISSION_CLEAR_ALL", clear_all)
        self.request_list = lambda: send("MISSION_REQUEST_LIST", request_list)
        self.ack = lambda code: send("MISSION_ACK", make_ack(code))


#: _Control objects by MAVLink object, then by (target, the sending state they were built for):
#: building one costs ~40 µs (four payload makers), on the critical path of every transfer
#: (the vehicle waits for MISSION_COUNT / MISSION_REQUEST_LIST); a link reuses its own.
_CONTROLS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _control_for(link, ts: int, tc: int, mission_type: int = MISSION_TYPE_MISSION) -> _Control:
    mav = link.mav
    signing = getattr(mav, "signing", None)
    key = (ts, tc, mission_type, id(getattr(mav, "file", None)), getattr(signing, "sign_outgoing", None),
           id(getattr(mav, "send_callback", None)), getattr(mav, "WIRE_PROTOCOL_VERSION", None),
           getattr(mav, "srcSystem", None), getattr(mav, "srcComponent", None))
    try:
        per_mav = _CONTROLS.setdefault(mav, {})
    except TypeError:  # not weak-referenceable: build one each time
        return _Control(link, ts, tc, mission_type)
    ctl = per_mav.get(key)
    if ctl is None:
        if len(per_mav) > 8:
            per_mav.clear()
        ctl = per_mav[key] = _Control(link, ts, tc, mission_type)
    return ctl


def _request_sender(link, ts: int, tc: int, mission_type: int = MISSION_TYPE_MISSION):
    """``send(seq)``: MISSION_REQUEST_INT for ``seq`` (fast framing where possible)."""
    from uavspline.mavlink.wire import FrameWriter

    tx = FrameWriter.for_mav(link.mav)
    if tx is None:
        return lambda seq: link.mav.mission_request_int_send(ts, tc, seq, mission_type)
    make = tx.payload_maker("MISSION_REQUEST_INT", {"target_system": ts, "target_component": tc,
                                                    "mission_type": mission_type}, "seq")
    return lambda seq: tx.send_payload("MISSION_REQUEST_INT", make(seq))


# --- upload ---------------------------------------------------------------------------------

def upload_mission(link, mission: Mission, config: TransferConfig | None = None,
                   progress: Callable[[int, int], None] | None = None, *,
                   mission_type: int = MISSION_TYPE_MISSION) -> UploadResult:
    """Upload ``mission`` (every item, renumbered 0..n-1) to the vehicle.

    Parameters
    ----------
    link : see the module docstring
    mission : Mission
        With ArduPilot item 0 must be the home item (the vehicle rewrites it).
    config : TransferConfig
    progress : callable(done, total) or None
    mission_type : int
        MAV_MISSION_TYPE of the transfer (:data:`MISSION_TYPE_FENCE`: ``mission`` holds fence
        items, no home).

    Returns
    -------
    UploadResult
        ``acked`` is False when every item went out but the final ACK never came: the result
        is unknown until a download settles it.

    Raises
    ------
    TransferError
        Error ACK (with its code and the seq last requested), no reply to MISSION_COUNT,
        vehicle silent mid-upload, protocol violations. The vehicle's mission is then in an
        unknown state (ArduPilot truncates on MISSION_COUNT), except where the message says
        "vehicle mission unchanged".
    """
    cfg = config or TransferConfig()
    return _with_restarts(lambda: _upload_once(link, mission, cfg, progress, mission_type), cfg)


def _upload_once(link, mission: Mission, config: TransferConfig | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 mission_type: int = MISSION_TYPE_MISSION) -> UploadResult:
    cfg = config or TransferConfig()
    items = mission.items
    n = len(items)
    t0 = time.monotonic()
    rx = _Rx(link, mission_type)
    ts, tc = rx.ts, rx.tc
    ctl = _control_for(link, ts, tc, mission_type)
    rx.drain()

    def send_count():
        if n == 0:
            # Clearing: MISSION_CLEAR_ALL, as QGC and MAVSDK do. (A MISSION_COUNT of 0 is valid
            # too, but wedges MAVSDK 4.1's MissionRawServer until it is destroyed.)
            ctl.clear_all()
        else:
            ctl.count(n)

    send_count()
    monotonic = time.monotonic
    t_count = monotonic()
    # built while the vehicle prepares its first request (~0.5 ms for MAVSDK's server)
    send_item, prepare_item = _item_sender(link, items, ts, tc, mission_type)
    if n:
        prepare_item(0)
    count_sends = 1
    served: set[int] = set()
    last_req: int | None = None
    repeats = 0
    silent = 0
    sent = 0
    # Resending the item just sent when the next request is late (see TransferConfig).
    item_resends = cfg.item_resends
    resend = cfg.adaptive and item_resends > 0
    resend_next = resend and cfg.item_resend_next
    timer = RetryTimer(cfg.reply_timeout_s, min(cfg.min_retry_timeout_s, cfg.reply_timeout_s),
                       cfg.reply_timeout_s)
    resends = 0
    resent_this = 0  # resends of item last_req
    resend_at: float | None = None
    t_item = 0.0  # when item last_req was sent
    clean = False  # item last_req went out once, for one request: its round trip is a sample
    deadline = t_count + cfg.reply_timeout_s
    get, release = rx.up_getter()
    try:
        while True:
            t, val, msg = get(deadline if resend_at is None or resend_at > deadline else resend_at)
            if t is None:
                now = monotonic()
                if resend_at is not None and now >= resend_at and now < deadline:
                    send_item(last_req)  # lost item, or lost request: either way harmless
                    sent += 1
                    resends += 1
                    nxt = last_req + 1
                    if resend_next and nxt < n - 1:
                        # ... and the next one: if the vehicle's request for it was lost, it is
                        # waiting for exactly this item; if our item was lost, it has asked for
                        # it by the time this arrives (it takes the resent one first). Never the
                        # last item (see above).
                        send_item(nxt)
                        sent += 1
                        resends += 1
                        if nxt not in served:
                            served.add(nxt)
                            if progress is not None:
                                progress(len(served), n)
                    resent_this += 1
                    clean = False
                    resend_at = (now + timer.timeout(resent_this) if resent_this < item_resends
                                 else None)
                    continue
                resend_at = None
                if last_req is None:  # no request yet: MISSION_COUNT may be lost
                    if count_sends > cfg.retries:
                        what = "MISSION_CLEAR_ALL" if n == 0 else "MISSION_COUNT"
                        raise TransferError(
                            f"no reply to {what} after {count_sends} tries "
                            f"({cfg.reply_timeout_s:g} s each); vehicle mission unchanged",
                            code=None, seq=None)
                    send_count()
                    count_sends += 1
                    deadline = time.monotonic() + cfg.reply_timeout_s
                    continue
                if len(served) == n:
                    # Final ACK lost (or very late): report, let verification settle it.
                    return UploadResult(n, False, time.monotonic() - t0, sent, None, resends,
                                        timer.timeout() if resend else None)
                silent += 1
                if silent > cfg.retries:
                    raise _Stall(
                        f"vehicle stopped requesting items: nothing for "
                        f"{silent * cfg.reply_timeout_s:g} s after seq {last_req} "
                        f"({len(served)}/{n} items sent)", code=None, seq=last_req)
                deadline = time.monotonic() + cfg.reply_timeout_s
                continue
            if t == "MISSION_COUNT":
                # The vehicle still runs a download whose final ACK it never got (MAVSDK resends
                # its COUNT until then and ignores our MISSION_COUNT meanwhile): close it.
                ctl.ack(MAV_MISSION_ACCEPTED)
                if last_req is None:
                    send_count()
                    count_sends += 1  # the COUNT -> first request round is ambiguous now
                continue
            if t == "MISSION_ACK":
                code = val
                if code == MAV_MISSION_ACCEPTED:
                    if len(served) == n:
                        return UploadResult(n, True, time.monotonic() - t0, sent, opaque_id_of(msg),
                                            resends, timer.timeout() if resend else None)
                    if last_req is None:
                        continue  # a stale ACCEPTED from an earlier transfer
                    missing = min(set(range(n)) - served)
                    raise TransferError(
                        f"protocol error: vehicle sent ACCEPTED after {len(served)} of {n} items "
                        f"(item {missing} never sent)", code=0, seq=missing)
                if last_req is not None and code in (MAV_MISSION_INVALID_SEQUENCE, MAV_MISSION_DENIED):
                    continue  # ArduPilot mid-upload INVALID_SEQUENCE / stale DENIED: it re-requests
                where = "on MISSION_COUNT" if last_req is None else f"at seq {last_req}"
                raise TransferError(f"upload rejected {where}: {result_message(code)}",
                                    code=code, seq=last_req)
            seq = val
            if seq < 0 or seq >= n:
                _cancel(link, mission_type)
                raise TransferError(f"protocol error: vehicle requested seq {seq} of a "
                                    f"{n}-item upload", code=None, seq=seq)
            if seq == last_req:
                repeats += 1
                if repeats > cfg.max_repeats:
                    _cancel(link, mission_type)
                    raise TransferError(f"vehicle requested seq {seq} {repeats + 1} times in a row",
                                        code=None, seq=seq)
            else:
                repeats = 0
                resent_this = 0
            first_answer = seq not in served
            prev_req = last_req
            last_req = seq
            send_item(seq)
            now = monotonic()  # one timestamp a round: deadline, RTT sample, resend time
            sent += 1
            silent = 0
            if first_answer:
                served.add(seq)
                if progress is not None:
                    progress(len(served), n)
            if resend:
                # RTT sample on the first 8 rounds, then every 8th (a sample costs ~1 µs of a
                # ~30 µs loopback round): item sent -> next request (+ the few µs of sending
                # this item); Karn: only when the item went out once, for one request
                # (``clean``), and this is the next seq
                if seq < 8 or not seq & 7:
                    if prev_req is None:
                        if count_sends == 1:
                            timer.sample(now - t_count)
                    elif clean and seq == prev_req + 1:
                        timer.sample(now - t_item)
                t_item = now
                clean = first_answer
                # never the last item: a finished upload answers a duplicate with an error
                if seq + 1 < n and resent_this < item_resends:
                    resend_at = now + (timer.timeout(resent_this) if resent_this else timer.rto)
                else:
                    resend_at = None
            deadline = now + (cfg.final_ack_timeout_s if len(served) == n else cfg.reply_timeout_s)
            if seq + 1 < n:
                prepare_item(seq + 1)  # the likely next request, packed while the vehicle works
    except KeyboardInterrupt:
        _cancel(link, mission_type)
        raise
    except TransferError as exc:
        if exc.code is None:
            _cancel(link, mission_type)
        raise
    finally:
        release()


#: How long each vehicle keeps an upload session open after the last item it received
#: (seconds), re-requesting meanwhile; after that it drops the session — and may keep what it
#: got. From the source and a measurement:
#:
#: * MAVSDK 4.1's server, the simulated vehicle (``src/mavsdk/core/
#:   mavlink_mission_transfer_server.cpp``, ``ReceiveIncomingMission::process_timeout`` /
#:   ``request_item``): re-requests every ``timeout_s`` (0.5 s, MAVSDK's default) and gives up
#:   after ``retries`` = 5 requests without an item: 2.5 s. Measured through the relay with the
#:   last item always dropped: 5 requests 0.50 s apart, then ``callback_and_reset(Timeout)``
#:   with the items received so far — and ``MissionRawServer`` KEEPS those (11 of 12 items
#:   held afterwards). Meanwhile it still serves downloads from its previous mission.
#: * ArduPilot (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``,
#:   ``MissionItemProtocol::update``; ``upload_timeout_ms = 8000`` in ``MissionItemProtocol.h``):
#:   re-requests every 1 s, cancels 8 s after the last item received (answers downloads with
#:   DENIED meanwhile).
#: * PX4 (``src/modules/mavlink/mavlink_mission.cpp``, ``MavlinkMissionManager::send``):
#:   re-requests every ``MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT`` (250-500 ms), aborts after
#:   ``MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT`` = 5 s without a message.
#: ``"generic"`` is the MAVSDK vehicle's flavour (it announces MAV_AUTOPILOT_GENERIC).
UPLOAD_SESSION_TIMEOUTS_S: dict[str, float] = {"generic": 2.5, "px4": 5.0, "ardupilot": 8.0}
#: added to those: scheduling jitter, a request in flight
SESSION_SETTLE_MARGIN_S = 0.5


def session_settle_time(config: TransferConfig, flavour: str) -> float:
    """``config.session_settle_s``, or the flavour's upload-session timeout plus a margin
    (an unknown flavour: the longest, ArduPilot's)."""
    if config.session_settle_s is not None:
        return max(0.0, float(config.session_settle_s))
    base = UPLOAD_SESSION_TIMEOUTS_S.get(flavour, max(UPLOAD_SESSION_TIMEOUTS_S.values()))
    return base + SESSION_SETTLE_MARGIN_S


def settle_upload_session(link, mission: Mission, config: TransferConfig | None = None) -> bool:
    """After an upload that ended without its final ACK: keep serving the vehicle until its
    upload session is surely over, so a verification download sees what it will keep.

    Every MISSION_REQUEST(_INT) from the vehicle is answered with that item of ``mission`` and
    restarts the wait; the wait ends when the vehicle was silent for
    :func:`session_settle_time` (longer than its own session timeout after the last item we
    sent: :data:`UPLOAD_SESSION_TIMEOUTS_S`), or when its final ACK arrives. Why: MAVSDK's
    server, still in its receive session, serves downloads from its *previous* mission — the
    same one when a restore re-uploads it — and then keeps the partial upload when the session
    times out: a verification run meanwhile passes on a mission the vehicle is about to drop.

    Returns
    -------
    bool
        True when the vehicle's ACCEPTED final ACK came during the wait.
    """
    cfg = config or TransferConfig()
    settle = session_settle_time(cfg, getattr(link, "flavour", "generic"))
    items = mission.items
    n = len(items)
    rx = _Rx(link)
    send_item, _ = _item_sender(link, items, rx.ts, rx.tc)
    monotonic = time.monotonic
    t0 = monotonic()
    hard = t0 + 4 * settle + n * cfg.reply_timeout_s  # the vehicle asks for each item a bounded number of times
    quiet_until = t0 + settle
    while True:
        msg = rx.get(min(quiet_until, hard), _UP_TYPES)
        if msg is None:
            return False
        t, val, _ = _up_value(msg)
        if t == "MISSION_ACK":
            if val == MAV_MISSION_ACCEPTED:
                return True
            if val in (MAV_MISSION_INVALID_SEQUENCE, MAV_MISSION_DENIED):
                continue  # ArduPilot's answer to a duplicate item: the session goes on
            return False  # the vehicle closed the session itself (cancelled, error)
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= val < n:
            send_item(val)
            quiet_until = monotonic() + settle


# --- download -------------------------------------------------------------------------------

def download_mission(link, config: TransferConfig | None = None,
                     progress: Callable[[int, int], None] | None = None,
                     has_home: bool | None = None, *,
                     mission_type: int = MISSION_TYPE_MISSION) -> DownloadResult:
    """Download the vehicle's mission (or, with ``mission_type``, its fence or rally points).

    Parameters
    ----------
    link : see the module docstring
    config : TransferConfig
    progress : callable(done, total) or None
    has_home : bool or None
        Whether item 0 is home. Default from ``link.flavour``: ArduPilot yes, PX4 no, a
        generic vehicle when item 0 looks like a home (NAV_WAYPOINT in an absolute frame).
        Fence and rally items never have one.
    mission_type : int
        MAV_MISSION_TYPE (:data:`MISSION_TYPE_FENCE`: the fence items, MAV_CMD_NAV_FENCE_*).

    Raises
    ------
    TransferError
        No MISSION_COUNT after the retries, an item not received after the retries, or an
        error ACK from the vehicle.
    """
    cfg = config or TransferConfig()
    if mission_type != MISSION_TYPE_MISSION:
        has_home = False
    return _download(link, cfg, progress, has_home, mission_type=mission_type)


#: The flavours whose mission server may get several MISSION_REQUEST_INT in flight, and how a
#: lost item is asked for again: ``"selective"`` (that seq alone) or ``"go-back"`` (every seq
#: from the lowest missing one, in order). Other flavours (PX4) get one request at a time.
#: Why, from the servers' source (see :func:`_fetch_windowed`):
#:
#: * ArduPilot (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``,
#:   ``MissionItemProtocol::handle_mission_request_int``, reached from
#:   ``GCS_MAVLINK::handle_mission_request_int`` in ``GCS_Common.cpp``) keeps no download
#:   state at all: every request is answered on its own from storage
#:   (``MissionItemProtocol_Waypoints::get_item``: ``read_cmd_from_storage(seq)``); only a
#:   seq >= the item count gets MAV_MISSION_ERROR (with a MISSION_COUNT), never sent by us, and
#:   an upload in progress gets DENIED whatever the window. Several requests in flight are
#:   several independent answers; a lost one is asked for alone.
#: * MAVSDK's server, which the simulated vehicle is (``src/mavsdk/core/
#:   mavlink_mission_transfer_server.cpp``, ``SendOutgoingMission::process_mission_request_int``)
#:   keeps ``_next_sequence``, the seq after the last item it sent: a request for exactly it is
#:   answered (and resets ``_retries_done``), one *ahead* of it is ignored ("sequence
#:   incorrect"), one *behind* it is answered and moves ``_next_sequence`` back to just after
#:   it (at most ``retries`` = 5 such re-sends in a row, then the server gives the download up).
#:   No error ACK in any case. So requests in order are all answered, in order; after a loss the
#:   client must ask again from the lowest missing seq *in order*, even for items it holds
#:   (go-back-N), which always answers and walks the server's pointer forward again. It
#:   announces MAV_AUTOPILOT_GENERIC (checked: ``autopilot=0`` in its heartbeat), flavour
#:   ``"generic"``. An unknown generic vehicle that rejects a windowed request with an error ACK
#:   or goes silent is served again from the start one request at a time (:func:`_download`).
#: * PX4 (``src/modules/mavlink/mavlink_mission.cpp``,
#:   ``MavlinkMissionManager::handle_mission_request_both``) accepts only ``_transfer_seq`` (the
#:   next) or ``_transfer_seq - 1`` (again); any other seq switches it to idle with
#:   MAV_MISSION_ERROR: one lost request in a window would abort the download. Not listed.
DOWNLOAD_WINDOW_MODES: dict[str, str] = {"ardupilot": "selective", "generic": "go-back"}


def download_window(config: TransferConfig, flavour: str) -> int:
    """Requests in flight a download of this flavour may use: ``config.download_window`` where
    :data:`DOWNLOAD_WINDOW_MODES` allows it, else 1."""
    return max(1, int(config.download_window)) if flavour in DOWNLOAD_WINDOW_MODES else 1


class _WindowRefused(_Stall):
    """An error ACK during a windowed download (a vehicle that does not take several requests in
    flight): the download starts again at once with one request at a time."""


def _download(link, cfg: TransferConfig, progress, has_home, on_item=None,
              mission_type: int = MISSION_TYPE_MISSION) -> DownloadResult:
    """:func:`_download_once` with restarts; after a refused window or a stall of a windowed
    download, every further attempt asks for one item at a time."""
    window = download_window(cfg, getattr(link, "flavour", "generic"))

    def once() -> DownloadResult:
        nonlocal window
        try:
            return _download_once(link, cfg, progress, has_home, on_item, window, mission_type)
        except _WindowRefused:
            window = 1
            return _download_once(link, cfg, progress, has_home, on_item, 1, mission_type)
        except _Stall:
            window = 1
            raise
    return _with_restarts(once, cfg)


#: Requests a windowed download starts with (then one more per item received in order, up to
#: ``download_window``, until the first loss; see :func:`_fetch_windowed`).
INITIAL_WINDOW = 4


def _fetch_windowed(get, send_request, ack, n: int, cfg: TransferConfig, timer: RetryTimer,
                    window: int, selective: bool, deliver) -> tuple[int, int]:
    """The item phase of a download with up to ``window`` MISSION_REQUEST_INT in flight.

    Requests go out in seq order while fewer than ``cwnd`` items from the lowest missing one
    (``base``) are outstanding; items are kept by seq (duplicates and out-of-order ones never
    taken twice) and handed to ``deliver`` in seq order. Loss (see :data:`DOWNLOAD_WINDOW_MODES`
    for the servers' rules): an item above ``base`` while ``base`` is missing means ``base`` was
    lost (loopback and radio links do not reorder), so it is asked for again at once, once per
    ``base``; no progress on ``base`` for the RTT-based time (as the one-at-a-time loop: doubled
    per attempt, ``retries`` attempts, the last one waits out the full patience) asks again too.
    ``selective``: ``base`` alone. Otherwise (go-back-N, MAVSDK) every seq from ``base`` in order,
    or from just after the last item received if that is lower: MAVSDK's pointer then sits there
    (a late duplicate request moved it back, or a request of the walk was lost) and a request
    ahead of it would be ignored. ``cwnd`` starts at :data:`INITIAL_WINDOW` and grows by one per
    item received in order (slow start) up to ``window`` until the first loss; each loss halves it
    (not below 1), and from then each item received in order grows it by ``1/cwnd`` (one per window
    of items): on loopback it reaches ``window`` within a few dozen items, on a lossy radio it
    settles where the link's bandwidth-delay product is covered without making every loss cost a
    long queue of re-requests. Karn: only items requested once are RTT samples.

    ``get(deadline)``: the next message (:meth:`_Rx.down_getter`), a MISSION_ITEM_INT possibly as
    ``(seq, values)``; ``deliver`` gets what ``get`` gave for each item.

    Returns (re_requests, largest number of requests in flight).
    """
    monotonic = time.monotonic
    got: list = [None] * n
    sends = [0] * n  # requests sent per seq
    t_sent = [0.0] * n  # when seq was last requested
    t_first = [0.0] * n  # ... and first requested
    base = nxt = done = 0
    cwnd = float(min(window, INITIAL_WINDOW))
    slow_start = True  # +1 per item received in order until the first loss, then +1/cwnd
    most = 1
    attempt = 0  # re-requests of base without progress
    recover = -1  # base already asked for again because a later item came
    last_rx = -1  # seq of the last item received (new or duplicate)
    re_requests = 0
    adaptive = cfg.adaptive
    patience = (cfg.retries + 1) * cfg.item_timeout_s
    item_types = ("MISSION_ITEM_INT", "MISSION_ITEM")

    def request(seq: int) -> None:
        nonlocal re_requests
        send_request(seq)
        now = monotonic()
        k = sends[seq]
        if k:
            re_requests += 1
        else:
            t_first[seq] = now
        sends[seq] = k + 1
        t_sent[seq] = now

    while True:
        limit = base + int(cwnd)
        if limit > n:
            limit = n
        while nxt < limit:
            if not (selective and got[nxt] is not None):
                request(nxt)
            nxt += 1
        if nxt - base > most:
            most = nxt - base
        while done < base:  # after the requests: the vehicle works meanwhile
            deliver(got[done])
            done += 1
        if base == n:
            return re_requests, most
        if not adaptive:
            deadline = t_sent[base] + cfg.item_timeout_s
        elif attempt:
            deadline = t_sent[base] + timer.timeout(attempt)
            if attempt == cfg.retries:  # the last try waits out the full patience
                deadline = max(deadline, t_first[base] + patience)
        else:
            deadline = t_sent[base] + timer.rto
        msg = get(deadline)
        if msg is None:
            if monotonic() < deadline:
                continue
            attempt += 1
            if attempt > cfg.retries:
                raise _Stall(f"item {base} of {n} not received after {cfg.retries + 1} "
                             f"requests", code=None, seq=base)
            cwnd = max(1.0, cwnd / 2)
            slow_start = False
            recover = base
            if selective:
                request(base)
            else:
                nxt = min(base, last_rx + 1)
            continue
        if type(msg) is tuple:
            s = msg[0]
            t = "MISSION_ITEM_INT"
        else:
            t = msg.get_type()
            s = int(msg.seq) if t in item_types else -1
        if t in item_types:
            if s < 0 or s >= n:
                continue
            last_rx = s
            if got[s] is not None:
                continue  # a duplicate, or an answer to a go-back request
            got[s] = msg
            if s == base:
                if sends[s] == 1 and adaptive and (s < 8 or not s & 7):
                    timer.sample(monotonic() - t_sent[s])  # requested once: unambiguous
                old = base
                base += 1
                while base < n and got[base] is not None:
                    base += 1
                attempt = 0
                if cwnd < window:
                    cwnd = min(float(window), cwnd + (base - old) / (1.0 if slow_start else cwnd))
                if base == n:
                    ack(MAV_MISSION_ACCEPTED)
            else:
                if sends[s] == 1 and adaptive and (s < 8 or not s & 7):
                    timer.sample(monotonic() - t_sent[s])
                if s > base and recover != base:
                    recover = base  # base was lost (request or item): ask again now, once
                    cwnd = max(1.0, cwnd / 2)
                    slow_start = False
                    if selective:
                        request(base)
                    else:
                        nxt = base
        elif t == "MISSION_ACK" and int(msg.type) != MAV_MISSION_ACCEPTED:
            raise _WindowRefused(f"download aborted by the vehicle at seq {base}: "
                                 f"{result_message(msg.type)}", code=int(msg.type), seq=base)


def _download_once(link, config: TransferConfig | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   has_home: bool | None = None,
                   on_item: Callable[[MissionItem], None] | None = None,
                   window: int | None = None,
                   mission_type: int = MISSION_TYPE_MISSION) -> DownloadResult:
    cfg = config or TransferConfig()
    flavour = getattr(link, "flavour", "generic")
    if window is None:
        window = download_window(cfg, flavour)
    t0 = time.monotonic()
    rx = _Rx(link, mission_type)
    ts, tc = rx.ts, rx.tc
    ctl = _control_for(link, ts, tc, mission_type)
    rx.drain()
    send_request = None
    try:
        count_msg = None
        monotonic = time.monotonic
        timer = RetryTimer(cfg.item_timeout_s, min(cfg.min_retry_timeout_s, cfg.item_timeout_s),
                           cfg.item_timeout_s)
        for attempt in range(cfg.retries + 1):
            ctl.request_list()
            t_list = monotonic()
            if send_request is None:  # built while the vehicle answers
                send_request = _request_sender(link, ts, tc, mission_type)
            deadline = t_list + cfg.reply_timeout_s
            while count_msg is None:
                msg = rx.get(deadline, _DOWN_TYPES)
                if msg is None:
                    break
                if msg.get_type() == "MISSION_COUNT":
                    count_msg = msg
                    if attempt == 0:  # Karn: only an unambiguous round trip is a sample
                        timer.sample(monotonic() - t_list)
                elif msg.get_type() == "MISSION_ACK" and int(msg.type) != MAV_MISSION_ACCEPTED:
                    raise TransferError(f"download refused: {result_message(msg.type)}",
                                        code=int(msg.type), seq=None)
            if count_msg is not None:
                break
        if count_msg is None:
            raise TransferError(f"no MISSION_COUNT from the vehicle after {cfg.retries + 1} "
                                f"MISSION_REQUEST_LIST ({cfg.reply_timeout_s:g} s each)")
        n = int(count_msg.count)
        opaque = opaque_id_of(count_msg)
        items: list[MissionItem] = []
        floats = 0
        re_requests = 0
        adaptive = cfg.adaptive
        # Per item the same patience as fixed timeouts: (retries + 1) x item_timeout_s.
        patience = (cfg.retries + 1) * cfg.item_timeout_s
        requested = -1  # the seq of the last MISSION_REQUEST_INT sent
        t_req = 0.0  # when it first went out
        item_timeout = cfg.item_timeout_s
        used = 1
        windowed = window > 1 and n > 1
        make_item = None

        def deliver(msg) -> None:
            """Keep the next item: a raw ``(seq, values)`` of the windowed loop, or a message."""
            nonlocal floats
            if type(msg) is tuple:
                item = make_item(msg[1])
            else:
                if msg.get_type() == "MISSION_ITEM":
                    floats += 1
                item = item_from_msg(msg)
            items.append(item)
            if on_item is not None:
                on_item(item)
            if progress is not None:
                progress(len(items), n)
        if windowed:
            get, release, make_item = rx.down_getter()
            try:
                re_requests, used = _fetch_windowed(get, send_request, ctl.ack, n, cfg, timer, window,
                                                    DOWNLOAD_WINDOW_MODES.get(flavour) == "selective",
                                                    deliver)
            finally:
                release()
        for seq in range(0 if windowed else n):
            got = None
            for attempt in range(cfg.retries + 1):
                if attempt or requested != seq:
                    send_request(seq)
                    now = monotonic()
                    if requested != seq:
                        t_req = now
                    else:
                        re_requests += 1
                    requested = seq
                else:
                    now = t_req  # asked for as soon as the previous item arrived
                if not adaptive:
                    deadline = now + item_timeout
                elif attempt:
                    deadline = now + timer.timeout(attempt)
                    if attempt == cfg.retries:  # the last try waits out the full patience
                        deadline = max(deadline, t_req + patience)
                else:
                    deadline = now + timer.rto
                while got is None:
                    msg = rx.get(deadline, _DOWN_TYPES)
                    if msg is None:
                        break
                    t = msg.get_type()
                    if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                        if int(msg.seq) == seq:
                            got = msg
                        # other seqs: duplicates / out of order, dropped (never duplicated)
                    elif t == "MISSION_ACK" and int(msg.type) != MAV_MISSION_ACCEPTED:
                        raise TransferError(f"download aborted by the vehicle at seq {seq}: "
                                            f"{result_message(msg.type)}", code=int(msg.type), seq=seq)
                if got is not None:
                    break
            if got is None:
                raise _Stall(f"item {seq} of {n} not received after {cfg.retries + 1} "
                             f"requests", code=None, seq=seq)
            # Still one request at a time (item seq+1 is asked for only now that item seq
            # arrived), but asked for before converting item seq: the vehicle works meanwhile.
            if seq + 1 < n:
                send_request(seq + 1)
                now = monotonic()
                if attempt == 0 and (seq < 8 or not seq & 7):  # requested once: unambiguous
                    timer.sample(now - t_req)  # (+ this send's µs); the first 8, then every 8th
                t_req = now
                requested = seq + 1
            else:
                ctl.ack(MAV_MISSION_ACCEPTED)
            deliver(got)
        if n == 0:
            ctl.ack(MAV_MISSION_ACCEPTED)
    except KeyboardInterrupt:
        _cancel(link, mission_type)
        raise
    except TransferError:
        _cancel(link, mission_type)
        raise
    if has_home is None:
        if flavour == "generic":  # no convention: the ground stations' rule for item 0
            from uavspline.mission.formats.wpl import is_home_like
            has_home = bool(items) and is_home_like(items[0])
        else:
            has_home = flavour == "ardupilot"
    if flavour == "ardupilot":  # its altitudes are whole centimetres: read them back as such
        items = [snap_ardupilot_readback(it) for it in items]
    mission = Mission(items=tuple(items), has_home=bool(has_home and n > 0),
                      meta={"source": "vehicle", "opaque_id": opaque, "mission_type": mission_type})
    return DownloadResult(mission, time.monotonic() - t0, opaque, floats, re_requests,
                          timer.timeout() if cfg.adaptive else None, used)


# --- verification ---------------------------------------------------------------------------

def _f32_equal(a: float, b: float) -> bool:
    fa, fb = np.float32(a), np.float32(b)
    return bool(fa == fb or (np.isnan(fa) and np.isnan(fb)))


def _same_frame(a: int, b: int) -> bool:
    from uavspline.mission.model import FRAME_ALT_REFERENCE
    if a == b:
        return True
    ra, rb = FRAME_ALT_REFERENCE.get(int(a)), FRAME_ALT_REFERENCE.get(int(b))
    return ra is not None and ra == rb


_ROW_FIELDS = operator.attrgetter("lat_deg", "lon_deg", "alt_m", "param1", "param2", "param3",
                                  "param4", "command", "autocontinue", "frame")
_ROW = struct.Struct("<7d3q")
_ROW_DTYPE = np.dtype([("f", "<f8", (7,)), ("k", "<i8", (3,))])
# Lookup tables by frame (0..255; other frames are out of range, handled apart): local frame?
# altitude-reference group (-1: none). Built once: np.isin and per-call tables cost ~0.3 ms,
# a third of a 100-item verification on loopback.
_LOCAL_LUT = np.zeros(256, dtype=bool)
_LOCAL_LUT[sorted(LOCAL_FRAMES)] = True
_RAW_XY_LUT = np.zeros(65536, dtype=bool)  # by command (uint16)
_RAW_XY_LUT[sorted(RAW_XY_COMMANDS)] = True
_LOCATION_LUT = np.zeros(max(ARDUPILOT_LOCATION_COMMANDS) + 1, dtype=bool)
_LOCATION_LUT[sorted(ARDUPILOT_LOCATION_COMMANDS)] = True
_REFS = sorted(set(FRAME_ALT_REFERENCE.values()))
_REF_LUT = np.full(256, -1)
for _f, _ref in FRAME_ALT_REFERENCE.items():
    _REF_LUT[_f] = _REFS.index(_ref)
del _f, _ref


def _rows_surely_equal(e_items, a_items, ardupilot: bool, raw: bytes | None = None) -> np.ndarray:
    """Vectorised pre-check of :func:`compare_missions`: True where an item pair has no
    difference under its rules; False means "let the item-by-item rules decide".

    Strict on purpose: every field compared (also those ArduPilot does not store, and non-NAV
    frames), so a True here implies an empty list from the detailed rules; rows with
    non-finite positions, or NaN radii for ArduPilot, are always left to them.

    ``raw``: the rows already packed (``_ROW`` of every expected item, then of every actual
    item), as :func:`verify_mission` builds them while the vehicle works.
    """
    n = len(e_items)
    if n == 0:
        return np.zeros(0, dtype=bool)
    if raw is None or len(raw) != 2 * n * _ROW.size:
        try:  # both missions in one buffer: one frombuffer, one pass of each numpy operation
            raw = b"".join(itertools.starmap(_ROW.pack, map(_ROW_FIELDS, itertools.chain(e_items, a_items))))
        except (struct.error, TypeError):  # a field of an odd type: the detailed rules decide
            return np.zeros(n, dtype=bool)
    rec = np.frombuffer(raw, dtype=_ROW_DTYPE)
    f, k = rec["f"], rec["k"]
    frame = k[:, 2]
    in_range = (frame >= 0) & (frame < 256)
    idx = frame & 0xFF
    with np.errstate(invalid="ignore", over="ignore"):
        # xy_scale of each row (a command out of uint16's range: the detailed rules decide)
        cmd = k[:, 0]
        cmd_ok = (cmd >= 0) & (cmd < _RAW_XY_LUT.size)
        raw_xy = _RAW_XY_LUT[np.where(cmd_ok, cmd, 0)] | (frame == FRAME_MISSION)
        scale = np.where(raw_xy, 1.0, np.where(_LOCAL_LUT[idx] & in_range, 1e4, 1e7))
        xy = np.rint(f[:, :2] * scale[:, None])  # round half even, as round()
        xy_e, xy_a = xy[:n], xy[n:]
        ok = np.isfinite(xy).all(axis=1)
        ok = ok[:n] & ok[n:] & (xy_e == xy_a).all(axis=1)
        ok &= (k[:n, :2] == k[n:, :2]).all(axis=1) & cmd_ok[:n] & cmd_ok[n:]
        g = _REF_LUT[idx]
        ge, ga = g[:n], g[n:]
        ok &= (frame[:n] == frame[n:]) | ((ge == ga) & (ge >= 0) & in_range[:n] & in_range[n:])
        ev = f[:n, 2:]  # alt, param1..4
        if ardupilot:  # NAV_WAYPOINT radii compared as ArduPilot stores them
            ev = ev.copy()
            wp = k[:n, 0] == 16
            radii = ev[wp][:, 2:4]
            ok[wp] &= np.isfinite(radii).all(axis=1)
            t = np.trunc(np.nan_to_num(radii))
            ev[wp, 2:4] = np.where(t < 0, 255.0, np.minimum(t, 255.0))  # uint16, then MIN(255)
        av = f[n:, 2:]
        if ardupilot:  # location altitudes are held as whole centimetres: compare those
            loc = _LOCATION_LUT[np.clip(k[:n, 0], 0, _LOCATION_LUT.size - 1)] & (k[:n, 0] < _LOCATION_LUT.size)
            if loc.any():
                ev = ev.copy()
                av = av.copy()
                ev[loc, 0] = np.rint(ev[loc, 0] * 100.0)
                av[loc, 0] = np.rint(av[loc, 0] * 100.0)
                # beyond float32's exact integers (|cm| >= 2**24: 167 km) leave it to the rules
                ok[loc] &= np.abs(ev[loc, 0]) < 2.0 ** 24
        e32 = ev.astype(np.float32)
        a32 = av.astype(np.float32)
        ok &= ((e32 == a32) | (np.isnan(e32) & np.isnan(a32))).all(axis=1)
    return ok


def compare_missions(expected: Mission, actual: Mission, flavour: str = "generic") -> list[str]:
    """Item-by-item differences between what was sent and what the vehicle holds.

    Lat/lon compared as int 1e7 exactly; altitude and param1-4 to float32 precision;
    command and autocontinue exactly; frames by altitude reference (int and non-int variants
    agree). With ``flavour="ardupilot"`` item 0 (home, rewritten by the vehicle) is excluded,
    the frame of items ArduPilot stores without a Location (DO_* items, RETURN_TO_LAUNCH: it
    reads them back as frame 0) and the fields in :data:`ARDUPILOT_UNSTORED` are not compared,
    and NAV_WAYPOINT radii are compared as ArduPilot stores them (integers, <= 255 m).

    Returns
    -------
    list of str
        One line per difference; empty when the vehicle holds the mission.
    """
    diffs: list[str] = []
    e_items, a_items = list(expected.items), list(actual.items)
    if flavour == "ardupilot" and not e_items and len(a_items) == 1:
        return diffs  # a cleared ArduPilot mission still holds its home item
    if len(e_items) != len(a_items):
        diffs.append(f"item count: sent {len(e_items)}, vehicle has {len(a_items)}")
        return diffs
    return _compare(e_items, a_items, flavour)


def _compare(e_items: list, a_items: list, flavour: str, raw: bytes | None = None) -> list[str]:
    """:func:`compare_missions` for two item lists of equal length (``raw``: prebuilt rows)."""
    diffs: list[str] = []
    ap = flavour == "ardupilot"
    for i in np.flatnonzero(~_rows_surely_equal(e_items, a_items, ap, raw)).tolist():
        if not (ap and i == 0):
            diffs.extend(_item_diffs(i, e_items[i], a_items[i], ap))
    return diffs


def _item_diffs(i: int, e: MissionItem, a: MissionItem, ap: bool) -> list[str]:
    """The item-by-item rules of :func:`compare_missions` for one pair (``ap``: ArduPilot)."""
    diffs: list[str] = []
    we, wa = item_to_wire(e), item_to_wire(a)
    for f in ("command", "autocontinue", "x", "y"):
        if we[f] != wa[f]:
            diffs.append(f"item {i}: {f} sent {we[f]}, vehicle has {wa[f]}")
    # ArduPilot keeps no frame of its own: it reads one back from the Location of the commands
    # it stores with one (relative / terrain flags) and 0 for every other item (DO_*, and NAV
    # items without a position such as RETURN_TO_LAUNCH; measured in ArduPlane SITL)
    if not (ap and e.command not in ARDUPILOT_LOCATION_COMMANDS) and not _same_frame(we["frame"], wa["frame"]):
        diffs.append(f"item {i}: frame sent {we['frame']}, vehicle has {wa['frame']}")
    for f in ("param1", "param2", "param3", "param4", "z"):
        if ap and (e.command, f) in ARDUPILOT_UNSTORED:
            continue
        ev = we[f]
        if ap and f == "z" and e.command in ARDUPILOT_LOCATION_COMMANDS:
            # held as whole centimetres: the one it was sent (ardupilot_wire_alt), exactly
            if not (np.isfinite(ev) and np.isfinite(wa[f])) or alt_cm(ev) != alt_cm(wa[f]):
                diffs.append(f"item {i}: z sent {ev!r} m, vehicle holds {wa[f]!r} m "
                             f"(compared in whole centimetres)")
            continue
        if ap and (e.command, f) in ARDUPILOT_BYTE_FIELDS:
            ev = byte_field(ev)
        if not _f32_equal(ev, wa[f]):
            diffs.append(f"item {i}: {f} sent {we[f]!r}, vehicle has {wa[f]!r}")
    return diffs


def verify_mission(link, expected: Mission, config: TransferConfig | None = None,
                   progress: Callable[[int, int], None] | None = None) -> DownloadResult:
    """Download the vehicle's mission and compare it with ``expected``.

    Raises
    ------
    TransferError
        The download failed, or the vehicle's mission differs (message lists the first
        differences).
    VerificationInconclusive
        A MISSION_REQUEST(_INT) from the vehicle came during the download: its upload session
        is still open and what it served may not be what it keeps (MAVSDK serves its previous
        mission meanwhile: :func:`settle_upload_session`). Never a pass.
    """
    flavour = getattr(link, "flavour", "generic")
    cfg = config or TransferConfig()
    e_items = list(expected.items)
    n_e = len(e_items)
    rows_e: list[bytes] = []
    rows_a: list[bytes] = []
    pack, fields = _ROW.pack, _ROW_FIELDS
    bad = []

    def on_item(item: MissionItem) -> None:
        # The compare's rows, packed as each item arrives: the next item is already asked
        # for, so this runs while the vehicle works instead of after the last item.
        if item.seq == 0:  # (re)started download
            rows_e.clear()
            rows_a.clear()
        i = len(rows_a)
        try:
            rows_a.append(pack(*fields(item)))
            if i < n_e:
                rows_e.append(pack(*fields(e_items[i])))
        except (struct.error, TypeError):  # an odd field type: compare_missions packs and decides
            bad.append(i)
            rows_a.append(b"")

    requests: list[int] = []  # the vehicle's MISSION_REQUEST(_INT) seen during the download
    ts, tc = int(link.target_system), int(link.target_component)

    def watch(msg) -> None:
        if (msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")
                and msg.get_srcSystem() == ts and msg.get_srcComponent() == tc
                and _mission_type(msg) == MISSION_TYPE_MISSION):
            requests.append(int(msg.seq))

    _WATCHERS[id(link)] = watch
    try:
        res = _download(link, cfg, progress, expected.has_home, on_item)
    finally:
        _WATCHERS.pop(id(link), None)
    if requests:
        raise VerificationInconclusive(
            f"verification inconclusive: the vehicle requested item {requests[-1]} during the "
            f"download, so it still runs an upload session and may replace what it served")
    a_items = list(res.mission.items)
    if flavour == "ardupilot" and not e_items and len(a_items) == 1 or len(e_items) != len(a_items):
        diffs = compare_missions(expected, res.mission, flavour)
    else:
        raw = None
        if not bad and len(rows_e) == n_e and len(rows_a) == n_e:
            raw = b"".join(rows_e) + b"".join(rows_a)
        diffs = _compare(e_items, a_items, flavour, raw)
    if diffs:
        more = f" (+{len(diffs) - 3} more)" if len(diffs) > 3 else ""
        raise VerificationError("verification failed: " + "; ".join(diffs[:3]) + more,
                                diffs=diffs)
    return res


class VerificationError(TransferError):
    """The vehicle's mission, downloaded after an upload, differs from what was sent."""

    def __init__(self, message: str, diffs: list[str] | None = None):
        super().__init__(message, code=None, seq=None)
        self.diffs = list(diffs or [])


class VerificationInconclusive(TransferError):
    """The vehicle was still in an upload session during the verification download."""

    def __init__(self, message: str):
        super().__init__(message, code=None, seq=None)


def download_fence(link, config: TransferConfig | None = None):
    """The vehicle's fence: its MAV_MISSION_TYPE_FENCE items downloaded and read
    (:class:`uavspline.mission.fence.Geofence`).

    Raises
    ------
    TransferError
        The vehicle does not answer or refuses the fence download.
    MissionFormatError
        Items that are not a valid fence (see :func:`uavspline.mission.fence.fence_from_items`).
    """
    from uavspline.mission.fence import fence_from_items

    got = download_mission(link, config, mission_type=MISSION_TYPE_FENCE)
    return fence_from_items(got.mission.items)
