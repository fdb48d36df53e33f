"""Real ArduPlane SITL for tests: ``../shared/sitl/arduplane`` (skip with a reason when absent).

A minimal booter for the tests (until the product's own harness, ``uavspline.sitl``, serves
them): a free instance (ports probed on 127.0.0.1, claimed with a lock file so parallel runs
don't collide), a temporary working directory, ``-w`` (no stored parameters), SERIAL0 held
open so the simulation runs, and SIGTERM to its own pid on exit.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SITL_DIR = ROOT.parent / "shared" / "sitl"
BINARY = SITL_DIR / "arduplane"
DEFAULTS = SITL_DIR / "plane.parm"
CMAC = (-35.363262, 149.165237, 584.0, 353.0)


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@contextlib.contextmanager
def _claim_instance(first: int = 100, last: int = 199):
    for inst in range(first, last + 1):
        lock = open(f"/tmp/uavspline-sitl-{inst}.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        if all(_port_free(5760 + 10 * inst + k) for k in (0, 2)):
            try:
                yield inst
            finally:
                lock.close()
            return
        lock.close()
    pytest.skip("no free ArduPlane SITL instance")


@dataclass
class Sitl:
    instance: int
    home: tuple
    proc: subprocess.Popen

    @property
    def serial0_url(self) -> str:
        return f"tcp:127.0.0.1:{5760 + 10 * self.instance}"

    @property
    def serial1_url(self) -> str:
        return f"tcp:127.0.0.1:{5762 + 10 * self.instance}"


@contextlib.contextmanager
def sitl_or_skip(workdir: Path, home: tuple = CMAC, speedup: int = 20, ready_timeout_s: float = 60.0):
    """Boot ArduPlane SITL at ``home`` (lat, lon, alt, heading); yields a :class:`Sitl` once its
    mission protocol answers on SERIAL1."""
    if not BINARY.exists():
        pytest.skip(f"ArduPlane SITL not here ({BINARY}): the real-autopilot tests need it")
    from pymavlink import mavutil

    with _claim_instance() as inst:
        wd = Path(workdir) / f"sitl{inst}"
        wd.mkdir(parents=True, exist_ok=True)
        proc = subprocess.Popen(
            [str(BINARY), "--model", "plane", "--speedup", str(speedup), "--defaults", str(DEFAULTS),
             "--home", ",".join(str(v) for v in home), "-I", str(inst), "-w"],
            cwd=wd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        master = None
        try:
            deadline = time.monotonic() + ready_timeout_s
            while master is None:
                if proc.poll() is not None:
                    raise RuntimeError(f"ArduPlane SITL exited at boot with {proc.returncode}")
                try:
                    master = mavutil.mavlink_connection(f"tcp:127.0.0.1:{5760 + 10 * inst}",
                                                        source_system=254, autoreconnect=False)
                except OSError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.2)
            if master.wait_heartbeat(timeout=max(1.0, deadline - time.monotonic())) is None:
                raise RuntimeError("ArduPlane SITL sent no heartbeat")
            _wait_mission_protocol(inst, deadline)
            yield Sitl(inst, home, proc)
        finally:
            if master is not None:
                with contextlib.suppress(Exception):
                    master.close()
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)


def _wait_mission_protocol(inst: int, deadline: float) -> None:
    """ArduPlane refuses mission transfers for a few seconds after boot: wait until a download
    of its mission on SERIAL1 answers."""
    from uavspline.link import connect
    from uavspline.transfer import TransferConfig, download_mission

    cfg = TransferConfig(reply_timeout_s=1.0, retries=1)
    last = None
    while time.monotonic() < deadline:
        try:
            with connect(f"tcp:127.0.0.1:{5762 + 10 * inst}") as link:
                download_mission(link, cfg)
            return
        except Exception as exc:  # not ready yet: refused, no reply, no heartbeat
            last = exc
            time.sleep(1.0)
    raise RuntimeError(f"ArduPlane SITL mission protocol not ready: {last}")
