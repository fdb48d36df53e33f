"""Real ArduPlane SITL in the loop: boot an instance, fly a mission, record a two-way .tlog.

The harness runs a user's own ArduPlane SITL binary (ArduPilot's firmware built for its
software-in-the-loop board, ``./waf plane``; it drives ArduPilot's built-in ``plane`` flight
model) as a context-managed :class:`SitlInstance`:

1. :func:`find_binary`: the path given, else ``$UAVSPLINE_SITL_BINARY``; nothing else is
   guessed (the tests pass ``../shared/sitl/arduplane`` themselves). :func:`find_defaults`: the
   ``--defaults`` parameter file given, else ``$UAVSPLINE_SITL_DEFAULTS``, else ``plane.parm``
   next to the binary (ArduPilot's ``Tools/autotest/models/plane.parm``: RC ranges, flight-mode
   channels, INS calibration; without it the model will not arm).
2. :func:`allocate_instance`: the first instance number ``I`` whose lock file
   (``$TMPDIR/uavspline-sitl-I.lock``, ``flock``-ed for the instance's life, so parallel pytest
   workers and other users' runs never pick the same one) is free and whose TCP ports
   ``5760+10·I`` (SERIAL0) and ``5762+10·I`` (SERIAL1) nobody listens on (instances started by
   other tools hold no lock). The lock dies with the process that holds it.
3. Boot in a fresh temporary working directory (SITL writes ``eeprom.bin``, ``logs/``,
   ``terrain/`` there) with ``--model plane --speedup S --defaults PARM --home
   lat,lon,alt,hdg -I N -w``, its own session (a Ctrl-C in the terminal reaches us, not it: we
   stop it in order) and, on Linux, a parent-death signal (SIGTERM if we die without cleaning up).
4. Connect on SERIAL0 (``tcp:127.0.0.1:5760+10·I``) with :func:`uavspline.mavlink.link.connect`, through
   a :class:`Serial0Buffer` that always reads it (SITL blocks on a full TCP socket); every
   frame both ways is written to a standard ``.tlog`` (8-byte big-endian µs wall-clock time, then
   the raw MAVLink 2 frame), readable by ``pymavlink.mavutil.mavlink_connection`` and
   :func:`uavspline.mavlink.logs.read_tlog`. Request the streams of :data:`STREAMS` at 10 Hz (flight
   time); wait until the mission protocol answers and the vehicle has its home (GPS fix: mission
   item 0 is the home from then on); slow down to :data:`TRANSFER_SPEEDUP` until a flight.
5. :meth:`SitlInstance.set_params`, :meth:`~SitlInstance.upload` (through
   :mod:`uavspline.mavlink.transfer`: the product's own upload and read-back verification),
   :meth:`~SitlInstance.arm` (retried until the EKF and GPS are ready), AUTO (custom mode 10),
   :meth:`~SitlInstance.fly` until the mission is over (AUTO left: ArduPlane switches to RTL at
   "Mission complete"), the vehicle disarms after landing, or a flight-time limit passes.
6. :meth:`SitlInstance.stop`: SIGTERM to the process id (SIGKILL after 5 s), the working
   directory removed, the lock released; run by the context manager, at interpreter exit
   (``atexit``) and on SIGTERM to us, for every instance still running.

While an instance runs, a second client reaches it on SERIAL1 (:attr:`SitlInstance.serial1_url`):
the product's main job ``uavspline process --connect tcp:127.0.0.1:5762+10·I`` talks to the live
autopilot there. :func:`fly_mission` puts the steps together for one mission.

Times: the simulation runs ``speedup`` times faster than the wall clock, so every flight-time
quantity (limits, the flight's duration) is read from the vehicle's own ``time_boot_ms``;
only the stall guards are wall-clock.
"""
from __future__ import annotations

import atexit
import fcntl
import math
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from uavspline.errors import SitlError, SitlFlightError
from uavspline.mission.model import NAV_TAKEOFF, NAV_VTOL_TAKEOFF, Mission

BINARY_ENV = "UAVSPLINE_SITL_BINARY"
DEFAULTS_ENV = "UAVSPLINE_SITL_DEFAULTS"
#: ``FIRST-LAST`` instance numbers the finder may use (default :data:`DEFAULT_INSTANCES`).
INSTANCES_ENV = "UAVSPLINE_SITL_INSTANCES"
DEFAULT_INSTANCES = range(100, 200)
SERIAL0_BASE_PORT = 5760
SERIAL1_BASE_PORT = 5762
ARDUPLANE_MODE_AUTO = 10
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MSG_HOME_POSITION = 242
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_PARAM_TYPE_REAL32 = 9

#: Telemetry the flights record, and the scoring reads (message id, rate in Hz of flight time).
STREAMS: tuple[tuple[str, int, float], ...] = (
    ("GLOBAL_POSITION_INT", 33, 10.0),
    ("ATTITUDE", 30, 10.0),
    ("MISSION_CURRENT", 42, 10.0),
    ("NAV_CONTROLLER_OUTPUT", 62, 10.0),
    ("VFR_HUD", 74, 10.0),
    ("GPS_RAW_INT", 24, 5.0),
    ("SYS_STATUS", 1, 2.0),
)

#: Parameters every flight sets unless the caller overrides them: the roll limit the project's
#: issues measure with (plane.parm has 65), landing after RTL where the mission has a
#: DO_LAND_START, and no DataFlash logging (the .tlog is the record; logs would fill the
#: temporary directory at high speedup).
FLIGHT_DEFAULTS: dict[str, float] = {"ROLL_LIMIT_DEG": 45.0, "RTL_AUTOLAND": 1.0, "LOG_BITMASK": 0.0}

