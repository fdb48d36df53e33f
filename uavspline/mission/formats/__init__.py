"""Mission files: read and write by file extension.

========================  ===================  ==========================================
extension                 format               module
========================  ===================  ==========================================
``.waypoints``, ``.txt``  QGC WPL 110          :mod:`uavspline.mission.formats.wpl`
``.plan``                 QGroundControl JSON  :mod:`uavspline.mission.formats.plan`
``.kml``                  KML (export only)    :mod:`uavspline.mission.formats.kml`
``.geojson``              GeoJSON (export)     :mod:`uavspline.mission.formats.geojson`
========================  ===================  ==========================================

Every reader validates what it read (:func:`uavspline.mission.validate.validate_mission`) and raises
:class:`~uavspline.errors.MissionFormatError` naming the path and line. Every writer validates
first and writes through a temporary file in the target's directory that is ``os.replace``-d
into place, so a failed write never leaves a half-written or clobbered file.
"""
from __future__ import annotations

import importlib
import os
from pathlib import Path

from uavspline.errors import MissionFormatError
from uavspline.mission.model import Mission

#: extension -> (module, can read)
FORMATS: dict[str, tuple[str, bool]] = {
    ".waypoints": ("wpl", True),
    ".txt": ("wpl", True),
    ".plan": ("plan", True),
    ".kml": ("kml", False),
    ".geojson": ("geojson", False),
}


def _format_of(path: str | os.PathLike) -> tuple[str, bool]:
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        known = ", ".join(FORMATS)
        raise MissionFormatError(f"unknown mission file extension {ext or '(none)'!r}; expected one of {known}",
                                 path=str(path))
    return FORMATS[ext]


def read_mission(path: str | os.PathLike) -> Mission:
    """Read a mission file, choosing the format by extension.

    Parameters
    ----------
    path : path-like
        A ``.waypoints``/``.txt`` (QGC WPL 110) or ``.plan`` (QGroundControl) file.

    Returns
    -------
    Mission
        Validated. ``meta`` keeps what the format has beyond the items (comments, the rest of a
        ``.plan``) so that :func:`write_mission` to the same format keeps it.

    Raises
    ------
    MissionFormatError
        Unknown extension, an export-only format (``.kml``, ``.geojson``), an unreadable file,
        or malformed content (with the 1-based line number).
    """
    module, readable = _format_of(path)
    if not readable:
        raise MissionFormatError(f"{Path(path).suffix} is an export-only format and cannot be read as a mission; "
                                 "read the .waypoints or .plan file instead", path=str(path))
    mod = importlib.import_module(f"uavspline.mission.formats.{module}")
    return mod.read(path)


def write_mission(mission: Mission, path: str | os.PathLike) -> None:
    """Write ``mission`` to ``path``, choosing the format by extension.

    ``.kml`` and ``.geojson`` export the mission's legs for viewing (see
    :mod:`uavspline.mission.formats.kml` and :mod:`uavspline.mission.formats.geojson` for exports that also hold a
    smoothed path and dense waypoints).

    Raises
    ------
    MissionFormatError
        Unknown extension, an invalid mission, or a directory that cannot be written. The
        file at ``path`` is then left as it was.
    """
    module, _ = _format_of(path)
    mod = importlib.import_module(f"uavspline.mission.formats.{module}")
    mod.write(mission, path)


__all__ = ["FORMATS", "read_mission", "write_mission"]
