"""A lossy UDP relay for fault injection between a ground station and a vehicle.

::

    client (udpout:127.0.0.1:relay.port) ──▶ relay ──▶ vehicle (127.0.0.1:vehicle_port)
                                         ◀──       ◀──

Each direction (``"up"``: client → vehicle, ``"down"``: vehicle → client) has its own
:class:`Faults`: drop, duplicate, reorder (a packet held back so later ones overtake it), fixed
delay plus jitter, and a bytes-per-second cap (packets are serialised through a link of that
rate, e.g. 5760 B/s for a 57600-baud radio). All randomness comes from one seeded generator, so
a run is reproducible as far as the thread timing allows. :meth:`Relay.blackout` switches to 100%
loss both ways (a lost link); ``hook(direction, msgid, relay, data)`` runs on every packet so a test can
trigger it mid-transfer (e.g. after the 5th MISSION_ITEM_INT) or drop one chosen packet (returns True).

Used by the tests and the benchmark; 127.0.0.1 only. :class:`TcpRelay` does the same for a TCP
byte stream (ArduPilot SITL's SERIAL ports), frame by frame.
"""
from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class Faults:
    """Faults applied to the packets of one direction."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_delay_s: float = 0.03
    delay_s: float = 0.0
    jitter_s: float = 0.0
    bytes_per_s: float | None = None


def mavlink_msgid(data: bytes) -> int | None:
    """The message id of a MAVLink 1 or 2 frame (first frame of the datagram)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