#: Simulation speed while missions are transferred. ArduPlane's protocol timeouts run in flight
#: time: at speedup 30 it cancels an upload it has waited 8 s / 30 = 0.27 s (wall) for, which a
#: ground station on a loaded machine misses (cancelled at seq 0, measured); at 5 the timeout is
#: 1.6 s and a 600-item upload takes 4.2 s (2.1 s at 30, 12.5 s at 1: it paces its requests in
#: flight time). Changed at run time through SIM_SPEEDUP.
TRANSFER_SPEEDUP = 5.0


# --------------------------------------------------------------------------------------------
# finding things
# --------------------------------------------------------------------------------------------

def find_binary(binary: str | os.PathLike | None = None) -> Path:
    """The ArduPlane SITL executable: ``binary``, else ``$UAVSPLINE_SITL_BINARY``.

    Raises
    ------
    SitlError
        Neither is given, or the file is missing or not executable (the message names it).
    """
    where = "--binary"
    if binary is None or str(binary) == "":
        binary = os.environ.get(BINARY_ENV) or None
        where = f"${BINARY_ENV}"
    if binary is None:
        raise SitlError(f"no ArduPlane SITL binary: give --binary PATH or set {BINARY_ENV} "
                        "(build one with ArduPilot's './waf configure --board sitl && ./waf plane')")
    path = Path(binary).expanduser()
    if not path.exists():
        raise SitlError(f"ArduPlane SITL binary {path} ({where}) does not exist")
    if not path.is_file() or not os.access(path, os.X_OK):
        raise SitlError(f"ArduPlane SITL binary {path} ({where}) is not an executable file")
    return path.resolve()


def find_defaults(binary: Path, defaults: str | os.PathLike | None = None) -> Path | None:
    """The ``--defaults`` parameter file: ``defaults``, ``$UAVSPLINE_SITL_DEFAULTS``, else
    ``plane.parm`` next to the binary; None when there is none (SITL's built-in defaults).

    Raises
    ------
    SitlError
        A file given (argument or environment) that does not exist.
    """
    given = defaults if defaults not in (None, "") else os.environ.get(DEFAULTS_ENV) or None
    if given is not None:
        path = Path(given).expanduser()
        if not path.is_file():
            raise SitlError(f"SITL defaults file {path} does not exist")
        return path.resolve()
    beside = Path(binary).parent / "plane.parm"
    return beside.resolve() if beside.is_file() else None


def serial0_port(instance: int) -> int:
    return SERIAL0_BASE_PORT + 10 * int(instance)


def serial1_port(instance: int) -> int:
    return SERIAL1_BASE_PORT + 10 * int(instance)


def _port_free(port: int) -> bool:
    """Nobody listens on 127.0.0.1:port (SO_REUSEADDR: a TIME_WAIT left by the last flight on
    this instance does not count; a listener, even on 0.0.0.0, makes the bind fail)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def _instance_range() -> range:
    spec = os.environ.get(INSTANCES_ENV, "").strip()
    if not spec:
        return DEFAULT_INSTANCES
    try:
        lo, _, hi = spec.partition("-")
        first, last = int(lo), int(hi or lo)
    except ValueError:
        raise SitlError(f"${INSTANCES_ENV}={spec!r}: expected FIRST-LAST, e.g. 10-19") from None
    if not (0 <= first <= last <= 600):
        raise SitlError(f"${INSTANCES_ENV}={spec!r}: expected 0 <= FIRST <= LAST <= 600")
    return range(first, last + 1)


class InstanceLock:
    """An exclusive claim on one SITL instance number, held until :meth:`release`.

    A ``flock`` on ``$TMPDIR/uavspline-sitl-I.lock``: per open file, so two threads or two
    processes never hold the same number, and the kernel drops it when the holder dies.
    """

    def __init__(self, instance: int, fd: int, path: Path):
        self.instance = int(instance)
        self._fd = fd
        self.path = path

    def release(self) -> None:
        if self._fd is not None:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None


def allocate_instance(candidates: range | None = None) -> InstanceLock:
    """Claim the first free instance number (lock free, SERIAL0 and SERIAL1 ports free).

    Parameters
    ----------
    candidates : range or None
        Instance numbers to try; default ``$UAVSPLINE_SITL_INSTANCES`` or 100-199 (clear of the fixed instances people type by hand, 0-99).

    Raises
    ------
    SitlError
        Every candidate is locked or its ports are taken.
    """
    rng = _instance_range() if candidates is None else candidates
    lock_dir = Path(tempfile.gettempdir())
    for i in rng:
        path = lock_dir / f"uavspline-sitl-{i}.lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            continue  # another user's lock file we may not open: theirs
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if _port_free(serial0_port(i)) and _port_free(serial1_port(i)):
            return InstanceLock(i, fd, path)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
    raise SitlError(f"no free SITL instance in {rng.start}-{rng.stop - 1} (each needs TCP ports "
                    f"{SERIAL0_BASE_PORT}+10*I and {SERIAL1_BASE_PORT}+10*I free)")


@dataclass(frozen=True)
class Home:
    """Where SITL boots: position (AMSL altitude) and the aircraft's heading."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_deg: float
    source: str  # "home item" or "first positioned item"

    def arg(self) -> str:
        """The ``--home`` argument, ``lat,lon,alt,hdg``."""
        return f"{self.lat_deg:.8f},{self.lon_deg:.8f},{self.alt_m:.2f},{self.heading_deg:.1f}"


