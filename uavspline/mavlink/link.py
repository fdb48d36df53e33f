"""Opening a MAVLink link to a vehicle (pymavlink ``mavutil``), MAVLink 2.

:func:`connect` opens a pymavlink connection string (``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:``, or a serial device path with ``baud``), announces us with our own
system/component id (default 255/190, a ground station), waits for the first *autopilot*
heartbeat (``autopilot != MAV_AUTOPILOT_INVALID``; optionally from one chosen system id) and
returns a :class:`Link` that targets it.

The autopilot flavour comes from that heartbeat: ``"ardupilot"`` (MAV_AUTOPILOT_ARDUPILOTMEGA;
mission item 0 is home, rewritten by the vehicle), ``"px4"`` (no home item) or ``"generic"``
(anything else, e.g. the MAVSDK vehicle of :mod:`uavspline.mavlink.sim`; no home item, every item is
stored as sent).

A :class:`Link` has the small interface the transfer client (:mod:`uavspline.mavlink.transfer`) needs:
``recv_match(blocking=True, timeout=s)``, ``mav`` (a pymavlink ``MAVLink`` object with the
``*_send`` methods), ``target_system``, ``target_component``, ``source_system`` and ``flavour``.
"""
from __future__ import annotations

import errno
import math
import os
import select
import socket
import stat
import struct
import sys
import time
from dataclasses import dataclass

from uavspline.errors import LinkError

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402  (MAVLINK20 must be set before the import)

if getattr(mavutil.mavlink, "WIRE_PROTOCOL_VERSION", "2.0") != "2.0":  # imported earlier as v1
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("ardupilotmega")

MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_GCS = 6
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_STATE_ACTIVE = 4
ARDUPLANE_MODE_AUTO = 10
PX4_MAIN_MODE_AUTO = 4
PX4_SUB_MODE_AUTO_MISSION = 4

DEFAULT_SOURCE_SYSTEM = 255
DEFAULT_SOURCE_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER: a ground station


def flavour_of(autopilot: int) -> str:
    """``"ardupilot"``, ``"px4"`` or ``"generic"`` from HEARTBEAT.autopilot."""
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    if autopilot == MAV_AUTOPILOT_PX4:
        return "px4"
    return "generic"


@dataclass(frozen=True)
class VehicleState:
    """What the last heartbeat said about the vehicle."""

    autopilot: int
    vehicle_type: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    def in_auto(self, flavour: str) -> bool:
        """True when the vehicle flies its mission (ArduPlane AUTO, PX4 AUTO.MISSION)."""
        if flavour == "ardupilot":
            return self.custom_mode == ARDUPLANE_MODE_AUTO
        if flavour == "px4":
            main = (self.custom_mode >> 16) & 0xFF
            sub = (self.custom_mode >> 24) & 0xFF
            return main == PX4_MAIN_MODE_AUTO and sub == PX4_SUB_MODE_AUTO_MISSION
        return bool(self.base_mode & MAV_MODE_FLAG_AUTO_ENABLED)

    def flying_in_auto(self, flavour: str) -> bool:
        return self.armed and self.system_status == MAV_STATE_ACTIVE and self.in_auto(flavour)


#: :meth:`Link.frame_receiver`: waits longer than this are a blocking ``recvfrom`` bounded by
#: ``SO_RCVTIMEO``, set this much short of the deadline (the kernel's timeout runs late by
#: up to ~10 ms: scheduler ticks); shorter ones, and the rest, wait in ``poll``.
RCVTIMEO_MIN_S = 0.03
RCVTIMEO_MARGIN_S = 0.015
# struct timeval {time_t tv_sec; suseconds_t tv_usec;}: two C longs on Linux (only there)
_RCVTIMEO = (struct.Struct("ll") if sys.platform.startswith("linux") and hasattr(socket, "SO_RCVTIMEO")
             else None)


