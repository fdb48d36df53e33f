"""The exception hierarchy of uavspline.

Every error a user can cause derives from :class:`UavsplineError`. Each class carries
``exit_code``: the CLI maps an exception to that code and prints ``str(exc)`` as one line,
never a traceback. Errors about bad arguments also derive from :class:`ValueError`, so
library callers can catch them the usual way.
"""
from __future__ import annotations


class UavsplineError(Exception):
    """Base class of every error uavspline raises on purpose."""

    exit_code = 10


class InputError(UavsplineError, ValueError):
    """An argument to a library function is invalid (shape, finiteness, range).

    The message names the argument, the offending index or value, and the limit.
    """

    exit_code = 3


class UnscorableLogError(InputError):
    """A flight log holds nothing to score: no position fixes, no flight in AUTO, or no mission
    the vehicle is known to have held while flying (``uavspline logcheck``)."""

    exit_code = 23


class MissionFormatError(UavsplineError, ValueError):
    """A mission file (or a downloaded mission) is malformed.

    Parameters
    ----------
    message : str
        What is wrong, with the offending value.
    path : str or None
        The file the mission came from.
    line : int or None
        1-based line number in that file (None where the format has no lines).
    """

    exit_code = 3

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        where = ""
        if self.path is not None:
            where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {message}" if where else message)


class ParamFormatError(MissionFormatError):
    """An autopilot parameter file (``.param``, ``.parm``) is malformed; path and line as above."""

    exit_code = 8


class InfeasibleError(UavsplineError):
    """The mission cannot be made flyable within the user's limits.

    Parameters
    ----------
    message : str
        What limit is exceeded, by how much.
    seq : int or None
        Mission sequence number of the waypoint concerned.
    """

    exit_code = 4

    def __init__(self, message: str, seq: int | None = None):
        self.message = message
        self.seq = seq
        super().__init__(message)


class TransferError(UavsplineError):
    """A MAVLink mission transfer failed.

    Parameters
    ----------
    message : str
        Human-readable description.
    code : int or None
        The MAV_MISSION_RESULT code, when the vehicle sent one.
    seq : int or None
        The mission item sequence number the failure concerns.
    """

    exit_code = 5

    def __init__(self, message: str, code: int | None = None, seq: int | None = None):
        self.message = message
        self.code = code
        self.seq = seq
        super().__init__(message)


class LinkError(UavsplineError):
    """The MAVLink link could not be opened or the vehicle does not answer."""

    exit_code = 6


class UploadRestoredError(TransferError):
    """The upload failed; the vehicle's original mission was re-uploaded and verified."""

    exit_code = 20


class VehicleStateUnknownError(TransferError):
    """The upload failed and restoring the original mission failed too: the vehicle's mission
    is unknown (possibly a mix of old and new items). The message names the backup file."""

    exit_code = 21


class VehicleBusyError(UavsplineError):
    """The vehicle is flying its mission in AUTO; uploading now is refused (use --force)."""

    exit_code = 22


class SitlError(UavsplineError):
    """ArduPlane SITL cannot be run: no binary given or found, the file is not an executable,
    it exits or never listens at boot, or no free instance is left. The message names the path."""

    exit_code = 30


class SitlFlightError(SitlError):
    """A SITL flight did not happen as asked: the vehicle would not arm or take AUTO, the
    simulator stopped answering or exited mid-flight."""

    exit_code = 31