def mission_home(mission: Mission) -> Home:
    """The home a mission is flown from: its own home item when usable (a position other than
    0/0), else its first positioned item (docs/fidelity.md). The altitude is the home item's
    when it is AMSL (frame 0/5), else 0; the heading points along the first leg flown (from
    home to the first positioned item after a takeoff), so a takeoff climbs out towards it.

    Raises
    ------
    SitlError
        The mission has no position at all.
    """
    from uavspline.mission.model import FRAME_ALT_REFERENCE

    home = mission.home
    positioned = [it for it in mission.items if it.has_position and not (mission.has_home and it.seq == 0)]
    usable = (home is not None and math.isfinite(home.lat_deg) and math.isfinite(home.lon_deg)
              and not (home.lat_deg == 0.0 and home.lon_deg == 0.0)
              and -90 <= home.lat_deg <= 90 and -180 <= home.lon_deg <= 180)
    if usable:
        lat, lon, source = home.lat_deg, home.lon_deg, "home item"
        alt = home.alt_m if (FRAME_ALT_REFERENCE.get(home.frame) == "amsl" and math.isfinite(home.alt_m)) else 0.0
    elif positioned:
        first = positioned[0]
        lat, lon, source = first.lat_deg, first.lon_deg, "first positioned item"
        alt = first.alt_m if FRAME_ALT_REFERENCE.get(first.frame) == "amsl" else 0.0
    else:
        raise SitlError("the mission has no positioned item to boot SITL at")
    ahead = [it for it in positioned if it.command not in (NAV_TAKEOFF, NAV_VTOL_TAKEOFF)
             and (it.lat_deg, it.lon_deg) != (lat, lon)]
    heading = 0.0
    if ahead:
        from uavspline.mission.geo import LocalFrame

        e, n, _ = LocalFrame(lat, lon).geodetic_to_enu([ahead[0].lat_deg], [ahead[0].lon_deg])
        heading = math.degrees(math.atan2(float(e[0]), float(n[0]))) % 360.0
    return Home(float(lat), float(lon), float(alt), float(heading), source)


# --------------------------------------------------------------------------------------------
# the .tlog
# --------------------------------------------------------------------------------------------

class TlogWriter:
    """A standard two-way telemetry log: each frame as 8 bytes of big-endian µs since 1970,
    then the raw MAVLink frame. Attached to a pymavlink connection it records what the
    connection receives (pymavlink's ``logfile`` hook, fed by its parser) and what it sends
    (its ``write``, through which every ``*_send`` and :mod:`uavspline.mavlink.wire` goes)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._fh = open(self.path, "wb")
        self._lock = threading.Lock()
        self.frames = 0

    def write(self, stamped: bytes) -> None:  # pymavlink's logfile interface: stamp + frame
        with self._lock:
            if self._fh is not None:
                self._fh.write(stamped)
                self.frames += 1

    def record(self, frame: bytes) -> None:
        self.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(frame))

    def attach(self, conn) -> None:
        conn.logfile = self
        send = conn.write

        def write(buf):
            self.record(buf)
            return send(buf)

        conn.write = write  # an instance attribute: MAVLink.send's self.file.write finds it

    def flush(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.flush()

    def close(self) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None


# --------------------------------------------------------------------------------------------
# SERIAL0, always read
# --------------------------------------------------------------------------------------------

#: Send buffer of the hop's side towards our link: small, so that telemetry not yet read waits in
#: the hop (dropped at once by :meth:`Serial0Buffer.discard`) rather than in the kernel. (The
#: link's own receive buffer is left to the kernel: shrinking it on a connected socket stalled
#: the stream for good, a zero window never reopened; :meth:`SitlInstance.discard_pending`
#: drops what it holds unparsed instead.)
KERNEL_BUFFER_BYTES = 64 * 1024


class Serial0Buffer:
    """A TCP hop between SITL's SERIAL0 and our link that always reads what SITL sends.

    ArduPlane SITL writes its TCP ports blocking: when the client stops reading (a link left idle
    while ``process`` works on SERIAL1, a session-scoped test instance between tests) the socket
    buffer fills in about 40 s at speedup 30 and the whole simulator stops, SERIAL1 included
    (measured). This thread reads SERIAL0 at all times and holds what our link has not read yet,
    up to ``cap_bytes`` (older bytes are dropped: a gap the MAVLink parser resyncs over, as after a
    radio dropout); what we send goes straight through. 127.0.0.1 only.
    """

    def __init__(self, upstream_port: int, cap_bytes: int = 8 << 20):
        self.upstream_port = int(upstream_port)
        self.cap_bytes = int(cap_bytes)
        self.dropped_bytes = 0
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.bind(("127.0.0.1", 0))
        self._listen.listen(1)
        self.port = self._listen.getsockname()[1]
        self._up: socket.socket | None = None
        self._stop = threading.Event()
        self._discard = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def discard(self, timeout_s: float = 1.0) -> None:
        """Drop what is held for our link (stale telemetry of an idle spell), and wait until done."""
        if self._thread is None or not self._thread.is_alive():
            return
        self._discard.set()
        deadline = time.monotonic() + timeout_s
        while self._discard.is_set() and time.monotonic() < deadline:
            time.sleep(0.005)

    def connect_upstream(self) -> None:
        """Connect to SITL's SERIAL0 (raises OSError while it does not listen yet)."""
        self._up = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=2.0)
        self._up.settimeout(None)
        self._thread = threading.Thread(target=self._run, name=f"sitl-serial0-{self.upstream_port}",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import select

        up = self._up
        client = None
        pending = bytearray()
        try:
            while not self._stop.is_set():
                if self._discard.is_set():
                    self.dropped_bytes += len(pending)
                    pending.clear()
                    self._discard.clear()
                rlist = [up, self._listen] if client is None else [up, client]
                wlist = [client] if (client is not None and pending) else []
                ready, writable, _ = select.select(rlist, wlist, [], 0.02)
                for s in ready:
                    if s is self._listen:
                        client, _ = self._listen.accept()
                        client.setblocking(False)
                        # keep the backlog here, where discard() reaches it, not in the kernel
                        client.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, KERNEL_BUFFER_BYTES)
                        continue
                    data = s.recv(65536)
                    if not data:
                        return  # SITL or our link closed: the hop is over
                    if s is up:
                        pending += data
                        if len(pending) > self.cap_bytes:
                            cut = len(pending) - self.cap_bytes
                            del pending[:cut]
                            self.dropped_bytes += cut
                    else:
                        up.sendall(data)
                if writable and pending:
                    try:
                        n = client.send(pending)
                    except BlockingIOError:
                        n = 0
                    del pending[:n]
        except OSError:
            return
        finally:
            for s in (client, up):
                if s is not None:
                    try:
                        s.close()
                    except OSError:
                        pass

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        elif self._up is not None:
            self._up.close()
        self._listen.close()


