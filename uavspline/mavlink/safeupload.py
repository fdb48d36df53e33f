"""Upload a mission without ever losing the vehicle's mission.

:func:`safe_upload` runs: refuse if flying in AUTO (unless ``force``) → download the
vehicle's mission and save it as a backup file → upload the new mission → verify it by
download. If the upload or its verification fails for any reason (timeout, error ACK,
NO_SPACE, link lost, Ctrl-C), it re-uploads the backup and verifies that, and says which of
the three outcomes happened:

========================  ==========  ===========================================================
outcome                   exit code   meaning
========================  ==========  ===========================================================
``"verified"``            0           the vehicle holds the new mission, checked item by item
``"restored"``            20          the upload failed; the original is back on the vehicle,
                                      checked item by item (:class:`UploadRestoredError`)
``"unknown"``             21          the upload failed and so did the restore: the vehicle may
                                      hold a mix of old and new items; the backup file is named
                                      (:class:`VehicleStateUnknownError`)
========================  ==========  ===========================================================

Why this is needed: ArduPilot truncates its stored mission as soon as MISSION_COUNT arrives
and overwrites items as they come, so a failed upload leaves a mixed mission that the
aircraft would fly (ArduPilot #3338, #1006; Mission Planner #823).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from uavspline.errors import (
    TransferError,
    UploadRestoredError,
    VehicleBusyError,
    VehicleStateUnknownError,
)
from uavspline.mission.model import Mission
from uavspline.mavlink.transfer import (
    TransferConfig,
    download_mission,
    settle_upload_session,
    upload_mission,
    verify_mission,
)

EXIT_VERIFIED = 0
EXIT_RESTORED = UploadRestoredError.exit_code
EXIT_STATE_UNKNOWN = VehicleStateUnknownError.exit_code


@dataclass(frozen=True)
class SafeUploadOutcome:
    """What :func:`safe_upload` did.

    ``status`` is ``"verified"``, ``"restored"`` or ``"unknown"``; ``error`` is the failure
    of the new upload (None when verified), ``error_code`` its MAV_MISSION_RESULT when the
    vehicle sent one (4: NO_SPACE); ``restore_error`` the failure of the restore.
    """

    status: str
    backup_path: str | None
    backup: Mission | None
    error: str | None = None
    restore_error: str | None = None
    seconds: float = 0.0
    error_code: int | None = None

    @property
    def exit_code(self) -> int:
        return {"verified": EXIT_VERIFIED, "restored": EXIT_RESTORED}.get(self.status, EXIT_STATE_UNKNOWN)


def default_backup_path(directory: str | os.PathLike = ".", now: datetime | None = None) -> Path:
    """``<directory>/vehicle-backup-YYYYmmdd-HHMMSS.waypoints`` (UTC)."""
    now = now or datetime.now(timezone.utc)
    return Path(directory) / f"vehicle-backup-{now.strftime('%Y%m%d-%H%M%S')}.waypoints"


def write_backup(mission: Mission, path: str | os.PathLike) -> None:
    """Save the downloaded mission (atomically). An empty mission is a header-only WPL file."""
    from uavspline.mission.formats import write_mission
    from uavspline.mission.formats._io import atomic_write_text

    if len(mission) == 0:
        atomic_write_text(path, "QGC WPL 110\n# the vehicle's mission was empty\n")
    else:
        write_mission(mission, path)


def check_not_flying_auto(link, force: bool = False) -> None:
    """Raise :class:`VehicleBusyError` if the vehicle is armed and flying in AUTO."""
    state = getattr(link, "state", None)
    if state is None or force:
        return
    if state.flying_in_auto(getattr(link, "flavour", "generic")):
        raise VehicleBusyError("the vehicle is flying its mission in AUTO: an upload is not atomic "
                               "(ArduPilot truncates the mission at once); switch to LOITER/RTL first "
                               "or pass --force")


def _say(log, text: str) -> None:
    if log is not None:
        log(text)


def wait_until_quiet(link, quiet_s: float, max_s: float = 10.0) -> float:
    """Read (and ignore) messages until the vehicle sent no mission request for ``quiet_s``.

    Returns the time waited. Bounded by ``max_s`` (ArduPilot drops a stalled upload after 8 s).
    """
    t0 = time.monotonic()
    quiet_since = t0
    ts, tc = int(link.target_system), int(link.target_component)
    while True:
        now = time.monotonic()
        if now - quiet_since >= quiet_s or now - t0 >= max_s:
            return now - t0
        try:
            msg = link.recv_match(blocking=True, timeout=min(0.1, quiet_s))
        except OSError:
            return time.monotonic() - t0
        if (msg is not None and msg.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")
                and msg.get_srcSystem() == ts and msg.get_srcComponent() == tc):
            quiet_since = time.monotonic()


def restore(link, backup: Mission, config: TransferConfig, attempts: int = 3,
            log: Callable[[str], None] | None = None) -> str | None:
    """Re-upload ``backup`` and verify it, up to ``attempts`` times; None on success, else why not."""
    last = "not attempted"
    for k in range(1, attempts + 1):
        # The vehicle may still run the failed upload's session (MAVSDK ignores a new
        # MISSION_COUNT meanwhile and goes on requesting the old seqs): wait until it is quiet.
        wait_until_quiet(link, quiet_s=max(1.2, 2 * config.reply_timeout_s))
        try:
            res = upload_mission(link, backup, config)
            if not res.acked:  # never verify while the vehicle's session may be open
                settle_upload_session(link, backup, config)
            verify_mission(link, backup, config)
            return None
        except TransferError as exc:
            last = str(exc)
            _say(log, f"restore attempt {k}/{attempts} failed: {exc}")
        except OSError as exc:
            last = f"link error: {exc}"
            _say(log, f"restore attempt {k}/{attempts} failed: {last}")
    return last


def take_backup(link, backup_path: str | os.PathLike | None, config: TransferConfig,
                progress=None, log=None) -> Mission:
    """Download the vehicle's mission and (if a path is given) save it there."""
    res = download_mission(link, config, progress)
    if backup_path is not None:
        write_backup(res.mission, backup_path)
        _say(log, f"backup: {len(res.mission)} items saved to {backup_path}")
    return res.mission


