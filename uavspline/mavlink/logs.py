"""Read telemetry logs: MAVLink ``.tlog`` files and ArduPilot DataFlash ``.bin`` files.

A ``.tlog`` is a sequence of records, each an 8-byte big-endian timestamp (microseconds since
1970, the ground side's wall clock when the frame was seen) followed by one raw MAVLink 1 or 2
frame. It holds both directions of the link.

:func:`read_tlog` walks that framing itself and decodes only the message types scoring needs,
straight into numpy arrays, using pymavlink's dialect definitions (field layout, CRC extra) and
a vectorised X.25 CRC check. This is about an order of magnitude faster than pymavlink's
``recv_match`` loop, which builds one Python object per message of every type. Frames whose
CRC fails are dropped; bytes that do not frame are skipped by resynchronising on the next frame
with a valid CRC; a truncated tail is reported. Nothing in here hangs or raises on bad bytes:
what was readable is returned with a :class:`ReadReport` saying where reading stopped.

Flight time: every record carries ``t_s``, seconds since the autopilot booted, from the
messages' own ``time_boot_ms``. Messages that carry no time field (NAV_CONTROLLER_OUTPUT,
MISSION_CURRENT, STATUSTEXT, ...) get it by interpolating the wall-clock stamps against the
timed messages around them: SITL logs can run many times faster than the wall clock, so the
tlog stamps themselves are not flight time.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from uavspline.errors import InputError
from uavspline.mission.model import Mission, MissionItem, xy_scale

#: System id of the ground side in the logs uavspline reads (QGC, MAVProxy and pymavlink default).
GCS_SYSID = 255

# MAVLink message ids (common.xml).
_ID = {
    "HEARTBEAT": 0,
    "PARAM_VALUE": 22,
    "ATTITUDE": 30,
    "GLOBAL_POSITION_INT": 33,
    "MISSION_ITEM": 39,
    "MISSION_REQUEST": 40,
    "MISSION_CURRENT": 42,
    "MISSION_COUNT": 44,
    "MISSION_ITEM_REACHED": 46,
    "MISSION_ACK": 47,
    "MISSION_REQUEST_INT": 51,
    "NAV_CONTROLLER_OUTPUT": 62,
    "MISSION_ITEM_INT": 73,
    "STATUSTEXT": 253,
}
_WANTED = frozenset(_ID.values())
#: Positions within this many 1e-7 degrees (0.01 deg, about 1 km) of lat/lon 0/0 are pre-fix.
_NULL_ISLAND_E7 = 100_000
#: MAV_MISSION_INVALID_SEQUENCE: ArduPilot sends it for an out-of-order item and carries on.
_ACK_INVALID_SEQUENCE = 13
#: HEARTBEAT.type of a ground station, HEARTBEAT.autopilot of a component that is no autopilot.
_MAV_TYPE_GCS = 6
_MAV_AUTOPILOT_INVALID = 8


# --------------------------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------------------------

def _ro(a, dtype=np.float64) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Track:
    """The flown track (GLOBAL_POSITION_INT with a GPS fix; DataFlash POS).

    All arrays have shape (n,), sorted by ``t_s``.

    Attributes
    ----------
    t_s : flight time, seconds since boot.
    lat_deg, lon_deg : position.
    alt_m : altitude above mean sea level.
    rel_alt_m : altitude above home.
    vn_m_s, ve_m_s, vd_m_s : ground velocity north / east / down (NaN where the log has none).
    """

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    rel_alt_m: np.ndarray
    vn_m_s: np.ndarray
    ve_m_s: np.ndarray
    vd_m_s: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True, eq=False)
class Attitude:
    """ATTITUDE (DataFlash ATT): Euler angles in radians, shape (n,)."""

    t_s: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True, eq=False)
class NavOutput:
    """NAV_CONTROLLER_OUTPUT: what the guidance asked for, shape (n,).

    ``t_s`` is interpolated from the wall clock (the message has no time field).
    """

    t_s: np.ndarray
    nav_roll_deg: np.ndarray
    nav_pitch_deg: np.ndarray
    nav_bearing_deg: np.ndarray
    target_bearing_deg: np.ndarray
    wp_dist_m: np.ndarray
    alt_error_m: np.ndarray
    aspd_error_m_s: np.ndarray
    xtrack_error_m: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True, eq=False)
class MissionProgress:
    """MISSION_CURRENT and MISSION_ITEM_REACHED, each as (time, seq) arrays.

    ``current_total`` is MISSION_CURRENT's ``total`` (the number of items the vehicle holds,
    home excluded on ArduPilot; 0 where the vehicle does not fill it in), shape of
    ``current_seq``, or empty when the source has none.
    """

    current_t_s: np.ndarray
    current_seq: np.ndarray
    reached_t_s: np.ndarray
    reached_seq: np.ndarray
    current_total: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0), np.int64))
    #: where ``current_*`` comes from: ``"MISSION_CURRENT"`` (tlog) or ``"MISE"`` (DataFlash)
    source: str = "MISSION_CURRENT"


@dataclass(frozen=True, eq=False)
class ModeHistory:
    """The vehicle's flight mode over time, shape (n,).

    From a tlog: its HEARTBEATs (the autopilot component), samples about once a second, ``t_s``
    placed on the flight clock (HEARTBEAT has no time field). From DataFlash: its MODE
    messages, one per change (``changes`` True: a mode holds until the next entry).
    ``custom_mode`` is the autopilot's own mode number (ArduPlane: 10 AUTO, 11 RTL, 12 LOITER,
    ...); ``armed`` from the base mode's safety-armed bit (DataFlash: the last ARM message).
    """

    t_s: np.ndarray
    custom_mode: np.ndarray
    armed: np.ndarray
    sysid: int | None = None
    changes: bool = False

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class StatusText:
    """One STATUSTEXT (chunked texts joined)."""

    t_s: float
    sysid: int
    severity: int
    text: str


@dataclass(frozen=True)
class ParamValue:
    """One parameter value as seen in the log (PARAM_VALUE from the vehicle, DataFlash PARM)."""

    t_s: float
    name: str
    value: float


@dataclass(frozen=True)
class MissionTransfer:
    """One mission transfer seen on the link.

    Attributes
    ----------
    direction : ``"upload"`` (ground side sends MISSION_COUNT and the items) or ``"download"``.
    t_s : flight time of the MISSION_COUNT.
    count : the announced number of items.
    mission : the items as a Mission when every seq 0..count-1 was seen, else None.
    result : MAV_MISSION_RESULT of the closing MISSION_ACK (0 = accepted), None when none came.
    missing_seqs : the seqs never seen (empty when complete).
    received : the items that were seen, by seq (all of them when complete).
    interim_acks : non-final MISSION_ACK codes seen during the transfer (13, INVALID_SEQUENCE:
        ArduPilot's answer to an out-of-order item, after which it asks again).
    sender_sysid : system id of the side that sent MISSION_COUNT and the items (the ground
        system for an upload, the vehicle for a download); None when not known.
    t_end_s : flight time of the closing MISSION_ACK (or of the last message of the transfer
        when none came); NaN when not known.
    """

    direction: str
    t_s: float
    count: int
    mission: Mission | None
    result: int | None
    missing_seqs: tuple[int, ...] = ()
    interim_acks: tuple[int, ...] = ()
    received: tuple[MissionItem, ...] = ()
    sender_sysid: int | None = None
    t_end_s: float = float("nan")

    @property
    def complete(self) -> bool:
        return self.mission is not None

    @property
    def accepted(self) -> bool:
        return self.mission is not None and self.result == 0


@dataclass(frozen=True)
class ReadReport:
    """How reading went.

    Attributes
    ----------
    path : the file.
    bytes_total : file size.
    frames : records framed (all message types).
    decoded : messages decoded (the types scoring needs).
    bad_crc : decoded-type frames dropped because their CRC failed.
    skipped : list of (offset, nbytes) byte ranges that did not frame and were skipped.
    stopped_at : byte offset where reading stopped early (truncated record), None when the whole
        file was read.
    """

    path: str
    bytes_total: int
    frames: int
    decoded: int
    bad_crc: int = 0
    skipped: tuple[tuple[int, int], ...] = ()
    stopped_at: int | None = None

    @property
    def clean(self) -> bool:
        return self.bad_crc == 0 and not self.skipped and self.stopped_at is None

    def describe(self) -> str:
        """One line: what was read and, if anything went wrong, where."""
        parts = [f"{self.path}: {self.frames} frames, {self.decoded} decoded"]
        if self.bad_crc:
            parts.append(f"{self.bad_crc} dropped (bad CRC)")
        if self.skipped:
            n = sum(k for _, k in self.skipped)
            first = self.skipped[0][0]
            parts.append(f"{n} unreadable bytes skipped in {len(self.skipped)} place(s), "
                         f"first at byte {first}")
        if self.stopped_at is not None:
            parts.append(f"truncated: stopped at byte {self.stopped_at} of {self.bytes_total}")
        return "; ".join(parts)


@dataclass(frozen=True, eq=False)
class FlightLog:
    """Everything uavspline takes from one telemetry log."""

    path: str
    track: Track
    attitude: Attitude
    nav: NavOutput
    progress: MissionProgress
    statustexts: tuple[StatusText, ...]
    param_history: tuple[ParamValue, ...]
    transfers: tuple[MissionTransfer, ...]
    report: ReadReport
    params: Mapping[str, float] = field(default_factory=dict)
    modes: ModeHistory | None = None
    vehicle_sysid: int | None = None

    @property
    def uploads(self) -> tuple[MissionTransfer, ...]:
        return tuple(t for t in self.transfers if t.direction == "upload")

    @property
    def downloads(self) -> tuple[MissionTransfer, ...]:
        return tuple(t for t in self.transfers if t.direction == "download")

    @property
    def missions(self) -> tuple[Mission, ...]:
        """Every complete mission seen, in log order."""
        return tuple(t.mission for t in self.transfers if t.mission is not None)

    def accepted_mission(self) -> Mission | None:
        """The mission the vehicle flew: the last upload it accepted.

        Falls back to the last complete download (a log that only read the mission back),
        then to the last complete transfer of any kind.
        """
        for pick in (lambda t: t.direction == "upload" and t.accepted,
                     lambda t: t.direction == "download" and t.complete,
                     lambda t: t.complete):
            found = [t for t in self.transfers if pick(t)]
            if found:
                return found[-1].mission
        return None


# --------------------------------------------------------------------------------------------
# MAVLink layout from pymavlink's dialect
# --------------------------------------------------------------------------------------------

_STRUCT_TO_NP = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4",
                 "Q": "<u8", "q": "<i8", "f": "<f4", "d": "<f8"}
_LAYOUT_CACHE: dict[int, tuple[np.dtype, int, int]] = {}


def _dialect():
    from pymavlink.dialects.v20 import ardupilotmega  # ArduPilot's superset of common.xml

    return ardupilotmega


def _layout(msgid: int) -> tuple[np.dtype, int, int] | None:
    """(numpy dtype of the wire payload, payload size, crc_extra) for a message id."""
    if msgid in _LAYOUT_CACHE:
        return _LAYOUT_CACHE[msgid]
    cls = _dialect().mavlink_map.get(msgid)
    if cls is None:
        return None
    fmt = cls.unpacker.format.lstrip("<")
    fields = []
    for name, (count, code) in zip(cls.ordered_fieldnames, re.findall(r"(\d*)([a-zA-Z])", fmt)):
        n = int(count) if count else 1
        if code == "s":
            fields.append((name, f"S{n}"))
        elif n > 1:
            fields.append((name, _STRUCT_TO_NP[code], (n,)))
        else:
            fields.append((name, _STRUCT_TO_NP[code]))
    dt = np.dtype(fields)
    if dt.itemsize != cls.unpacker.size:  # pragma: no cover - a dialect we do not understand
        return None
    out = (dt, dt.itemsize, int(cls.crc_extra))
    _LAYOUT_CACHE[msgid] = out
    return out


def _x25_rows(rows: np.ndarray, crc_extra: int) -> np.ndarray:
    """X.25 (CRC-16/MCRF4XX) of each row of a uint8 matrix, then of ``crc_extra``; vectorised."""
    crc = np.full(rows.shape[0], 0xFFFF, dtype=np.uint32)
    for j in range(rows.shape[1] + 1):
        b = rows[:, j].astype(np.uint32) if j < rows.shape[1] else np.uint32(crc_extra)
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _x25(buf: bytes, crc_extra: int) -> int:
    crc = 0xFFFF
    for b in bytes(buf) + bytes([crc_extra]):
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _frame_at(data: bytes, i: int, n: int):
    """Frame geometry of the record at ``i``: (frame_len, msgid, hdr_len, payload_len) or None
    when the magic byte is wrong; ``"short"`` when the record runs past the end of the data."""
    if i + 10 > n:
        return "short"
    magic = data[i + 8]
    if magic == 0xFD:
        if i + 18 > n:
            return "short"
        plen = data[i + 9]
        flen = 12 + plen + (13 if data[i + 10] & 1 else 0)
        msgid = data[i + 15] | (data[i + 16] << 8) | (data[i + 17] << 16)
        hdr = 10
    elif magic == 0xFE:
        if i + 14 > n:
            return "short"
        plen = data[i + 9]
        flen = 8 + plen
        msgid = data[i + 13]
        hdr = 6
    else:
        return None
    if i + 8 + flen > n:
        return "short"
    return flen, msgid, hdr, plen


def _crc_ok_at(data: bytes, i: int, geom) -> bool:
    flen, msgid, hdr, plen = geom
    lay = _layout(msgid)
    if lay is None:
        return False
    start = i + 9
    end = i + 8 + hdr + plen
    got = data[end] | (data[end + 1] << 8)
    return _x25(data[start:end], lay[2]) == got


def _candidates(data: bytes):
    """Every offset where a record could start (a magic byte 8 bytes in) whose frame fits in
    the data, with the frame's end, message id, header and payload length. Vectorised."""
    buf = np.frombuffer(data, dtype=np.uint8)
    n = buf.size
    if n < 18:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z, z, z
    m = buf[8:]
    c2 = np.flatnonzero(m == 0xFD)
    c2 = c2[c2 + 18 <= n]
    c1 = np.flatnonzero(m == 0xFE)
    c1 = c1[c1 + 14 <= n]
    pl2 = buf[c2 + 9].astype(np.int64)
    end2 = c2 + 8 + 12 + pl2 + 13 * (buf[c2 + 10] & 1).astype(np.int64)
    id2 = (buf[c2 + 15].astype(np.int64) | (buf[c2 + 16].astype(np.int64) << 8)
           | (buf[c2 + 17].astype(np.int64) << 16))
    pl1 = buf[c1 + 9].astype(np.int64)
    end1 = c1 + 8 + 8 + pl1
    id1 = buf[c1 + 13].astype(np.int64)
    c = np.concatenate([c2, c1]).astype(np.int64)
    e = np.concatenate([end2, end1])
    ids = np.concatenate([id2, id1])
    hdr = np.concatenate([np.full(c2.size, 10, np.int64), np.full(c1.size, 6, np.int64)])
    pl = np.concatenate([pl2, pl1])
    ok = e <= n
    o = np.argsort(c[ok], kind="stable")
    return c[ok][o], e[ok][o], ids[ok][o], hdr[ok][o], pl[ok][o]


def _scan(data: bytes):
    """Frame the whole buffer. Returns arrays (offset, msgid, hdr_len, payload_len), the skipped
    byte ranges, and the offset where a truncated tail starts (or None).

    The common case (records back to back) follows a precomputed offset -> next-offset map;
    only where that chain breaks does the slow path resynchronise byte by byte.
    """
    n = len(data)
    cand, cend, cid, chdr, cpl = _candidates(data)
    nxt = dict(zip(cand.tolist(), cend.tolist()))
    offs: list[int] = []
    skipped: list[tuple[int, int]] = []
    stopped = None
    i = 0
    get = nxt.get
    append = offs.append
    while i < n:
        j = get(i)
        if j is not None:
            append(i)
            i = j
            continue
        # Resynchronise: the next record whose frame checks out (magic, length, CRC). Start
        # just after the previous record: a corrupt length byte there may have swallowed the
        # real start of the next one.
        g = _frame_at(data, i, n)
        prev = offs[-1] if offs else -1
        j = _resync(data, prev + 1, n)
        if j is None:
            if g != "short":
                skipped.append((i, n - i))  # garbage up to the end
            stopped = i
            break
        if offs and j < i:
            # the previous "record" overlapped a real one: its length byte was garbage
            offs.pop()
            start_bad = prev
        else:
            start_bad = i
        skipped.append((start_bad, j - start_bad))
        i = j
    o = np.asarray(offs, dtype=np.int64)
    k = np.searchsorted(cand, o)
    return o, cid[k], chdr[k], cpl[k], skipped, stopped


def _resync(data: bytes, start: int, n: int) -> int | None:
    """Offset of the next record start at or after ``start`` whose frame has a valid CRC."""
    pos = start
    while True:
        cands = [k for k in (data.find(b"\xfd", pos + 8), data.find(b"\xfe", pos + 8)) if k >= 0]
        if not cands:
            return None
        k = min(cands)
        j = k - 8
        g = _frame_at(data, j, n)
        if g is not None and g != "short" and _crc_ok_at(data, j, g):
            return j
        pos = j + 1


# --------------------------------------------------------------------------------------------
# decoding
# --------------------------------------------------------------------------------------------

class _Decoded:
    """Decoded columns of one message type: ``rec`` (structured array), ``wall_s``, ``sysid``,
    ``compid``, ``order`` (index of each message in the file's frame order)."""

    def __init__(self, rec, wall_s, sysid, order, compid=None):
        self.rec = rec
        self.wall_s = wall_s
        self.sysid = sysid
        self.order = order
        self.compid = compid if compid is not None else np.zeros_like(sysid)

    def where(self, mask) -> "_Decoded":
        return _Decoded(self.rec[mask], self.wall_s[mask], self.sysid[mask], self.order[mask],
                        self.compid[mask])

    def __len__(self):
        return int(self.rec.shape[0])


def _decode_all(data: bytes, offs, ids, hdrs, plens, wanted) -> tuple[dict[int, _Decoded], int]:
    buf = np.frombuffer(data, dtype=np.uint8)
    out: dict[int, _Decoded] = {}
    bad = 0
    for msgid in wanted:
        lay = _layout(msgid)
        sel = np.flatnonzero(ids == msgid)
        if lay is None or sel.size == 0:
            continue
        dt, size, extra = lay
        recs, walls, sysids, compids, orders = [], [], [], [], []
        # MAVLink 2 trims trailing zero bytes, so one message id comes in several lengths;
        # group by (header length, payload length) to keep every step a dense matrix op.
        keys = hdrs[sel] * 1024 + plens[sel]
        for key in np.unique(keys):
            g = sel[keys == key]
            hdr, plen = int(key // 1024), int(key % 1024)
            o = offs[g]
            crc_cols = o[:, None] + 9 + np.arange(hdr - 1 + plen)[None, :]
            crc_bytes = buf[crc_cols]
            end = o + 8 + hdr + plen
            got = buf[end].astype(np.uint32) | (buf[end + 1].astype(np.uint32) << 8)
            ok = _x25_rows(crc_bytes, extra) == got
            bad += int((~ok).sum())
            o = o[ok]
            g = g[ok]
            if o.size == 0:
                continue
            payload = np.zeros((o.size, size), dtype=np.uint8)
            take = min(plen, size)
            if take:
                payload[:, :take] = buf[o[:, None] + 8 + hdr + np.arange(take)[None, :]]
            recs.append(payload.view(dt).reshape(-1))
            ts = buf[o[:, None] + np.arange(8)[None, :]].copy().view(">u8").reshape(-1)
            walls.append(ts.astype(np.float64) * 1e-6)
            sys_off = 5 if hdr == 10 else 3
            sysids.append(buf[o + 8 + sys_off].astype(np.int64))
            compids.append(buf[o + 8 + sys_off + 1].astype(np.int64))
            orders.append(g)
        if not recs:
            continue
        order = np.concatenate(orders)
        srt = np.argsort(order, kind="stable")
        out[msgid] = _Decoded(np.concatenate(recs)[srt], np.concatenate(walls)[srt],
                              np.concatenate(sysids)[srt], order[srt],
                              np.concatenate(compids)[srt])
    return out, bad


def _text(b: bytes) -> str:
    return b.split(b"\x00", 1)[0].decode("utf-8", errors="replace")


class _Clock:
    """Places messages without a time field on the flight clock.

    Each one gets the flight time interpolated, by its position in the file, between the timed
    vehicle messages (GLOBAL_POSITION_INT, ATTITUDE: ``time_boot_ms``) recorded around it. The
    file order is what the ground side saw, so a MISSION_CURRENT or HEARTBEAT lands between the
    position samples it arrived between, whatever the tlog's wall-clock stamps say (a recorder
    that stamps in bursts, a SITL running many times faster than the wall clock). Without timed
    messages the wall-clock stamps, relative to the first, are used.
    """

    def __init__(self, order: np.ndarray, boot: np.ndarray):
        if order.size:
            o = np.argsort(order, kind="stable")
            self.order = order[o].astype(np.float64)
            # two streams can interleave a few ms out of step: keep the clock monotonic
            self.boot = np.maximum.accumulate(boot[o])
        else:
            self.order = self.boot = np.zeros(0)

    def __call__(self, order: np.ndarray, wall: np.ndarray) -> np.ndarray:
        wall = np.asarray(wall, dtype=np.float64)
        if self.order.size == 0:
            return wall - (wall[0] if wall.size else 0.0)
        return np.interp(np.asarray(order, dtype=np.float64), self.order, self.boot)


def _empty_track() -> Track:
    z = _ro(np.zeros(0))
    return Track(z, z, z, z, z, z, z, z)


def _build_transfers(dec: dict[int, _Decoded], clock: _Clock, is_vehicle):
    """Mission transfers in log order, from MISSION_COUNT / ITEM(_INT) / ACK.

    The direction follows who sends MISSION_COUNT: the vehicle (a download, the vehicle's own
    read-back of what it holds) or any other system (an upload by a ground side: a ground
    station, or a second program such as ``uavspline process`` with its own system id).
    """
    events = []
    for key in ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_ACK"):
        d = dec.get(_ID[key])
        if d is None:
            continue
        ts = clock(d.order, d.wall_s)
        for k in range(len(d)):
            events.append((int(d.order[k]), key, d.rec[k], int(d.sysid[k]), float(ts[k])))
    events.sort(key=lambda e: e[0])

    transfers = []
    open_: dict[str, dict] = {}

    def close(direction, result, t_end):
        st = open_.pop(direction, None)
        if st is None:
            return
        count = st["count"]
        missing = tuple(s for s in range(count) if s not in st["items"])
        mission = None
        if not missing:
            items = tuple(st["items"][s] for s in range(count))
            mission = Mission(items=items, has_home=True,
                              meta={"source": "tlog", "direction": direction})
        transfers.append(MissionTransfer(direction=direction, t_s=st["t_s"], count=count,
                                         mission=mission, result=result, missing_seqs=missing,
                                         interim_acks=tuple(st["warnings"]),
                                         received=tuple(st["items"][s] for s in sorted(st["items"])),
                                         sender_sysid=st["sysid"],
                                         t_end_s=st["t_last"] if t_end is None else t_end))

    for _, key, r, sysid, t_s in events:
        if int(r["mission_type"]) != 0:
            continue  # fence / rally transfers are not missions
        from_vehicle = is_vehicle(sysid)
        if key == "MISSION_COUNT":
            direction = "download" if from_vehicle else "upload"
            close(direction, None, None)
            open_[direction] = {"count": int(r["count"]), "items": {}, "warnings": [],
                                "t_s": t_s, "t_last": t_s, "sysid": sysid}
        elif key in ("MISSION_ITEM", "MISSION_ITEM_INT"):
            st = open_.get("download" if from_vehicle else "upload")
            seq = int(r["seq"])
            if st is None or seq >= st["count"] or st["sysid"] != sysid:
                continue
            st["t_last"] = t_s
            frame = int(r["frame"])
            if key == "MISSION_ITEM_INT":  # as the downloader reads them (transfer.item_from_msg)
                sc = xy_scale(frame, int(r["command"]))
                lat, lon = int(r["x"]) / sc, int(r["y"]) / sc
            else:
                lat, lon = float(r["x"]), float(r["y"])
            st["items"][seq] = MissionItem(
                seq=seq, command=int(r["command"]), frame=frame, current=int(r["current"]),
                param1=float(r["param1"]), param2=float(r["param2"]), param3=float(r["param3"]),
                param4=float(r["param4"]), lat_deg=lat, lon_deg=lon, alt_m=float(r["z"]),
                autocontinue=int(r["autocontinue"]))
        else:  # MISSION_ACK closes the transfer the *other* side was sending
            direction = "upload" if from_vehicle else "download"
            if int(r["type"]) == _ACK_INVALID_SEQUENCE and direction in open_:
                open_[direction]["warnings"].append(_ACK_INVALID_SEQUENCE)
                continue  # not final: the vehicle asks for the item again
            close(direction, int(r["type"]), t_s)
    for direction in list(open_):
        close(direction, None, None)
    return tuple(transfers)


def _vehicle_sysids(dec: dict[int, _Decoded], gcs_sysid: int) -> tuple[int, ...]:
    """System ids of the vehicle(s): those whose HEARTBEAT comes from an autopilot that is not a
    ground station, or (a log without such heartbeats) that send position fixes; never
    ``gcs_sysid``."""
    hb = dec.get(_ID["HEARTBEAT"])
    found: set[int] = set()
    if hb is not None and len(hb):
        ok = (hb.rec["type"] != _MAV_TYPE_GCS) & (hb.rec["autopilot"] != _MAV_AUTOPILOT_INVALID)
        found = set(np.unique(hb.sysid[ok]).tolist())
    if not found:
        gpi = dec.get(_ID["GLOBAL_POSITION_INT"])
        if gpi is not None and len(gpi):
            found = set(np.unique(gpi.sysid).tolist())
    found.discard(gcs_sysid)
    return tuple(sorted(found))


def _mode_history(dec: dict[int, _Decoded], clock: _Clock, vehicle: int | None) -> ModeHistory:
    hb = dec.get(_ID["HEARTBEAT"])
    z = _ro(np.zeros(0))
    if hb is None or vehicle is None:
        return ModeHistory(z, _ro(np.zeros(0), np.int64), _ro(np.zeros(0), bool), vehicle)
    r = hb.rec
    m = ((hb.sysid == vehicle) & (r["type"] != _MAV_TYPE_GCS)
         & (r["autopilot"] != _MAV_AUTOPILOT_INVALID))
    if (m & (hb.compid == 1)).any():  # MAV_COMP_ID_AUTOPILOT1: other components echo no mode
        m &= hb.compid == 1
    d = hb.where(m)
    return ModeHistory(_ro(clock(d.order, d.wall_s)), _ro(d.rec["custom_mode"], np.int64),
                       _ro((d.rec["base_mode"] & 128) != 0, bool), vehicle)


def read_tlog(path: str | os.PathLike, gcs_sysid: int = GCS_SYSID) -> FlightLog:
    """Read a MAVLink telemetry log.

    Parameters
    ----------
    path : the ``.tlog`` file.
    gcs_sysid : system id of the ground side. The vehicle is the system whose HEARTBEAT says it
        is an autopilot (else the one sending position fixes); every other system id is a
        ground side (a second ground program uploading with its own id counts as one).

    Returns
    -------
    FlightLog
        Track, attitude, NAV_CONTROLLER_OUTPUT, mission progress, STATUSTEXTs, parameters and
        mission transfers; ``report`` says how much was readable.

    Raises
    ------
    InputError
        When the file cannot be opened. Bad content never raises.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read log: {exc.strerror or exc}") from None

    offs, ids, hdrs, plens, skipped, stopped = _scan(data)
    dec, bad = _decode_all(data, offs, ids, hdrs, plens, sorted(_WANTED))
    decoded = sum(len(d) for d in dec.values())
    report = ReadReport(path=path, bytes_total=len(data), frames=int(offs.size), decoded=decoded,
                        bad_crc=bad, skipped=tuple(skipped), stopped_at=stopped)

    vehicles = _vehicle_sysids(dec, gcs_sysid)
    # the vehicle we score: the one that sent the most position fixes
    gp = dec.get(_ID["GLOBAL_POSITION_INT"])
    vehicle = None
    if vehicles:
        counts = [int(np.sum(gp.sysid == v)) if gp is not None else 0 for v in vehicles]
        vehicle = vehicles[int(np.argmax(counts))]

    def is_vehicle(sysid: int) -> bool:
        return sysid in vehicles if vehicles else sysid != gcs_sysid

    # vehicle-only views of the telemetry (a ground side could echo or inject messages)
    def veh(name):
        d = dec.get(_ID[name])
        if d is None:
            return None
        return d.where(d.sysid == vehicle if vehicle is not None else d.sysid != gcs_sysid)

    gpi = veh("GLOBAL_POSITION_INT")
    att = veh("ATTITUDE")
    orders, boots = [], []
    for d in (gpi, att):
        if d is not None and len(d):
            orders.append(d.order)
            boots.append(d.rec["time_boot_ms"].astype(np.float64) * 1e-3)
    clock = _Clock(np.concatenate(orders) if orders else np.zeros(0),
                   np.concatenate(boots) if boots else np.zeros(0))

    if gpi is not None and len(gpi):
        r = gpi.rec
        # Before the GPS fix the EKF reports positions at (or drifting near) 0/0: drop them.
        fix = (np.abs(r["lat"]) > _NULL_ISLAND_E7) | (np.abs(r["lon"]) > _NULL_ISLAND_E7)
        r = r[fix]
        t = r["time_boot_ms"].astype(np.float64) * 1e-3
        o = np.argsort(t, kind="stable")
        r, t = r[o], t[o]
        track = Track(t_s=_ro(t), lat_deg=_ro(r["lat"] / 1e7), lon_deg=_ro(r["lon"] / 1e7),
                      alt_m=_ro(r["alt"] * 1e-3), rel_alt_m=_ro(r["relative_alt"] * 1e-3),
                      vn_m_s=_ro(r["vx"] * 1e-2), ve_m_s=_ro(r["vy"] * 1e-2),
                      vd_m_s=_ro(r["vz"] * 1e-2))
    else:
        track = _empty_track()

    if att is not None and len(att):
        r = att.rec
        t = r["time_boot_ms"].astype(np.float64) * 1e-3
        o = np.argsort(t, kind="stable")
        r, t = r[o], t[o]
        attitude = Attitude(_ro(t), _ro(r["roll"]), _ro(r["pitch"]), _ro(r["yaw"]))
    else:
        z = _ro(np.zeros(0))
        attitude = Attitude(z, z, z, z)

    nco = veh("NAV_CONTROLLER_OUTPUT")
    if nco is not None and len(nco):
        r = nco.rec
        nav = NavOutput(t_s=_ro(clock(nco.order, nco.wall_s)), nav_roll_deg=_ro(r["nav_roll"]),
                        nav_pitch_deg=_ro(r["nav_pitch"]), nav_bearing_deg=_ro(r["nav_bearing"]),
                        target_bearing_deg=_ro(r["target_bearing"]), wp_dist_m=_ro(r["wp_dist"]),
                        alt_error_m=_ro(r["alt_error"]), aspd_error_m_s=_ro(r["aspd_error"]),
                        xtrack_error_m=_ro(r["xtrack_error"]))
    else:
        z = _ro(np.zeros(0))
        nav = NavOutput(z, z, z, z, z, z, z, z, z)

    cur = veh("MISSION_CURRENT")
    rea = veh("MISSION_ITEM_REACHED")
    z = np.zeros(0)
    progress = MissionProgress(
        current_t_s=_ro(clock(cur.order, cur.wall_s) if cur is not None else z),
        current_seq=_ro(cur.rec["seq"] if cur is not None else z, np.int64),
        reached_t_s=_ro(clock(rea.order, rea.wall_s) if rea is not None else z),
        reached_seq=_ro(rea.rec["seq"] if rea is not None else z, np.int64),
        current_total=_ro(cur.rec["total"] if cur is not None else z, np.int64))

    # STATUSTEXT from both sides (the ground side marks phases with them); join chunks.
    texts: list[StatusText] = []
    st = dec.get(_ID["STATUSTEXT"])
    if st is not None and len(st):
        ts = clock(st.order, st.wall_s)
        pending: dict[tuple[int, int], list] = {}
        for k in range(len(st)):
            r = st.rec[k]
            sysid, tid = int(st.sysid[k]), int(r["id"])
            piece = _text(bytes(r["text"]))
            if tid == 0:
                texts.append(StatusText(float(ts[k]), sysid, int(r["severity"]), piece))
                continue
            key = (sysid, tid)
            if key in pending and int(r["chunk_seq"]) > 0:
                pending[key][3] += piece
            else:
                if key in pending:
                    texts.append(StatusText(*pending.pop(key)))
                pending[key] = [float(ts[k]), sysid, int(r["severity"]), piece]
            if len(piece) < 50:  # a short chunk ends the text
                texts.append(StatusText(*pending.pop(key)))
        for v in pending.values():
            texts.append(StatusText(*v))
        texts.sort(key=lambda s: s.t_s)

    hist: list[ParamValue] = []
    pv = veh("PARAM_VALUE")
    if pv is not None and len(pv):
        ts = clock(pv.order, pv.wall_s)
        for k in range(len(pv)):
            hist.append(ParamValue(float(ts[k]), _text(bytes(pv.rec[k]["param_id"])),
                                   float(pv.rec[k]["param_value"])))
    params = MappingProxyType({p.name: p.value for p in hist})

    transfers = _build_transfers(dec, clock, is_vehicle)
    return FlightLog(path=path, track=track, attitude=attitude, nav=nav, progress=progress,
                     statustexts=tuple(texts), param_history=tuple(hist), transfers=transfers,
                     report=report, params=params,
                     modes=_mode_history(dec, clock, vehicle), vehicle_sysid=vehicle)


# --------------------------------------------------------------------------------------------
# DataFlash (.bin)
# --------------------------------------------------------------------------------------------

def read_dataflash(path: str | os.PathLike) -> FlightLog:
    """Read an ArduPilot DataFlash ``.bin`` log with pymavlink's DFReader.

    Takes POS (or GPS when there is no POS) as the track, ATT as the attitude (degrees in the
    log, radians here), PARM as parameters, MSG as status texts, the CMD messages as the
    missions (each complete set of CNum 0..CTot-1, logged when the log starts and when a mission
    is written), MODE as the flight modes (its ``Mode`` is the HEARTBEAT custom mode; ``armed``
    from the ARM messages) and MISE, a mission command started, as the mission progress (seq
    CNum; ``current_total`` CTot - 1, home excluded as in MISSION_CURRENT). A log without MODE
    or MISE (older firmware, a cut log) has no modes or no progress: scoring then falls back to
    the whole track.

    A truncated or corrupt file yields what DFReader could read; ``report.stopped_at`` is set
    when it gave up before the end.

    Raises
    ------
    InputError
        When the file cannot be opened or is not a DataFlash log at all.
    """
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot read log: {exc.strerror or exc}") from None
    from pymavlink import DFReader

    # DFReader (and its C indexer, straight to file descriptor 2) prints a line for every bad
    # byte it skips: keep that off the terminal, and turn its "Skipped N bad bytes in log at
    # offset X" lines into the report
    with _CapturedOutput() as chatter:
        try:
            reader = DFReader.DFReader_binary(path, zero_time_base=False)
        except Exception as exc:  # DFReader raises bare exceptions on files it cannot index
            raise InputError(f"{path}: not a readable DataFlash log ({exc})") from None
        return _read_dataflash_messages(reader, path, size, chatter)


class _CapturedOutput:
    """Capture stdout and stderr at the file-descriptor level (C code included)."""

    def __enter__(self):
        import sys
        import tempfile

        self._tmp = tempfile.TemporaryFile(mode="w+b")
        self._saved = []
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        for fd in (1, 2):
            try:
                self._saved.append((fd, os.dup(fd)))
                os.dup2(self._tmp.fileno(), fd)
            except OSError:
                pass
        import contextlib

        self._py = contextlib.ExitStack()
        import io

        self._buf = io.StringIO()
        self._py.enter_context(contextlib.redirect_stdout(self._buf))
        self._py.enter_context(contextlib.redirect_stderr(self._buf))
        return self

    def getvalue(self) -> str:
        self._tmp.flush()
        self._tmp.seek(0)
        return self._buf.getvalue() + self._tmp.read().decode("utf-8", errors="replace")

    def __exit__(self, *exc):
        self._py.close()
        for fd, saved in self._saved:
            os.dup2(saved, fd)
            os.close(saved)
        self._tmp.close()
        return False


def _read_dataflash_messages(reader, path: str, size: int, chatter) -> FlightLog:

    cols: dict[str, list] = {k: [] for k in ("pos", "gps", "att", "parm", "msg", "cmd", "mode",
                                             "mise", "arm")}
    frames = 0
    stopped = None
    types = ["POS", "GPS", "ATT", "PARM", "MSG", "CMD", "MODE", "MISE", "ARM"]
    try:
        while True:
            m = reader.recv_match(type=types)
            if m is None:
                break
            frames += 1
            kind = m.get_type()
            t = getattr(m, "TimeUS", 0) * 1e-6
            if kind == "POS":
                cols["pos"].append((t, m.Lat, m.Lng, m.Alt, getattr(m, "RelHomeAlt", np.nan)))
            elif kind == "GPS":
                if getattr(m, "Status", 3) >= 3:
                    cols["gps"].append((t, m.Lat, m.Lng, m.Alt, np.nan))
            elif kind == "ATT":
                cols["att"].append((t, m.Roll, m.Pitch, m.Yaw if hasattr(m, "Yaw") else np.nan))
            elif kind == "PARM":
                cols["parm"].append(ParamValue(t, str(m.Name), float(m.Value)))
            elif kind == "MSG":
                cols["msg"].append(StatusText(t, 1, 6, str(m.Message)))
            elif kind == "CMD":
                cols["cmd"].append(m)
            elif kind == "MODE":
                cols["mode"].append((t, int(m.Mode)))
            elif kind == "MISE":
                cols["mise"].append((t, int(m.CNum), int(m.CTot) - 1))
            elif kind == "ARM":
                cols["arm"].append((t, bool(getattr(m, "ArmState", 0))))
    except Exception:
        stopped = int(getattr(reader, "offset", 0)) or 0
    if stopped is None and getattr(reader, "offset", size) < size:
        stopped = int(reader.offset)  # a partial record at the end (or bytes it could not frame)

    rows = cols["pos"] or cols["gps"]
    if rows:
        a = np.array(rows, dtype=float)
        a = a[(np.abs(a[:, 1]) > 0.01) | (np.abs(a[:, 2]) > 0.01)]
        a = a[np.argsort(a[:, 0], kind="stable")]
        nan = np.full(len(a), np.nan)
        track = Track(_ro(a[:, 0]), _ro(a[:, 1]), _ro(a[:, 2]), _ro(a[:, 3]), _ro(a[:, 4]),
                      _ro(nan), _ro(nan), _ro(nan))
    else:
        track = _empty_track()
    if cols["att"]:
        a = np.array(cols["att"], dtype=float)
        a = a[np.argsort(a[:, 0], kind="stable")]
        attitude = Attitude(_ro(a[:, 0]), _ro(np.radians(a[:, 1])), _ro(np.radians(a[:, 2])),
                            _ro(np.radians(a[:, 3])))
    else:
        z = _ro(np.zeros(0))
        attitude = Attitude(z, z, z, z)

    transfers = []
    by_num: dict[int, MissionItem] = {}
    total = None
    t_first = 0.0
    for m in cols["cmd"]:
        ctot, cnum = int(m.CTot), int(m.CNum)
        if total != ctot or cnum in by_num:  # a new set (a new mission, or logged again)
            by_num, total, t_first = {}, ctot, getattr(m, "TimeUS", 0) * 1e-6
        by_num[cnum] = MissionItem(
            seq=cnum, command=int(m.CId), frame=int(getattr(m, "Frame", 3)),
            param1=float(m.Prm1), param2=float(m.Prm2), param3=float(m.Prm3),
            param4=float(m.Prm4), lat_deg=float(m.Lat), lon_deg=float(m.Lng), alt_m=float(m.Alt))
        if len(by_num) == ctot and all(s in by_num for s in range(ctot)):
            mission = Mission(items=tuple(by_num[s] for s in range(ctot)), has_home=True,
                              meta={"source": "dataflash"})
            if not transfers or transfers[-1].mission != mission:
                transfers.append(MissionTransfer("download", t_first, ctot, mission, 0,
                                                 t_end_s=getattr(m, "TimeUS", 0) * 1e-6))
    hist = tuple(cols["parm"])
    skipped = tuple((int(m.group(2)), int(m.group(1))) for m in re.finditer(
        r"Skipped (\d+) bad bytes in log at offset (\d+)", chatter.getvalue()))
    z = _ro(np.zeros(0))
    zi = _ro(np.zeros(0), np.int64)
    nan0 = NavOutput(z, z, z, z, z, z, z, z, z)
    report = ReadReport(path=path, bytes_total=size, frames=frames, decoded=frames,
                        skipped=skipped, stopped_at=stopped)
    if cols["mise"]:
        a = np.array(cols["mise"], dtype=float)
        a = a[np.argsort(a[:, 0], kind="stable")]
        progress = MissionProgress(_ro(a[:, 0]), _ro(a[:, 1], np.int64), z, zi,
                                   current_total=_ro(a[:, 2], np.int64), source="MISE")
    else:
        progress = MissionProgress(z, zi, z, zi)
    modes = None
    if cols["mode"]:
        a = np.array(cols["mode"], dtype=float)
        a = a[np.argsort(a[:, 0], kind="stable")]
        arm = sorted(cols["arm"])
        at = np.array([t for t, _ in arm])
        state = np.array([s for _, s in arm], dtype=bool)
        k = np.searchsorted(at, a[:, 0], side="right") - 1 if at.size else np.full(len(a), -1)
        armed = np.where(k >= 0, state[np.maximum(k, 0)] if at.size else False, False)
        modes = ModeHistory(_ro(a[:, 0]), _ro(a[:, 1], np.int64), _ro(armed, bool), None,
                            changes=True)
    return FlightLog(path=path, track=track, attitude=attitude, nav=nan0,
                     progress=progress, statustexts=tuple(cols["msg"]),
                     param_history=hist, transfers=tuple(transfers), report=report,
                     params=MappingProxyType({p.name: p.value for p in hist}), modes=modes)


def read_log(path: str | os.PathLike) -> FlightLog:
    """Read a telemetry log, DataFlash ``.bin`` or MAVLink ``.tlog`` (by content, then name)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(3)
    except OSError as exc:
        raise InputError(f"{path}: cannot read log: {exc.strerror or exc}") from None
    if head[:2] == b"\xa3\x95" or path.lower().endswith(".bin"):
        return read_dataflash(path)
    return read_tlog(path)
