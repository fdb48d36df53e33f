"""The built-in simulated vehicle: MAVSDK (PyPI ``mavsdk``, the native binding) as an autopilot.

A :class:`SimVehicle` is a real, separate implementation of the vehicle side of the MAVLink
mission protocol (MAVSDK's ``MissionRawServer``) plus a parameter server (``ParamServer``) and
heartbeats, listening on UDP. It is what ``uavspline sim`` runs, what
``uavspline process --connect sim`` starts in-process, and the peer the tests talk to.

MAVSDK's server keeps whatever mission was last uploaded and serves it on download; it has no
call to set a mission directly, so a preloaded mission is uploaded at start through a private
loopback connection with uavspline's own client and verified by download.

The vehicle reports itself as a fixed wing with a generic autopilot (MAVSDK's heartbeat):
:mod:`uavspline.mavlink.link` calls that flavour ``"generic"`` (every item stored as sent). Missions
written for ArduPilot (item 0 = home) are stored as they are.
"""
from __future__ import annotations

import ctypes
import socket
import threading
import time
from dataclasses import dataclass

from uavspline.errors import LinkError
from uavspline.mission.model import Mission

#: Plausible ArduPlane parameters (the SITL plane model's, ROLL_LIMIT_DEG 45; WP_RADIUS 50;
#: NAVL1_PERIOD 15 as in sitl_logs/).
DEFAULT_PARAMS: dict[str, float] = {
    "AIRSPEED_CRUISE": 22.0,
    "AIRSPEED_MIN": 10.0,
    "AIRSPEED_MAX": 30.0,
    "ROLL_LIMIT_DEG": 45.0,
    "PTCH_LIM_MAX_DEG": 25.0,
    "PTCH_LIM_MIN_DEG": -20.0,
    "TECS_CLMB_MAX": 5.0,
    "TECS_SINK_MAX": 5.0,
    "TECS_VERT_ACC": 7.0,
    "WP_RADIUS": 50.0,
    "NAVL1_PERIOD": 15.0,
    "NAVL1_DAMPING": 0.75,
}

