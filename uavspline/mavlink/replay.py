"""A replay peer: real ArduPilot answers from a recorded ``.tlog``, for the transfer client.

``sitl_logs/protocol-exchanges.tlog`` records a ground station talking the mission protocol to
ArduPlane SITL, exchange by exchange (each announced by a ground STATUSTEXT ``"GCS: N ..."``).
:class:`ReplayLink` turns one exchange into a link object for :mod:`uavspline.mavlink.transfer`:
every mission-protocol message the client sends is matched, by message type and seq, with the
ground side's message in the recording, and answered with the messages the vehicle sent after
it, with their recorded delays (scaled by ``time_scale``). Anything the recording cannot answer
is *flagged* (``link.flags``), never invented:

* a message of a type / seq the recording does not have at that point → ``"unanswered"``;
* recorded ground messages the client never sent (skipped over) → ``"skipped"``;
* an item whose content differs from the recorded one → ``"differs"``.

In ``mode="ordered"`` the client's n-th message is paired with the recording's n-th ground
message of the exchange when their types agree, whatever the seq (flagged ``"seq differs"``):
the vehicle's side is then replayed exactly as recorded, e.g. ArduPilot's INVALID_SEQUENCE
answer to an out-of-order item, for a client that did not send one.

Matching is ordered: within the current transfer the next recorded message of the same type
and seq is used (looking ahead past skipped ones); a message that starts a transfer
(MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_CLEAR_ALL) only matches the next transfer of the
recording. Optionally a *fallback* vehicle answers what the recording cannot: a minimal
in-memory mission store holding ``holds`` (by default the last mission the log shows the
vehicle holding before the exchange). The fallback never answers while recorded answers are
still pending, and once it has accepted an upload the recording is abandoned (the vehicle has
diverged from it). Every fallback answer is flagged ``"fallback"`` too.
"""
from __future__ import annotations

import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass

from uavspline.mission.model import Mission, xy_scale
from uavspline.mission.precision import ARDUPILOT_LOCATION_COMMANDS, ardupilot_alt_cm_stored

GCS_SYSID = 255
_PROTOCOL = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST",
                       "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST", "MISSION_ACK",
                       "MISSION_CLEAR_ALL"})
_STARTS = frozenset({"MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL"})


def _key(msg) -> tuple:
    """(type, the number that identifies it): seq for items and requests, count for
    MISSION_COUNT, the result for MISSION_ACK."""
    t = msg.get_type()
    if t in ("MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT"):
        return (t, int(msg.seq))
    if t == "MISSION_COUNT":
        return (t, int(msg.count))
    if t == "MISSION_ACK":
        return (t, int(msg.type))
    return (t, None)


def _content(msg) -> tuple:
    """What the recorded ArduPilot would store of an item: a location altitude as the whole
    centimetre it keeps (two ``z`` that store the same centimetre are the same item)."""
    z = float(msg.z)
    stored_z = (("cm", ardupilot_alt_cm_stored(z)) if int(msg.command) in ARDUPILOT_LOCATION_COMMANDS
                and math.isfinite(z) else round(z, 4))
    return (int(msg.command), int(msg.frame), round(float(msg.param1), 5), round(float(msg.param2), 5),
            round(float(msg.param3), 5), round(float(msg.param4), 5), int(msg.x), int(msg.y), stored_z)


@dataclass(frozen=True)
class Step:
    """One recorded ground message and the vehicle's answers: (delay_s, message) each."""

    ground: object
    answers: tuple

    @property
    def key(self) -> tuple:
        return _key(self.ground)


@dataclass(frozen=True)
class Exchange:
    """One recorded exchange: its label (the ground STATUSTEXT) and its steps."""

    number: int
    label: str
    steps: tuple
    t_start: float
    vehicle: tuple  # (system, component)


def read_exchanges(path: str | os.PathLike, gcs_sysid: int = GCS_SYSID) -> list[Exchange]:
    """Split a recording into exchanges at the ground side's ``"GCS: N ..."`` STATUSTEXTs.

    Messages before the first marker form exchange 0 (label ``""``).
    """
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(os.fspath(path))
    exchanges: list[tuple[int, str, float, list]] = [(0, "", 0.0, [])]
    vehicle = None
    while True:
        m = conn.recv_match()
        if m is None:
            break
        t = m.get_type()
        src = m.get_srcSystem()
        if t == "STATUSTEXT" and src == gcs_sysid and m.text.startswith("GCS:"):
            parts = m.text.split(None, 2)
            num = int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else len(exchanges)
            exchanges.append((num, m.text, conn.timestamp, []))
            continue
        if t in _PROTOCOL and int(getattr(m, "mission_type", 0) or 0) == 0:
            if src != gcs_sysid and vehicle is None:
                vehicle = (src, m.get_srcComponent())
            exchanges[-1][3].append((conn.timestamp, src == gcs_sysid, m))
    conn.close()
    out = []
    for num, label, t0, msgs in exchanges:
        steps = []
        cur = None
        for ts, from_gcs, m in msgs:
            if from_gcs:
                cur = [ts, m, []]
                steps.append(cur)
            elif cur is not None:
                cur[2].append((ts - cur[0], m))
        out.append(Exchange(num, label, tuple(Step(g, tuple(a)) for _, g, a in steps), t0,
                            vehicle or (1, 1)))
    return out