class Link:
    """A pymavlink connection aimed at one autopilot.

    Parameters
    ----------
    conn : pymavlink ``mavfile``
        The open connection.
    target_system, target_component : int
        The vehicle (from its heartbeat).
    state : VehicleState
        Its first heartbeat.
    url : str
        The connection string, for messages.
    heartbeat_interval_s : float
        We send our own GCS heartbeat at most this often while receiving.
    """

    #: :meth:`frame_receiver` waits in a blocking recvfrom (Linux); False: always in poll
    use_rcvtimeo = True

    def __init__(self, conn, target_system: int, target_component: int, state: VehicleState,
                 url: str = "", heartbeat_interval_s: float = 1.0):
        self.conn = conn
        self.mav = conn.mav
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.state = state
        self.flavour = flavour_of(state.autopilot)
        self.url = url
        self.heartbeat_interval_s = heartbeat_interval_s
        self._last_hb = 0.0
        # UDP: datagrams are read directly and mission messages decoded by uavspline.mavlink.wire
        self._reader = None
        self._poller = None
        if isinstance(conn, mavutil.mavudp) and hasattr(conn, "port"):
            from uavspline.mavlink.wire import FrameReader

            self._reader = FrameReader.for_mav(conn.mav)

    @property
    def source_system(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def source_component(self) -> int:
        return int(self.mav.srcComponent)

    def send_heartbeat(self) -> None:
        self.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._last_hb = time.monotonic()

    def recv_match(self, blocking: bool = True, timeout: float | None = None, **kw):
        """pymavlink ``recv_match``; keeps our heartbeat going and the vehicle state fresh."""
        if time.monotonic() - self._last_hb >= self.heartbeat_interval_s:
            try:
                self.send_heartbeat()
            except OSError:
                pass  # an unreachable peer is reported by the transfer's timeouts
        if self._reader is not None and not kw and self.conn.mav.buf_len() == 0:
            msg = self._recv_datagram(blocking, timeout)
        else:
            msg = self.conn.recv_match(blocking=blocking, timeout=timeout, **kw)
        if (msg is not None and msg.get_type() == "HEARTBEAT"
                and msg.get_srcSystem() == self.target_system
                and msg.get_srcComponent() == self.target_component):
            self.state = VehicleState(msg.autopilot, msg.type, msg.base_mode, msg.custom_mode,
                                      msg.system_status)
        return msg

    @property
    def frame_reader(self):
        """The link's :class:`uavspline.mavlink.wire.FrameReader` (UDP links), else None."""
        return self._reader

    @property
    def raw_ok(self) -> bool:
        """True when :meth:`frame_receiver` can hand over undecoded frames (a UDP link, nothing
        buffered in pymavlink's parser)."""
        return self._reader is not None and self.conn.mav.buf_len() == 0

    def frame_receiver(self, raw_ids: frozenset):
        """``(recv, release)`` for the transfer loops on a UDP link (:attr:`raw_ok`):
        ``recv(deadline)`` is :meth:`recv_match` up to ``deadline`` (``time.monotonic()``),
        None when it passed; ``release()`` must be called when the transfer is over.

        A datagram that is exactly one unsigned MAVLink 2 frame of a message id in ``raw_ids``
        comes back as its bytes, undecoded: the caller checks its CRC and reads its fields
        (:meth:`uavspline.mavlink.wire.FrameReader.unpacker`), and hands it to
        :meth:`decode_datagram` if it does not take it after all. Any other datagram is
        handled as :meth:`recv_match` handles it and comes back as the message. Keeps our
        heartbeat going and the vehicle state fresh, as recv_match does.

        One function a message, and on Linux one system call a message: the socket is made
        blocking (until ``release``) and a wait of more than :data:`RCVTIMEO_MIN_S` is a
        blocking ``recvfrom`` bounded by ``SO_RCVTIMEO`` — instead of ``poll`` then
        ``recvfrom``, ~2-3 µs of the ~40 µs a loopback upload round takes. That timeout
        counts in scheduler ticks and ends up to ~10 ms late, so it is set
        :data:`RCVTIMEO_MARGIN_S` short of the deadline and the last stretch waits in ``poll``
        (ms-precise) as before.
        """
        conn = self.conn
        sock = conn.port
        if self._poller is None:
            self._poller = select.poll()
            self._poller.register(sock, select.POLLIN)
        poll, recvfrom = self._poller.poll, sock.recvfrom
        monotonic, ceil, wall = time.monotonic, math.ceil, time.time
        size = mavutil.UDP_MAX_PACKET_LEN
        decode, note = self.decode_datagram, self._note_heartbeat
        buf_len = conn.mav.buf_len
        # pymavlink's parser holds bytes (the rest of a datagram of several frames): its
        # messages come first, through recv_match, as they would without this receiver
        buffered = [buf_len() > 0]
        timeo = self.use_rcvtimeo and _RCVTIMEO is not None
        prev_timeout = sock.gettimeout()
        if timeo:
            sock.settimeout(None)  # a blocking descriptor: recvfrom waits, SO_RCVTIMEO bounds it
        set_timeo = sock.setsockopt
        cur = [0.0]  # the SO_RCVTIMEO in force (0: none set yet)
        dontwait = getattr(socket, "MSG_DONTWAIT", 0)
        margin, lowest = RCVTIMEO_MARGIN_S, RCVTIMEO_MIN_S

        def recv(deadline: float):
            now = monotonic()
            if buffered[0]:
                if timeo:
                    sock.settimeout(prev_timeout)  # pymavlink's reads must not block
                try:
                    msg = self.recv_match(blocking=True, timeout=max(0.0, deadline - now))
                finally:
                    if timeo:
                        sock.settimeout(None)
                buffered[0] = buf_len() > 0
                return msg
            if now - self._last_hb >= self.heartbeat_interval_s:
                try:
                    self.send_heartbeat()
                except OSError:
                    pass  # an unreachable peer is reported by the transfer's timeouts
            while True:
                left = deadline - now
                if left <= 0:
                    return None
                data = None
                if timeo and left > lowest:
                    want = left - margin
                    c = cur[0]
                    if not (want * 0.5 <= c <= want):  # reset only when far off: ~once a transfer
                        c = cur[0] = want
                        us = ceil(c * 1e6)
                        set_timeo(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                                  _RCVTIMEO.pack(us // 1000000, us % 1000000))
                    try:
                        data, addr = recvfrom(size)
                    except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                        pass
                elif poll(ceil(left * 1000)):  # wait first: the answer is rarely there yet
                    try:
                        data, addr = recvfrom(size, dontwait)
                    except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                        pass
                if data is not None:
                    if conn.udp_server:
                        conn.clients.add(addr)
                        conn.clients_last_alive[addr] = wall()
                    elif conn.broadcast:
                        conn.last_address = addr
                    n = len(data)
                    if (n >= 12 and data[0] == 0xFD and data[2] == 0 and n == data[1] + 12
                            and (data[7] | (data[8] << 8) | (data[9] << 16)) in raw_ids):
                        return data
                    msg = decode(data)
                    buffered[0] = buf_len() > 0
                    if msg is not None:
                        note(msg)
                        return msg
                    if buffered[0]:
                        return recv(deadline)
                now = monotonic()

        def release() -> None:
            if timeo:
                try:
                    set_timeo(socket.SOL_SOCKET, socket.SO_RCVTIMEO, _RCVTIMEO.pack(0, 0))
                    sock.settimeout(prev_timeout)
                except OSError:  # closed meanwhile
                    pass
        return recv, release

    def _recv_datagram(self, blocking: bool, timeout: float | None):
        """``recv_match`` for a UDP link, one datagram at a time, without pymavlink's layers.

        Mission messages in single-frame datagrams are decoded by :mod:`uavspline.mavlink.wire`;
        everything else goes through pymavlink's parser and ``post_message`` exactly as
        ``mavudp.recv_msg`` does. The socket bookkeeping of ``mavudp.recv`` (the peers a
        ``udpin`` link answers, a broadcast link's peer) is kept. Waits in ``poll`` before
        reading (after a request the answer is rarely there yet), never in a sleep loop.
        """
        conn = self.conn
        sock = conn.port
        deadline = None if timeout is None else time.monotonic() + timeout
        poller = self._poller
        if poller is None:
            poller = self._poller = select.poll()
            poller.register(sock, select.POLLIN)
        while True:
            if blocking:  # wait first: after a request, the answer is rarely there yet
                if deadline is None:
                    poller.poll()
                else:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        return None
                    if not poller.poll(math.ceil(left * 1000)):
                        continue  # timed out: the deadline check above ends it
            try:
                data, addr = sock.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                if not blocking:
                    return None
                continue
            if conn.udp_server:
                conn.clients.add(addr)
                conn.clients_last_alive[addr] = time.time()
            elif conn.broadcast:
                conn.last_address = addr
            msg = self.decode_datagram(data)
            if msg is not None:
                return msg

    def decode_datagram(self, data: bytes):
        """The message in a datagram of this UDP link (None if it holds none), decoded and
        noted as :meth:`recv_match` would (:mod:`uavspline.mavlink.wire` for a mission message, else
        pymavlink's parser and ``post_message``); also for a frame :meth:`frame_receiver`
        handed over that the caller does not take after all (bad CRC, another vehicle's...)."""
        msg = self._reader.decode(data)
        if msg is not None:
            return msg
        conn = self.conn
        if conn.first_byte:
            conn.auto_mavlink_version(data)
        msg = conn.mav.parse_char(data)
        if msg is not None:
            conn.post_message(msg)
        return msg

    def discard_pending(self, limit: int = 10000) -> int:
        """Drop the messages already queued (stale ones of an earlier transfer); return how many.

        On a UDP link the datagrams are dropped undecoded (the vehicle's MISSION_CURRENT and
        telemetry after a transfer would each cost a pass through pymavlink's parser, on the
        critical path of the next transfer's first message), except heartbeats, which keep the
        vehicle state fresh; the peers a ``udpin`` link answers are still noted. Other links:
        ``recv_match(blocking=False)`` until nothing is left.
        """
        if self._reader is None or self.conn.mav.buf_len():
            for i in range(limit):
                if self.recv_match(blocking=False) is None:
                    return i
            return limit
        conn = self.conn
        sock = conn.port
        for i in range(limit):
            try:
                data, addr = sock.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return i
            if conn.udp_server:
                conn.clients.add(addr)
                conn.clients_last_alive[addr] = time.time()
            elif conn.broadcast:
                conn.last_address = addr
            # a MAVLink 2 frame of msgid 0 (HEARTBEAT), or anything not MAVLink 2: decode it
            if len(data) < 10 or data[0] != 0xFD or not (data[7] | data[8] | data[9]):
                if conn.first_byte:
                    conn.auto_mavlink_version(data)
                msg = conn.mav.parse_char(data)
                if msg is not None:
                    conn.post_message(msg)
                    self._note_heartbeat(msg)
        return limit

    def _note_heartbeat(self, msg) -> None:
        if (msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == self.target_system
                and msg.get_srcComponent() == self.target_component):
            self.state = VehicleState(msg.autopilot, msg.type, msg.base_mode, msg.custom_mode,
                                      msg.system_status)

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # closing a half-open serial port must not mask the real error
            pass

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_connection(url: str, baud: int = 57600, source_system: int = DEFAULT_SOURCE_SYSTEM,
                    source_component: int = DEFAULT_SOURCE_COMPONENT):
    """Open a pymavlink connection with clear :class:`LinkError`\\ s.

    A ``udpin:``/``udp:`` listener is bound *without* ``SO_REUSEADDR`` (see
    :func:`_open_udp_listener`): pymavlink sets it, and on Linux two UDP sockets that both set it
    share a port silently, so a second listener would neither fail nor hear the vehicle (the
    kernel hands each datagram to one of them). ``tcp:`` tries once (pymavlink's retries print to
    stdout and sleep); a serial device must exist and be a character device.
    """
    if not url:
        raise LinkError("no connection string given (e.g. udpin:0.0.0.0:14550)")
    scheme = url.split(":", 1)[0]
    is_net = scheme in ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin")
    if not is_net:
        device = url.split(",")[0]
        if not os.path.exists(device):
            raise LinkError(f"serial device {device} does not exist (is the radio plugged in?)")
        if not stat.S_ISCHR(os.stat(device).st_mode):
            # pymavlink would open a regular file as a log and replay it
            raise LinkError(f"{device} is not a serial device (a telemetry radio is e.g. "
                            f"/dev/ttyUSB0; a network link is udpin:HOST:PORT or tcp:HOST:PORT)")
    try:
        if scheme in ("udpin", "udp") and os.name != "nt":  # Windows: udpout binds too
            return _open_udp_listener(url.split(":", 1)[1], source_system, source_component)
        return mavutil.mavlink_connection(url, baud=baud, source_system=source_system,
                                          source_component=source_component, autoreconnect=False,
                                          retries=0)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(f"{url}: port {_port_of(url)} is already in use (another ground "
                            f"station, MAVProxy or uavspline is listening on it)") from None
        if exc.errno in (errno.ECONNREFUSED,):
            raise LinkError(f"{url}: connection refused (nothing listens on port "
                            f"{_port_of(url)})") from None
        if exc.errno == errno.ENOENT:
            raise LinkError(f"serial device {url.split(',')[0]} does not exist "
                            f"(is the radio plugged in?)") from None
        raise LinkError(f"{url}: cannot open: {exc.strerror or exc}") from None
    except Exception as exc:  # pyserial's SerialException, bad host names, ...
        raise LinkError(f"{url}: cannot open: {exc}") from None


def _port_of(url: str) -> str:
    return url.rsplit(":", 1)[-1]


def _open_udp_listener(hostport: str, source_system: int, source_component: int):
    """A pymavlink ``udpin`` link whose socket is bound exclusively (no ``SO_REUSEADDR``).

    The socket is bound first, so the bind itself is the check (no window in which another
    listener could slip in between a probe and the real bind, and none in which we would share
    the port and take datagrams meant for the process that holds it); pymavlink's ``mavudp`` is
    then built unbound (``input=False`` binds nothing on Linux) and given this socket as its port,
    as the ``udpin`` server it would have been. Without ``SO_REUSEADDR`` a listener started
    after us also fails instead of sharing our port.
    """
    host, sep, port_text = hostport.rpartition(":")
    if not sep or not port_text.isdigit():
        raise ValueError("UDP ports must be specified as host:port")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, int(port_text)))
        sock.setblocking(False)
        conn = mavutil.mavudp(hostport, input=False, source_system=source_system,
                              source_component=source_component)
    except BaseException:
        sock.close()
        raise
    conn.port.close()  # the unbound socket pymavlink made for sending
    conn.port = sock
    conn.fd = sock.fileno()
    conn.udp_server = True  # answer the peers we hear from, as a udpin link does
    return conn


def wait_vehicle(conn, timeout_s: float = 10.0, target_system: int | None = None,
                 url: str = ""):
    """Wait for the first autopilot heartbeat; return (sysid, compid, VehicleState).

    With ``target_system`` only that system's autopilot heartbeat counts; the others are noted,
    so that the error when it never appears names the system ids that were heard.
    Sends our heartbeat every second meanwhile (a ``udpout`` peer learns our address from it).
    """
    deadline = time.monotonic() + timeout_s
    last_hb = 0.0
    heard: dict[int, set[int]] = {}  # sysid -> compids of autopilot heartbeats heard
    others: set[int] = set()  # sysids of non-autopilot heartbeats (ground stations, cameras)
    while True:
        now = time.monotonic()
        if now >= deadline:
            raise LinkError(_no_vehicle_message(url, timeout_s, target_system, heard, others))
        if now - last_hb >= 1.0:
            try:
                conn.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except OSError:
                pass
            last_hb = now
        msg = conn.recv_match(type="HEARTBEAT", blocking=True,
                              timeout=min(0.5, max(0.01, deadline - now)))
        if msg is None:
            continue
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type == MAV_TYPE_GCS:
            if sysid != conn.mav.srcSystem:
                others.add(sysid)
            continue
        if target_system is not None and sysid != target_system:
            heard.setdefault(sysid, set()).add(compid)
            continue
        return (sysid, compid,
                VehicleState(msg.autopilot, msg.type, msg.base_mode, msg.custom_mode,
                             msg.system_status))


def _no_vehicle_message(url: str, timeout_s: float, target_system: int | None,
                        heard: dict[int, set[int]], others: set[int]) -> str:
    who = "" if target_system is None else f" with system id {target_system}"
    text = f"no heartbeat from a vehicle{who} on {url or 'the link'} within {timeout_s:g} s"
    if heard:
        ids = ", ".join(f"{s} (component {', '.join(str(c) for c in sorted(heard[s]))})"
                        for s in sorted(heard))
        text += f"; heard autopilot system ids: {ids} (choose one with --target-system)"
    elif target_system is not None:
        text += "; heard no other autopilot either"
    if others:
        text += f"; non-autopilot system ids: {', '.join(str(s) for s in sorted(others))}"
    return text


def connect(url: str, baud: int = 57600, source_system: int = DEFAULT_SOURCE_SYSTEM,
            source_component: int = DEFAULT_SOURCE_COMPONENT, target_system: int | None = None,
            heartbeat_timeout_s: float = 10.0) -> Link:
    """Open ``url`` and wait for an autopilot; return a :class:`Link` aimed at it.

    Raises
    ------
    LinkError
        The port is in use, the serial device is missing, or no autopilot heartbeat came
        within ``heartbeat_timeout_s``.
    """
    conn = open_connection(url, baud=baud, source_system=source_system,
                           source_component=source_component)
    try:
        sysid, compid, state = wait_vehicle(conn, heartbeat_timeout_s, target_system, url)
    except BaseException:
        conn.close()
        raise
    return Link(conn, sysid, compid, state, url=url)