def safe_upload(link, mission: Mission, backup_path: str | os.PathLike | None,
                config: TransferConfig | None = None, *, verify: bool = True, force: bool = False,
                backup: Mission | None = None, restore_attempts: int = 3,
                progress_factory: Callable[[str, int], object] | None = None,
                log: Callable[[str], None] | None = None) -> SafeUploadOutcome:
    """Backup → upload → verify; on any failure restore the backup and verify it.

    Parameters
    ----------
    link : see :mod:`uavspline.mavlink.transfer`
    mission : Mission
        The new mission.
    backup_path : path or None
        Where to save the vehicle's current mission (skipped when ``backup`` is given and this
        is None).
    config : TransferConfig
    verify : bool
        Download and compare after the upload (strongly recommended; without it a lost final
        ACK counts as a failure).
    force : bool
        Upload even while the vehicle flies in AUTO.
    backup : Mission or None
        An already downloaded backup (``process`` downloads once and smooths that).
    progress_factory : callable(label, total) -> object with ``update(done, total)`` / ``close()``
    log : callable(str) or None
        Step-by-step messages.

    Returns
    -------
    SafeUploadOutcome
        Never raises for transfer failures after the backup exists: they become the outcome.

    Raises
    ------
    VehicleBusyError
        Flying in AUTO and not ``force`` (nothing sent).
    TransferError, LinkError
        The backup download failed (nothing sent; the vehicle is unchanged).
    """
    cfg = config or TransferConfig()
    t0 = time.monotonic()
    check_not_flying_auto(link, force)

    def bar(label: str, total: int):
        if progress_factory is None:
            return None, None
        b = progress_factory(label, total)
        return b, b.update

    if backup is None:
        b, cb = bar("backup", 0)
        try:
            backup = take_backup(link, backup_path, cfg, cb, log)
        finally:
            if b is not None:
                b.close()
    elif backup_path is not None:
        write_backup(backup, backup_path)
        _say(log, f"backup: {len(backup)} items saved to {backup_path}")
    bpath = None if backup_path is None else str(backup_path)

    error: str | None = None
    error_code: int | None = None
    try:
        b, cb = bar("upload", len(mission))
        try:
            res = upload_mission(link, mission, cfg, cb)
        finally:
            if b is not None:
                b.close()
        if res.acked:
            _say(log, f"upload: {res.count} items accepted in {res.seconds:.2f} s")
        else:
            _say(log, "upload: all items sent but the final ACK never came; serving the vehicle "
                      "until its upload session is over, then verification settles it")
            if settle_upload_session(link, mission, cfg):
                _say(log, "upload: the final ACK came late (accepted)")
        if verify or not res.acked:
            b, cb = bar("verify", len(mission))
            try:
                verify_mission(link, mission, cfg, cb)
            finally:
                if b is not None:
                    b.close()
            _say(log, f"verify: the vehicle holds the {len(mission)} items sent")
        return SafeUploadOutcome("verified", bpath, backup, seconds=time.monotonic() - t0)
    except KeyboardInterrupt:
        error = "interrupted (Ctrl-C)"
    except TransferError as exc:
        error = str(exc)
        error_code = exc.code
    except OSError as exc:  # the link itself broke (device unplugged, network down)
        error = f"link error: {exc}"
    _say(log, f"upload failed: {error}; restoring the vehicle's original mission from the backup")
    try:
        restore_error = restore(link, backup, cfg, restore_attempts, log)
    except KeyboardInterrupt:
        restore_error = "restore interrupted (Ctrl-C)"
    status = "restored" if restore_error is None else "unknown"
    if status == "restored":
        _say(log, f"restore: original mission ({len(backup)} items) back on the vehicle and verified")
    return SafeUploadOutcome(status, bpath, backup, error, restore_error, time.monotonic() - t0, error_code)


def raise_for_outcome(outcome: SafeUploadOutcome) -> None:
    """Turn a failed outcome into its exception (for the CLI's one-line error and exit code)."""
    if outcome.status == "verified":
        return
    where = f" (backup: {outcome.backup_path})" if outcome.backup_path else ""
    if outcome.status == "restored":
        raise UploadRestoredError(f"upload failed: {outcome.error}; the original mission was restored "
                                  f"and verified{where}")
    raise VehicleStateUnknownError(
        f"VEHICLE MISSION STATE UNKNOWN: upload failed ({outcome.error}) and restoring the original "
        f"failed ({outcome.restore_error}); do not fly AUTO before re-uploading the backup "
        f"{outcome.backup_path or '(none saved)'}")