# --------------------------------------------------------------------------------------------
# cleanup of every instance still running
# --------------------------------------------------------------------------------------------

_LIVE: "weakref.WeakSet[SitlInstance]" = weakref.WeakSet()
_HANDLERS_INSTALLED = False


def _stop_all() -> None:
    for inst in list(_LIVE):
        try:
            inst.stop()
        except Exception:  # at exit: stop the others whatever one of them does
            pass


def _on_sigterm(signum, frame):  # pragma: no cover - exercised by a subprocess test
    _stop_all()
    raise SystemExit(128 + signum)


def _install_cleanup() -> None:
    global _HANDLERS_INSTALLED
    if _HANDLERS_INSTALLED:
        return
    _HANDLERS_INSTALLED = True
    atexit.register(_stop_all)
    if threading.current_thread() is threading.main_thread():
        try:
            if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
                signal.signal(signal.SIGTERM, _on_sigterm)
        except (ValueError, OSError):
            pass


def _parent_death_signal():
    """preexec_fn: SIGTERM the child when its parent thread dies (Linux ``prctl``)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:
        return None

    def set_pdeathsig():
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG

    return set_pdeathsig


# --------------------------------------------------------------------------------------------
# the instance
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FlightRecord:
    """What one flight did (flight times from the vehicle's ``time_boot_ms``).

    ``end`` is ``"mission complete"`` (AUTO left by the vehicle, ArduPlane's RTL at the end of
    its mission), ``"disarmed"`` (after a landing), ``"time limit"`` or ``"mode changed"``
    (AUTO left for another mode without the "Mission complete" text).
    """

    end: str
    auto_start_s: float
    end_s: float
    position_samples: int
    statustexts: tuple[str, ...] = ()

    @property
    def flight_time_s(self) -> float:
        """Flight time in AUTO."""
        return self.end_s - self.auto_start_s


class SitlInstance:
    """One running ArduPlane SITL, reached on SERIAL0 through :attr:`link`; a context manager.

    Parameters
    ----------
    binary : path or None
        The executable (see :func:`find_binary`).
    home : Home or (lat, lon, alt_m, heading_deg)
        Where the aircraft boots; default ArduPilot's CMAC field.
    speedup : float
        Simulation speed over the wall clock (20-40 for tests) at boot and in flight; while
        missions are transferred in between, at most :data:`TRANSFER_SPEEDUP`.
    defaults : path or None
        The ``--defaults`` parameter file (see :func:`find_defaults`).
    instance : int or None
        The instance number; default the first free one (:func:`allocate_instance`).
    tlog : path or None
        Record the SERIAL0 traffic here; default ``flight.tlog`` in the working directory
        (removed with it).

    keep_workdir : bool
        Leave the temporary working directory in place at stop (for debugging).
    boot_timeout_s : float
        Wall-clock time the binary may take to listen and to answer the mission protocol.
    log : callable(str) or None
        Progress messages.
    """

    def __init__(self, binary: str | os.PathLike | None = None, home: Home | tuple | None = None,
                 speedup: float = 20.0, defaults: str | os.PathLike | None = None,
                 instance: int | None = None, tlog: str | os.PathLike | None = None,
                 keep_workdir: bool = False, boot_timeout_s: float = 60.0,
                 log: Callable[[str], None] | None = None):
        self.binary = find_binary(binary)
        self.defaults = find_defaults(self.binary, defaults)
        if home is None:
            home = Home(-35.363262, 149.165237, 584.0, 353.0, "default (CMAC)")
        elif not isinstance(home, Home):
            lat, lon, alt, hdg = (float(v) for v in home)
            home = Home(lat, lon, alt, hdg, "argument")
        self.home = home
        if not (math.isfinite(speedup) and speedup > 0):
            raise SitlError(f"speedup must be a positive number, got {speedup}")
        self.speedup = float(speedup)
        self._want_instance = instance
        self._tlog_path = None if tlog is None else Path(tlog)
        self.keep_workdir = keep_workdir
        self.boot_timeout_s = float(boot_timeout_s)
        self._log = log
        self.instance: int | None = None
        self.workdir: Path | None = None
        self.proc: subprocess.Popen | None = None
        self.link = None
        self.tlog: TlogWriter | None = None
        self._lock: InstanceLock | None = None
        self._serial0: Serial0Buffer | None = None
        self._output = None
        self._stopped = False

    # ---- identity -------------------------------------------------------------------------

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    @property
    def serial0_url(self) -> str:
        return f"tcp:127.0.0.1:{serial0_port(self.instance)}"

    @property
    def serial1_url(self) -> str:
        """Where a second client (``uavspline process --connect URL``) reaches the vehicle."""
        return f"tcp:127.0.0.1:{serial1_port(self.instance)}"

    @property
    def tlog_path(self) -> Path | None:
        return None if self.tlog is None else self.tlog.path

    def _say(self, text: str) -> None:
        if self._log is not None:
            self._log(text)

    # ---- life -----------------------------------------------------------------------------

    def __enter__(self) -> "SitlInstance":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> "SitlInstance":
        """Claim an instance, boot, connect, wait for the mission protocol, request streams.

        Raises
        ------
        SitlError
            The binary will not start, exits, or does not listen / answer in time. Nothing is
            left running.
        """
        if self._stopped:  # stopped (e.g. by a Ctrl-C in another thread) before it started
            raise SitlFlightError("SITL instance stopped before it started")
        _install_cleanup()
        try:
            self._boot()
            self._connect()
        except BaseException:
            self.stop()
            raise
        return self

    def _boot(self) -> None:
        if self._want_instance is not None:
            self._lock = allocate_instance(range(self._want_instance, self._want_instance + 1))
        else:
            self._lock = allocate_instance()
        self.instance = self._lock.instance
        self.workdir = Path(tempfile.mkdtemp(prefix=f"uavspline-sitl{self.instance}-"))
        cmd = [str(self.binary), "--model", "plane", "--speedup", f"{self.speedup:g}",
               "--home", self.home.arg(), "-I", str(self.instance), "-w"]
        if self.defaults is not None:
            cmd[3:3] = ["--defaults", str(self.defaults)]
        self._output = open(self.workdir / "sitl-output.txt", "wb")
        try:
            self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdin=subprocess.DEVNULL,
                                         stdout=self._output, stderr=subprocess.STDOUT,
                                         start_new_session=True, preexec_fn=_parent_death_signal())
        except OSError as exc:
            raise SitlError(f"ArduPlane SITL binary {self.binary} will not start: "
                            f"{exc.strerror or exc}") from None
        _LIVE.add(self)
        self._say(f"sitl: instance {self.instance} (pid {self.proc.pid}, {self.workdir}), home "
                  f"{self.home.lat_deg:.6f}, {self.home.lon_deg:.6f} ({self.home.source}), "
                  f"speedup {self.speedup:g}")

    def _last_output(self) -> str:
        try:
            if self._output is not None:
                self._output.flush()
            text = (self.workdir / "sitl-output.txt").read_text(errors="replace").strip().splitlines()
        except OSError:
            return "(no output)"
        text = [t for t in text if t.strip()]
        return ("its last output: " + text[-1].strip()) if text else "(no output)"

    def _check_alive(self, stage: str) -> None:
        if self.proc is not None and self.proc.poll() is not None:
            cls = SitlError if stage == "boot" else SitlFlightError
            raise cls(f"ArduPlane SITL {self.binary} exited with code {self.proc.returncode} during "
                      f"{stage}: {self._last_output()}")

    def _connect(self) -> None:
        from uavspline.errors import LinkError
        from uavspline.mavlink.link import connect

        deadline = time.monotonic() + self.boot_timeout_s
        self._serial0 = Serial0Buffer(serial0_port(self.instance))
        while True:
            self._check_alive("boot")
            try:
                self._serial0.connect_upstream()
                break
            except OSError as exc:  # not listening yet: SITL opens SERIAL0 early in its boot
                if time.monotonic() > deadline:
                    raise SitlError(f"ArduPlane SITL {self.binary} does not listen on "
                                    f"{self.serial0_url} within {self.boot_timeout_s:g} s "
                                    f"({exc.strerror or exc}); {self._last_output()}") from None
                time.sleep(0.05)
        try:
            self.link = connect(self._serial0.url, heartbeat_timeout_s=max(1.0, deadline - time.monotonic()))
        except LinkError as exc:
            self._check_alive("boot")
            raise SitlError(f"ArduPlane SITL {self.binary} does not answer on {self.serial0_url}: "
                            f"{exc}; {self._last_output()}") from None
        path = self._tlog_path if self._tlog_path is not None else self.workdir / "flight.tlog"
        self.tlog = TlogWriter(path)
        self.tlog.attach(self.link.conn)
        self.request_streams()
        self._wait_mission_protocol(deadline)
        # ready as an aircraft on the field: a GPS fix and a home (mission item 0), reached at full
        # speed; then missions are transferred at TRANSFER_SPEEDUP until fly() speeds up again
        try:
            self.wait_home(max(1.0, deadline - time.monotonic()))
        except SitlFlightError as exc:
            raise SitlError(str(exc)) from None
        if self.speedup > TRANSFER_SPEEDUP:
            self.set_speedup(TRANSFER_SPEEDUP)

    def _wait_mission_protocol(self, deadline: float) -> None:
        from uavspline.errors import TransferError
        from uavspline.mavlink.transfer import TransferConfig, download_mission

        cfg = TransferConfig(reply_timeout_s=0.5, retries=2)
        while True:
            self._check_alive("boot")
            try:
                download_mission(self.link, cfg)
                return
            except TransferError as exc:
                if time.monotonic() > deadline:
                    raise SitlError(f"ArduPlane SITL on {self.serial0_url} does not answer the "
                                    f"mission protocol: {exc}") from None

    def stop(self) -> None:
        """Stop the simulator (SIGTERM to its pid, SIGKILL after 5 s), close the link and the
        tlog, remove the working directory, release the instance. Safe to call twice."""
        if self._stopped:
            return
        self._stopped = True
        _LIVE.discard(self)
        if self.link is not None:
            try:
                self.link.close()
            except Exception:
                pass
        if self._serial0 is not None:
            self._serial0.stop()
        if self.tlog is not None:
            self.tlog.close()
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.kill(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                try:
                    os.kill(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(timeout=5.0)
        if self._output is not None:
            self._output.close()
        if self.workdir is not None and not self.keep_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)
        if self._lock is not None:
            self._lock.release()

    # ---- vehicle set-up -------------------------------------------------------------------

    def _command_long(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.link.mav.command_long_send(self.link.target_system, self.link.target_component,
                                        command, 0, *p)

    def set_speedup(self, speedup: float) -> None:
        """Change the simulation speed now (SIM_SPEEDUP); e.g. :data:`TRANSFER_SPEEDUP` while
        missions are transferred, the instance's own :attr:`speedup` to fly."""
        if not (math.isfinite(speedup) and speedup > 0):
            raise SitlError(f"speedup must be a positive number, got {speedup}")
        self.set_params({"SIM_SPEEDUP": float(speedup)})

    def request_streams(self, streams=STREAMS) -> None:
        """Ask for each message at its rate (MAV_CMD_SET_MESSAGE_INTERVAL, flight time)."""
        for _name, msgid, hz in streams:
            self._command_long(MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz)

    def set_params(self, values: Mapping[str, float], timeout_s: float = 10.0) -> None:
        """Set parameters and wait until the vehicle echoes each one (PARAM_VALUE).

        Raises
        ------
        SitlFlightError
            A parameter the vehicle does not confirm within ``timeout_s`` (wall clock), with
            its name (an unknown name is never echoed).
        """
        todo = {str(k): float(v) for k, v in values.items()}
        self.discard_pending()
        deadline = time.monotonic() + timeout_s
        last_sent = 0.0
        while todo:
            now = time.monotonic()
            if now > deadline:
                raise SitlFlightError(f"SITL did not confirm parameter(s) "
                                      f"{', '.join(sorted(todo))} (unknown names?)")
            if now - last_sent > 1.0:
                for name, value in todo.items():
                    self.link.mav.param_set_send(self.link.target_system, self.link.target_component,
                                                 name.encode("ascii"), value, MAV_PARAM_TYPE_REAL32)
                last_sent = now
            msg = self.link.recv_match(blocking=True, timeout=0.2)
            if msg is None or msg.get_type() != "PARAM_VALUE":
                continue
            name = msg.param_id
            name = (name.decode("ascii", "replace") if isinstance(name, bytes) else str(name)).split("\x00")[0]
            if name in todo and math.isclose(float(msg.param_value), todo[name], rel_tol=1e-6, abs_tol=1e-6):
                del todo[name]

    def upload(self, mission: Mission, verify: bool = True, config=None, progress=None) -> None:
        """Upload ``mission`` with the product's transfer client (:mod:`uavspline.mavlink.transfer`),
        retried while the vehicle's mission storage is not ready; then verify it by read-back
        (``verify``). A mission without a home item gets one at the boot home."""
        from uavspline.errors import TransferError
        from uavspline.mission.home import with_home
        from uavspline.mavlink.transfer import TransferConfig, upload_mission, verify_mission

        if not mission.has_home:
            mission = with_home(mission, self.home.lat_deg, self.home.lon_deg, self.home.alt_m)
        cfg = config or TransferConfig()
        self.discard_pending()
        for attempt in range(3):
            try:
                upload_mission(self.link, mission, cfg, progress)
                break
            except TransferError:
                if attempt == 2:
                    raise
                time.sleep(0.5)
        if verify:
            verify_mission(self.link, mission, cfg)

    def download(self, config=None) -> Mission:
        """The mission the vehicle holds (its download goes into the tlog: the held mission)."""
        from uavspline.mavlink.transfer import TransferConfig, download_mission

        self.discard_pending()
        return download_mission(self.link, config or TransferConfig()).mission

    def discard_pending(self, max_s: float = 0.5) -> int:
        """Drop the telemetry that queued up while the link was idle, so that the next exchange
        is answered at once: ArduPlane cancels an upload it has waited 8 s of flight time for
        (1.6 s wall at speedup 5), and parsing a minute of stale telemetry takes longer. What the
        hop holds and what waits in the link's socket are dropped unparsed (pymavlink's parser
        restarts at the next frame); return the bytes dropped on the link's side."""
        dropped = 0
        sock = getattr(self.link.conn, "port", None)
        if self._serial0 is None or not isinstance(sock, socket.socket):
            end = time.monotonic() + max_s
            while time.monotonic() < end and self.link.recv_match(blocking=False) is not None:
                dropped += 1
            return dropped
        timeout = sock.gettimeout()
        sock.setblocking(False)
        end = time.monotonic() + max_s
        empty = 0
        try:
            while time.monotonic() < end and empty < 2:
                self._serial0.discard()
                try:
                    data = sock.recv(1 << 20)
                except (BlockingIOError, InterruptedError):
                    empty += 1  # nothing now: the hop may still hand over what it was sending
                    time.sleep(0.005)
                    continue
                if not data:
                    break
                empty = 0
                dropped += len(data)
        finally:
            sock.settimeout(timeout)
        mav = self.link.conn.mav
        mav.buf = bytearray()  # a partial frame of the dropped bytes: start afresh
        mav.buf_index = 0
        return dropped

    def _wait(self, pred, timeout_s: float, what: str, on_msg=None, resend=None,
              resend_every_s: float = 1.0):
        """Read messages until ``pred(msg)``; ``resend()`` every ``resend_every_s``."""
        deadline = time.monotonic() + timeout_s
        last = 0.0
        while True:
            self._check_alive(what)
            now = time.monotonic()
            if now > deadline:
                return None
            if resend is not None and now - last >= resend_every_s:
                resend()
                last = now
            msg = self.link.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            if on_msg is not None:
                on_msg(msg)
            if pred(msg):
                return msg

    def wait_home(self, timeout_s: float = 60.0):
        """Wait until the vehicle has a home (GPS fix, EKF origin): its HOME_POSITION, asked for
        every half second (MAV_CMD_REQUEST_MESSAGE). From then on mission item 0 is that home, as
        on a real aircraft on the field, so ``process`` and a download see where it takes off.

        Returns
        -------
        (lat_deg, lon_deg, alt_m)

        Raises
        ------
        SitlFlightError
            No home within ``timeout_s`` wall-clock seconds.
        """
        def has_home(msg):
            return msg.get_type() == "HOME_POSITION" and (msg.latitude != 0 or msg.longitude != 0)

        self.discard_pending()
        msg = self._wait(has_home, timeout_s, "waiting for home", None,
                         lambda: self._command_long(MAV_CMD_REQUEST_MESSAGE, MSG_HOME_POSITION), 0.5)
        if msg is None:
            raise SitlFlightError(f"SITL on {self.serial0_url} has no home position (GPS fix) after "
                                  f"{timeout_s:g} s")
        return msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3

    def arm(self, timeout_s: float = 60.0) -> None:
        """Arm, retrying while the pre-arm checks refuse (EKF / GPS not ready yet).

        Raises
        ------
        SitlFlightError
            Not armed within ``timeout_s`` wall-clock seconds; names the last refusal.
        """
        texts: list[str] = []

        def note(msg):
            if msg.get_type() == "STATUSTEXT":
                texts.append(str(msg.text).split("\x00")[0])

        def armed(msg):
            return (msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == self.link.target_system
                    and msg.get_srcComponent() == self.link.target_component
                    and bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED))

        ok = self._wait(armed, timeout_s, "arming", note,
                        lambda: self._command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 0.5)
        if ok is None:
            why = next((t for t in reversed(texts) if "arm" in t.lower() or "prearm" in t.lower()), None)
            hint = ""
            if why is not None and "terrain" in why.lower():
                # the mission has terrain-frame items (frame 10/11): ArduPlane needs terrain
                # tiles in its terrain/ folder or served by the ground station; neither is here
                hint = (" (the mission has terrain-relative items and this SITL has no terrain "
                        "data: fly it with those items in another frame)")
            raise SitlFlightError(f"SITL would not arm within {timeout_s:g} s"
                                  + (f": {why}" if why else "") + hint)

    def set_mode(self, custom_mode: int = ARDUPLANE_MODE_AUTO, timeout_s: float = 10.0) -> None:
        """Switch flight mode (MAV_CMD_DO_SET_MODE) and wait for the heartbeat to show it."""
        def shown(msg):
            return (msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == self.link.target_system
                    and msg.get_srcComponent() == self.link.target_component
                    and msg.custom_mode == custom_mode)

        ok = self._wait(shown, timeout_s, "mode change", None,
                        lambda: self._command_long(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                   custom_mode), 0.5)
        if ok is None:
            raise SitlFlightError(f"SITL did not switch to mode {custom_mode} within {timeout_s:g} s")

    def fly(self, time_limit_s: float | None = None, progress=None,
            stall_timeout_s: float = 20.0) -> FlightRecord:
        """Arm, AUTO, and fly until the mission is over or ``time_limit_s`` of flight time.

        Parameters
        ----------
        time_limit_s : float or None
            Flight time in AUTO after which the flight is stopped (missions that loop).
        progress : callable(done_s, total_s) or None
            Called with the flight time in AUTO as it advances.
        stall_timeout_s : float
            Wall-clock seconds without a position report before the flight is given up.

        Raises
        ------
        SitlFlightError
            Would not arm or take AUTO, stopped reporting, or exited.
        """
        ts, tc = self.link.target_system, self.link.target_component
        self.set_speedup(self.speedup)  # the instance waits at TRANSFER_SPEEDUP between flights
        self.arm()
        self.set_mode(ARDUPLANE_MODE_AUTO)
        texts: list[str] = []
        t_start = None
        t_now = None
        samples = 0
        last_pos_wall = time.monotonic()
        end = None
        linger_until = None  # AUTO left or disarmed: read on briefly for the texts that explain it
        while end is None or (linger_until is not None and time.monotonic() < linger_until):
            self._check_alive("flight")
            msg = self.link.recv_match(blocking=True, timeout=0.1)
            now = time.monotonic()
            if msg is None:
                if now - last_pos_wall > stall_timeout_s:
                    raise SitlFlightError(f"SITL on {self.serial0_url} sent no position for "
                                          f"{stall_timeout_s:g} s")
                continue
            kind = msg.get_type()
            if msg.get_srcSystem() != ts:
                continue
            if kind == "GLOBAL_POSITION_INT":
                t_now = msg.time_boot_ms / 1000.0
                if t_start is None:
                    t_start = t_now
                samples += 1
                last_pos_wall = now
                if progress is not None:
                    progress(t_now - t_start, time_limit_s)
                if end is None and time_limit_s is not None and t_now - t_start >= time_limit_s:
                    end = "time limit"
            elif kind == "STATUSTEXT":
                text = str(msg.text).split("\x00")[0]
                texts.append(text)
                self._say(f"sitl: {text}")
                if "mission complete" in text.lower() and end in (None, "mode changed"):
                    end, linger_until = "mission complete", None
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == tc and end is None:
                # ArduPlane's heartbeat can overtake the "Mission complete" text that goes with
                # the switch to RTL: linger half a second (wall) for it
                if not (msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED):
                    end, linger_until = "disarmed", now + 0.5
                elif msg.custom_mode != ARDUPLANE_MODE_AUTO:
                    end, linger_until = "mode changed", now + 0.5
        if t_start is None:
            raise SitlFlightError("SITL flew without reporting a position")
        self.tlog.flush()
        return FlightRecord(end, t_start, t_now, samples, tuple(texts))