MAV_TYPE_FIXED_WING = 1


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody listens on right now (bind to 0, read it, release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _quiet_mavsdk_logs() -> None:
    """MAVSDK logs every discovered system and unknown parameter to stdout; keep only errors."""
    try:
        from mavsdk import LogLevel, log_subscribe

        def handler(level, message, file, line):  # noqa: ARG001
            return level < LogLevel.ERROR  # True = suppress

        log_subscribe(handler)
    except Exception:  # logging hooks are cosmetic
        pass


@dataclass(frozen=True)
class SimStats:
    missions_received: int
    last_count: int


def _subscribe_mission_count(server, on_count) -> None:
    """Call ``on_count(n)`` after every mission uploaded to ``server`` (a MissionRawServer).

    The binding's ``subscribe_incoming_mission`` converts the whole mission into Python
    objects before calling back: ~0.3 ms of Python at 100 items, 2-4 ms at 1,000, run by
    MAVSDK's callback thread right after it sent the final ACK, holding the GIL that this
    process's clients (uavspline's transfer loops, the tests, the benchmark) need at that very
    moment. Only the item count is kept, read from the C struct; the plan is freed as the
    binding frees it. Falls back to the binding's subscription if its internals differ.
    """
    import ctypes
    import sys

    mod = sys.modules.get(type(server).__module__)
    lib = getattr(server, "_lib", None)
    subs = getattr(server, "_subscriptions", None)
    cb_type = getattr(mod, "IncomingMissionCallback", None)
    if lib is None or not isinstance(subs, dict) or cb_type is None or not hasattr(server, "_require_handle"):
        server.subscribe_incoming_mission(lambda result, plan, _u: on_count(len(plan.mission_items)))
        return

    def c_callback(result, c_data, _user):
        try:
            count = int(c_data.mission_items_size)
            lib.mavsdk_mission_raw_server_mission_plan_destroy(ctypes.byref(c_data))
            on_count(count)
        except Exception:  # a callback must never raise into MAVSDK's thread
            pass

    cb = cb_type(c_callback)
    handle = lib.mavsdk_mission_raw_server_subscribe_incoming_mission(server._require_handle(), cb, None)
    subs[handle] = (cb, lib.mavsdk_mission_raw_server_unsubscribe_incoming_mission)


class SimVehicle:
    """A MAVSDK autopilot on ``udpin://HOST:PORT``.

    Parameters
    ----------
    port : int or None
        UDP port to listen on (a free one when None).
    host : str
        Address to listen on (127.0.0.1 by default; 0.0.0.0 to be reachable).
    mission : Mission or None
        Preloaded mission (uploaded through a private loopback connection at start).
    params : dict or None
        Float parameters served by name (:data:`DEFAULT_PARAMS` when None).
    system_id : int
        The vehicle's MAVLink system id (component 1, the autopilot).

    Use as a context manager, or call :meth:`start` / :meth:`stop`. Clients connect with
    ``udpout:HOST:PORT`` (:attr:`client_url`).
    """

    def __init__(self, port: int | None = None, host: str = "127.0.0.1",
                 mission: Mission | None = None, params: dict | None = None,
                 system_id: int = 1, quiet: bool = True, listen_url: str | None = None):
        self._listen_url = listen_url
        self.host = host
        self.port = int(port) if port else free_udp_port(host if host != "0.0.0.0" else "127.0.0.1")
        self.mission = mission
        self.params = dict(DEFAULT_PARAMS if params is None else params)
        self.system_id = int(system_id)
        self.quiet = quiet
        self._mavsdk = None
        self._mission_server = None
        self._param_server = None
        self._received = 0
        self._last_count = -1
        self._lock = threading.Lock()

    @property
    def listen_url(self) -> str:
        """The MAVSDK connection URL (``udpin://HOST:PORT`` unless given)."""
        return self._listen_url or f"udpin://{self.host}:{self.port}"

    @property
    def client_url(self) -> str:
        """The pymavlink connection string a client uses to reach this vehicle."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"udpout:{host}:{self.port}"

    def stats(self) -> SimStats:
        with self._lock:
            return SimStats(self._received, self._last_count)

    def _on_mission(self, count: int) -> None:
        with self._lock:
            self._received += 1
            self._last_count = int(count)

    def start(self) -> "SimVehicle":
        try:
            from mavsdk import ComponentType, Configuration, Mavsdk
            from mavsdk.cmavsdk_loader import _cmavsdk_lib
            from mavsdk.plugins.mission_raw_server import MissionRawServer
            from mavsdk.plugins.param_server import ParamServer
        except ImportError as exc:  # pragma: no cover - mavsdk is a dependency
            raise LinkError(f"the simulated vehicle needs the mavsdk package: {exc}") from None
        if self.quiet:
            _quiet_mavsdk_logs()
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = self.system_id
        try:  # a fixed wing, not MAV_TYPE_GENERIC (not exposed by the Python wrapper)
            _cmavsdk_lib.mavsdk_configuration_set_mav_type.argtypes = [ctypes.c_void_p, ctypes.c_int]
            _cmavsdk_lib.mavsdk_configuration_set_mav_type.restype = None
            _cmavsdk_lib.mavsdk_configuration_set_mav_type(cfg._handle, MAV_TYPE_FIXED_WING)
        except AttributeError:
            pass
        self._mavsdk = Mavsdk(cfg)
        try:
            component = self._mavsdk.server_component()
            self._mission_server = MissionRawServer(component)
            _subscribe_mission_count(self._mission_server, self._on_mission)
            self._param_server = ParamServer(component)
            for name, value in self.params.items():
                self._param_server.provide_param_float(str(name), float(value))
            # The preload comes first, the public connection after it: a client must never see
            # the vehicle (its heartbeats) while its mission is still empty.
            if self.mission is not None and len(self.mission) > 0:
                self._preload(self.mission)
            from mavsdk import ConnectionResult

            try:
                res = self._mavsdk.add_any_connection(self.listen_url)
            except Exception as exc:
                res = exc
            if res != ConnectionResult.SUCCESS:  # usually returned, not raised
                raise LinkError(f"simulated vehicle cannot listen on {self.listen_url}: "
                                f"{getattr(res, 'name', res)}")
        except BaseException:
            self.stop()
            raise
        return self

    def _preload(self, mission: Mission) -> None:
        """Upload ``mission`` through a private loopback connection and verify it."""
        from uavspline.mavlink.link import connect
        from uavspline.mavlink.transfer import TransferConfig, settle_upload_session, upload_mission, verify_mission

        port = free_udp_port()
        handle = self._mavsdk.add_any_connection_with_handle(f"udpin://127.0.0.1:{port}")
        try:
            with connect(f"udpout:127.0.0.1:{port}", source_system=254, heartbeat_timeout_s=5) as link:
                cfg = TransferConfig.fast()
                if not upload_mission(link, mission, cfg).acked:
                    settle_upload_session(link, mission, cfg)  # verify only once it is closed
                verify_mission(link, mission, cfg)
                # Let MAVSDK take our final download ACK before the connection goes; a server
                # left waiting for it ignores every other client for its 2.5 s session timeout.
                time.sleep(0.3)
        finally:
            self._mavsdk.remove_connection(handle)

    def add_connection(self, url: str):
        """Also serve on ``url`` (a MAVSDK URL such as ``udpin://127.0.0.1:PORT``); returns a
        handle for :meth:`remove_connection`. MAVSDK sends every message on all connections."""
        if self._mavsdk is None:
            raise LinkError("simulated vehicle not started")
        try:
            return self._mavsdk.add_any_connection_with_handle(url)
        except Exception as exc:
            raise LinkError(f"simulated vehicle cannot open {url}: {exc}") from None

    def remove_connection(self, handle) -> None:
        if self._mavsdk is not None:
            self._mavsdk.remove_connection(handle)

    def stop(self, timeout_s: float = 5.0) -> None:
        """Shut MAVSDK down; never hang the caller (a wedged server plugin blocks destroy())."""
        mav, self._mavsdk = self._mavsdk, None
        self._mission_server = self._param_server = None
        if mav is None:
            return
        t = threading.Thread(target=mav.destroy, name="uavspline-sim-stop", daemon=True)
        t.start()
        t.join(timeout_s)

    def __enter__(self) -> "SimVehicle":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def run_forever(self, stop_event: threading.Event | None = None) -> None:
        """Serve until Ctrl-C (or until ``stop_event`` is set)."""
        try:
            while stop_event is None or not stop_event.is_set():
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