def mission_before(path: str | os.PathLike, exchange: Exchange) -> Mission | None:
    """The mission the log shows the vehicle holding when ``exchange`` starts: the last
    accepted upload or complete download before it (None if none)."""
    from uavspline.mavlink.logs import read_tlog

    log = read_tlog(path)
    # transfer times are flight time; the exchange's start is wall time: compare by order via
    # the clock of the ground STATUSTEXT that opens the exchange
    marks = [s.t_s for s in log.statustexts if s.sysid == GCS_SYSID and s.text == exchange.label]
    t_mark = marks[0] if marks else float("inf")
    held = None
    for tr in log.transfers:
        if tr.t_s >= t_mark:
            break
        if (tr.direction == "upload" and tr.accepted) or (tr.direction == "download"
                                                          and tr.complete):
            held = tr.mission
    return held


class _Sink:
    """The file object of the client's MAVLink encoder: frames go to the replay peer."""

    def __init__(self, peer: "ReplayLink"):
        self.peer = peer

    def write(self, data: bytes) -> None:
        self.peer._from_client(bytes(data))


class ReplayLink:
    """A link (see :mod:`uavspline.mavlink.transfer`) whose vehicle is a recorded exchange.

    Parameters
    ----------
    exchange : the recorded exchange to play.
    time_scale : recorded delays are multiplied by this (0.1 plays ten times faster).
    fallback : answer what the recording cannot with a minimal in-memory vehicle.
    holds : the fallback vehicle's mission at the start (default: empty).
    gcs_sysid, gcs_compid : the client's ids (the recording's ground side).

    Attributes
    ----------
    flags : list of (kind, description), kind in ``unanswered``, ``skipped``, ``differs``,
        ``seq differs``, ``fallback``.
    delivered : every message handed to the client.
    """

    flavour = "ardupilot"

    def __init__(self, exchange: Exchange, time_scale: float = 1.0, fallback: bool = False,
                 holds: Mission | None = None, mode: str = "match", gcs_sysid: int = GCS_SYSID,
                 gcs_compid: int = 190):
        if mode not in ("match", "ordered"):
            raise ValueError(f"mode must be 'match' or 'ordered', got {mode!r}")
        self.mode = mode
        from pymavlink.dialects.v20 import ardupilotmega as dialect

        self.exchange = exchange
        self.time_scale = float(time_scale)
        self.target_system, self.target_component = exchange.vehicle
        self.source_system = gcs_sysid
        self.mav = dialect.MAVLink(_Sink(self), srcSystem=gcs_sysid, srcComponent=gcs_compid)
        self._parser = dialect.MAVLink(None)
        self._parser.robust_parsing = True
        self._dialect = dialect
        self._steps = list(exchange.steps)
        self._used = [False] * len(self._steps)
        self._cursor = 0
        self._queue: deque = deque()  # (due_monotonic, message), kept sorted
        self._lock = threading.Lock()
        self.flags: list[tuple[str, str]] = []
        self.sent: list = []  # every message the client sent
        self.delivered: list = []
        self._fallback = _FallbackVehicle(self, holds) if fallback else None
        self._diverged = False

    # -- the link interface ---------------------------------------------------------------
    def recv_match(self, blocking: bool = True, timeout: float | None = None, type=None, **kw):
        end = None if timeout is None else time.monotonic() + max(float(timeout), 0.0)
        while True:
            with self._lock:
                now = time.monotonic()
                if self._queue and self._queue[0][0] <= now:
                    msg = self._queue.popleft()[1]
                    self.delivered.append(msg)
                    if type is None or msg.get_type() in ([type] if isinstance(type, str) else type):
                        return msg
                    continue
                nxt = self._queue[0][0] if self._queue else None
            if not blocking:
                return None
            now = time.monotonic()
            if end is not None and now >= end:
                return None
            wait = 0.05 if nxt is None else max(nxt - now, 0.0)
            if end is not None:
                wait = min(wait, end - now)
            time.sleep(min(wait, 0.05))

    def close(self) -> None:
        pass

    @property
    def pending(self) -> int:
        """Recorded answers still waiting to be delivered."""
        return len(self._queue)

    def unconsumed(self) -> list[tuple]:
        """Keys of recorded ground messages the client has not (yet) matched."""
        return [s.key for s, u in zip(self._steps, self._used) if not u]

    # -- internals ------------------------------------------------------------------------
    def _schedule(self, answers, base: float | None = None) -> None:
        base = time.monotonic() if base is None else base
        with self._lock:
            items = list(self._queue) + [(base + d * self.time_scale, m) for d, m in answers]
            items.sort(key=lambda x: x[0])
            self._queue = deque(items)

    def _from_client(self, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:
            msgs = []
        for m in msgs:
            if m.get_type() not in _PROTOCOL:
                continue
            self.sent.append(m)
            self._handle(m)

    def _match(self, key) -> int | None:
        if key[0] in _STARTS:
            # a new transfer: only the recording's next transfer (skipping the rest of this one)
            for k in range(self._cursor, len(self._steps)):
                if self._used[k]:
                    continue
                if self._steps[k].key[0] in _STARTS:
                    return k if self._steps[k].key == key else None
            return None
        for k in range(self._cursor, len(self._steps)):
            if self._used[k]:
                continue
            sk = self._steps[k].key
            if sk[0] in _STARTS:
                return None  # never look into the next transfer
            if sk == key:
                return k
        return None

    def _handle(self, m) -> None:
        key = _key(m)
        if self._diverged:
            k = None
        elif self.mode == "ordered":
            k = self._cursor if (self._cursor < len(self._steps)
                                 and self._steps[self._cursor].key[0] == key[0]) else None
            if k is not None and self._steps[k].key != key:
                g = self._steps[k].key
                self.flags.append(("seq differs", f"{key[0]} {key[1]} where the recording has "
                                                  f"{g[1]}"))
        else:
            k = self._match(key)
        if k is None:
            desc = f"{key[0]}" + ("" if key[1] is None else f" {key[1]}")
            if self._fallback is not None and not self._queue:
                self.flags.append(("fallback", desc))
                self._fallback.handle(m)
            else:
                self.flags.append(("unanswered", desc))
            return
        for j in range(self._cursor, k):
            if not self._used[j]:
                self._used[j] = True
                g = self._steps[j].key
                self.flags.append(("skipped", f"{g[0]}" + ("" if g[1] is None else f" {g[1]}")))
        self._used[k] = True
        self._cursor = k + 1
        step = self._steps[k]
        if key[0] in ("MISSION_ITEM_INT", "MISSION_ITEM") and step.ground.get_type() == key[0]:
            if _content(step.ground) != _content(m):
                self.flags.append(("differs", f"{key[0]} {key[1]}"))
        self._schedule(step.answers)

    def _emit(self, msg_type: str, **fields) -> None:
        """A fallback vehicle message, as if sent by the recorded vehicle."""
        cls = getattr(self._dialect, f"MAVLink_{msg_type.lower()}_message")
        msg = cls(**fields)
        enc = self._dialect.MAVLink(None, srcSystem=self.target_system,
                                    srcComponent=self.target_component)
        buf = msg.pack(enc)
        parsed = self._dialect.MAVLink(None).parse_buffer(buf)
        self._schedule([(0.0, parsed[0])])


class _FallbackVehicle:
    """A minimal vehicle side of the mission protocol, holding one mission (MISSION_ITEM_INT)."""

    def __init__(self, peer: ReplayLink, holds: Mission | None):
        from uavspline.mavlink.transfer import item_to_wire

        self.peer = peer
        self.items = [item_to_wire(it.with_seq(i)) for i, it in
                      enumerate(holds.items)] if holds is not None else []
        self.incoming: list | None = None

    def handle(self, m) -> None:
        p = self.peer
        t = m.get_type()
        gcs = dict(target_system=p.source_system, target_component=190, mission_type=0)
        if t == "MISSION_REQUEST_LIST":
            p._emit("MISSION_COUNT", count=len(self.items), **gcs)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(m.seq)
            if 0 <= seq < len(self.items):
                p._emit("MISSION_ITEM_INT", **self.items[seq], **gcs)
        elif t == "MISSION_CLEAR_ALL":
            self.items = []
            p._diverged = True
            p._emit("MISSION_ACK", type=0, **gcs)
        elif t == "MISSION_COUNT":
            self.incoming = [None] * int(m.count)
            if self.incoming:
                p._emit("MISSION_REQUEST_INT", seq=0, **gcs)
            else:
                self.items = []
                p._emit("MISSION_ACK", type=0, **gcs)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.incoming is not None:
            seq = int(m.seq)
            if 0 <= seq < len(self.incoming):
                self.incoming[seq] = {f: getattr(m, f) for f in (
                    "seq", "frame", "command", "current", "autocontinue", "param1", "param2",
                    "param3", "param4", "x", "y", "z")}
                if t == "MISSION_ITEM":  # keep the INT form
                    sc = xy_scale(m.frame, m.command)
                    self.incoming[seq]["x"] = int(round(m.x * sc))
                    self.incoming[seq]["y"] = int(round(m.y * sc))
            missing = [i for i, v in enumerate(self.incoming) if v is None]
            if missing:
                p._emit("MISSION_REQUEST_INT", seq=missing[0], **gcs)
            else:
                self.items = self.incoming
                self.incoming = None
                p._diverged = True  # the vehicle now holds something the recording never saw
                p._emit("MISSION_ACK", type=0, **gcs)