# --------------------------------------------------------------------------------------------
# one mission, start to end
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SitlFlight:
    """One mission flown in SITL.

    Attributes
    ----------
    drawn : the mission as given.
    held : the mission the vehicle held when it flew (downloaded just before arming; that
        download is in the tlog).
    tlog_path : the recorded SERIAL0 traffic.
    record : the flight (:class:`FlightRecord`).
    home : where SITL booted.
    params : the parameters set before the flight.
    wall_s : wall-clock seconds from boot to stop.
    """

    drawn: Mission
    held: Mission
    tlog_path: Path
    record: FlightRecord
    home: Home
    params: Mapping[str, float]
    speedup: float
    wall_s: float
    prepared: object = field(default=None, compare=False)


def flight_params(params: Mapping[str, float] | None = None, wind_speed_m_s: float = 0.0,
                  wind_dir_deg: float = 0.0) -> dict[str, float]:
    """:data:`FLIGHT_DEFAULTS`, then ``params`` (a parameter file's), then the wind."""
    out = dict(FLIGHT_DEFAULTS)
    out.update({str(k): float(v) for k, v in (params or {}).items()})
    if wind_speed_m_s:
        out["SIM_WIND_SPD"] = float(wind_speed_m_s)
        out["SIM_WIND_DIR"] = float(wind_dir_deg)
    return out