class _Threaded:
    """The life of a relay: its ``_run`` loop in a daemon thread from :meth:`start` until
    :meth:`stop` (``_stop`` set, the thread joined, then ``_close`` of its sockets); a
    context manager."""

    _thread_name = "uavspline-relay"

    def start(self):
        self._thread = threading.Thread(target=self._run, name=self._thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self._close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class Relay(_Threaded):
    """A UDP relay thread. Use as a context manager; clients send to ``127.0.0.1:port``.

    Parameters
    ----------
    vehicle_port : int
        Where the vehicle listens (127.0.0.1).
    up, down : Faults
        Client → vehicle and vehicle → client faults.
    seed : int
    hook : callable(direction, msgid, relay, data) or None
        Called for every packet before the faults are applied; a true return drops it.
    """

    def __init__(self, vehicle_port: int, up: Faults = Faults(), down: Faults = Faults(),
                 seed: int = 0, hook: Callable | None = None, host: str = "127.0.0.1"):
        self.vehicle_addr = (host, int(vehicle_port))
        self.faults = {"up": up, "down": down}
        self.rng = random.Random(seed)
        self.hook = hook
        self._client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._client_sock.bind((host, 0))
        self._vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_sock.bind((host, 0))
        self.port = self._client_sock.getsockname()[1]
        self._client_addr = None
        self._blackout = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._queue: list = []  # (due, n, direction, data)
        self._n = 0
        self._link_free = {"up": 0.0, "down": 0.0}
        self.counts = {d: {"in": 0, "sent": 0, "dropped": 0, "bytes": 0} for d in ("up", "down")}
        self._lock = threading.Lock()

    @property
    def client_url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def blackout(self, on: bool = True) -> None:
        """Drop everything, both ways (the link is gone)."""
        self._blackout = bool(on)

    def set_faults(self, up: Faults | None = None, down: Faults | None = None) -> None:
        with self._lock:
            if up is not None:
                self.faults["up"] = up
            if down is not None:
                self.faults["down"] = down

    def _schedule(self, direction: str, data: bytes) -> None:
        with self._lock:
            f = self.faults[direction]
            c = self.counts[direction]
            c["in"] += 1
            if self._blackout or self.rng.random() < f.drop:
                c["dropped"] += 1
                return
            copies = 2 if self.rng.random() < f.duplicate else 1
            now = time.monotonic()
            for _ in range(copies):
                due = now + f.delay_s + (self.rng.random() * f.jitter_s if f.jitter_s else 0.0)
                if f.bytes_per_s:
                    start = max(now, self._link_free[direction])
                    self._link_free[direction] = start + len(data) / f.bytes_per_s
                    due = max(due, self._link_free[direction] + f.delay_s)
                if f.reorder and self.rng.random() < f.reorder:
                    due += f.reorder_delay_s
                self._n += 1
                heapq.heappush(self._queue, (due, self._n, direction, data))

    def _deliver_due(self) -> float | None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "up":
                    self._vehicle_sock.sendto(data, self.vehicle_addr)
                elif self._client_addr is not None:
                    self._client_sock.sendto(data, self._client_addr)
                c = self.counts[direction]
                c["sent"] += 1
                c["bytes"] += len(data)
            except OSError:
                pass  # the far end is gone: like a radio out of range
        return (self._queue[0][0] - now) if self._queue else None

    def _run(self) -> None:
        socks = [self._client_sock, self._vehicle_sock]
        while not self._stop.is_set():
            wait = self._deliver_due()
            timeout = 0.05 if wait is None else max(0.0, min(wait, 0.05))
            try:
                ready, _, _ = select.select(socks, [], [], timeout)
            except (OSError, ValueError):
                return
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self._client_sock:
                    self._client_addr = addr
                    direction = "up"
                else:
                    direction = "down"
                if self.hook is not None and self.hook(direction, mavlink_msgid(data), self, data):
                    with self._lock:
                        self.counts[direction]["in"] += 1
                        self.counts[direction]["dropped"] += 1
                    continue  # the hook chose to drop this one packet
                self._schedule(direction, data)

    def _close(self) -> None:
        for s in (self._client_sock, self._vehicle_sock):
            s.close()


class TcpRelay(_Threaded):
    """A MAVLink-aware TCP relay between one client and a vehicle's TCP port (ArduPilot SITL's
    SERIAL ports), for fault injection where the link is a byte stream.

    ::

        client (tcp:127.0.0.1:relay.port) ──▶ relay ──▶ vehicle (127.0.0.1:vehicle_port)
                                          ◀──       ◀──

    Each direction's bytes are cut into MAVLink frames (pymavlink's parser); ``hook(direction,
    msg, relay)`` sees every frame (``direction`` ``"up"``: client → vehicle, ``"down"``) and a
    true return drops it, as a radio loses a packet; :meth:`blackout` drops everything. Bytes
    that are not a frame are passed on as they came. The vehicle connection is opened when the
    client connects and closed with it. 127.0.0.1 only.
    """

    _thread_name = "uavspline-tcp-relay"

    def __init__(self, vehicle_port: int, hook: Callable | None = None, host: str = "127.0.0.1"):
        self.vehicle_addr = (host, int(vehicle_port))
        self.hook = hook
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.bind((host, 0))
        self._listen.listen(1)
        self.port = self._listen.getsockname()[1]
        self._blackout = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.counts = {d: {"frames": 0, "dropped": 0} for d in ("up", "down")}

    @property
    def client_url(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def blackout(self, on: bool = True) -> None:
        """Drop every frame, both ways (the link is gone)."""
        self._blackout = bool(on)

    def _run(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self._listen.settimeout(0.1)
        client = None
        while client is None and not self._stop.is_set():
            try:
                client, _ = self._listen.accept()
            except socket.timeout:
                continue
            except OSError:
                return
        if client is None:
            return
        try:
            vehicle = socket.create_connection(self.vehicle_addr, timeout=5.0)
        except OSError:
            client.close()
            return
        parsers = {"up": mavlink.MAVLink(None), "down": mavlink.MAVLink(None)}
        for p in parsers.values():
            p.robust_parsing = True
        peer = {client: (vehicle, "up"), vehicle: (client, "down")}
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([client, vehicle], [], [], 0.05)
                for s in ready:
                    data = s.recv(65536)
                    if not data:
                        return  # either end closed: the link is over
                    out, direction = peer[s]
                    msgs = parsers[direction].parse_buffer(data) or []
                    send = []
                    for msg in msgs:
                        raw = bytes(msg.get_msgbuf())
                        if msg.get_type() == "BAD_DATA":
                            send.append(raw)
                            continue
                        self.counts[direction]["frames"] += 1
                        if self._blackout or (self.hook is not None and self.hook(direction, msg, self)):
                            self.counts[direction]["dropped"] += 1
                            continue
                        send.append(raw)
                    if send:
                        out.sendall(b"".join(send))
        except OSError:
            return
        finally:
            client.close()
            vehicle.close()

    def _close(self) -> None:
        self._listen.close()