def fly_mission(mission: Mission, tlog: str | os.PathLike, *, binary=None, defaults=None,
                speedup: float = 20.0, params: Mapping[str, float] | None = None,
                wind_speed_m_s: float = 0.0, wind_dir_deg: float = 0.0,
                time_limit_s: float | None = None, verify: bool = True,
                prepare: Callable[[SitlInstance], object] | None = None, progress=None,
                log: Callable[[str], None] | None = None, home: Home | None = None,
                on_instance: Callable[[SitlInstance], None] | None = None) -> SitlFlight:
    """Boot SITL at the mission's home, set parameters, wait for its home (GPS fix), upload,
    optionally ``prepare`` (e.g. run ``process`` over :attr:`SitlInstance.serial1_url`), download
    the held mission, fly, stop. The transfers run at :data:`TRANSFER_SPEEDUP` at most, the flight
    at ``speedup``.

    Parameters
    ----------
    mission : Mission
        Uploaded first (the drawn mission).
    tlog : path
        Where the flight's two-way telemetry log goes.
    prepare : callable(instance) -> object, optional
        Runs after the upload and before the held mission is read back; its result is kept in
        :attr:`SitlFlight.prepared`.
    on_instance : callable(instance), optional
        Gets the instance before it boots (so that another thread can :meth:`~SitlInstance.stop`
        it, e.g. on Ctrl-C: the flight then ends with an error at once).
    Other parameters: see :class:`SitlInstance`, :func:`flight_params`, :meth:`SitlInstance.fly`.

    Raises
    ------
    SitlError, SitlFlightError, TransferError
        Nothing is left running in any case.
    """
    t0 = time.monotonic()
    home = home or mission_home(mission)
    values = flight_params(params, wind_speed_m_s, wind_dir_deg)
    sitl = SitlInstance(binary, home=home, speedup=speedup, defaults=defaults, tlog=tlog, log=log)
    if on_instance is not None:
        on_instance(sitl)
    with sitl:
        sitl.set_params(values)
        sitl.upload(mission, verify=verify)
        if log is not None:
            log(f"sitl: uploaded {len(mission)} items")
        prepared = prepare(sitl) if prepare is not None else None
        held = sitl.download()
        record = sitl.fly(time_limit_s, progress)
        tlog_path = sitl.tlog_path
    return SitlFlight(mission, held, Path(tlog_path), record, home, values, speedup,
                      time.monotonic() - t0, prepared)


__all__ = [
    "FLIGHT_DEFAULTS", "TRANSFER_SPEEDUP", "FlightRecord", "Home", "InstanceLock", "SitlFlight", "SitlInstance",
    "STREAMS", "Serial0Buffer", "TlogWriter", "allocate_instance", "find_binary", "find_defaults", "flight_params",
    "fly_mission", "mission_home", "serial0_port", "serial1_port",
]
