"""KML export for viewing (Google Earth and the like): original legs, smoothed path, dense waypoints.

Export only: KML is not read as a mission. Altitudes are shown absolute when the mission's
items allow it (AMSL frames, or home-relative frames with an AMSL home, whose altitude is then
added), otherwise relative to the ground (see :func:`uavspline.mission.formats._export.altitude_reference`).
The smoothed path and dense waypoints are taken to be in the same altitude frame as the legs.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from typing import Any

from uavspline.errors import MissionFormatError
from uavspline.mission.formats._export import altitude_reference, as_path, check_mission, command_name, leg_items
from uavspline.mission.formats._io import atomic_write_text
from uavspline.mission.formats.wpl import format_number
from uavspline.mission.model import Mission

KML_NS = "http://www.opengis.net/kml/2.2"
# KML colours are aabbggrr.
STYLES = {
    "legs": ("LineStyle", {"color": "ff3c14dc", "width": "2"}),       # crimson
    "smoothed": ("LineStyle", {"color": "ff32cd32", "width": "4"}),   # lime green
    "waypoint": ("IconStyle", {"color": "ff3c14dc", "scale": "0.9"}),
    "home": ("IconStyle", {"color": "ffff901e", "scale": "1.1"}),     # dodger blue
    "dense": ("IconStyle", {"color": "ff00d7ff", "scale": "0.4"}),    # gold
}
ICON = "http://maps.google.com/mapfiles/kml/shapes/placemark_circle.png"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrs: str) -> ET.Element:
    el = ET.SubElement(parent, tag, attrs)
    if text is not None:
        el.text = text
    return el


def _coord(lat: float, lon: float, alt: float) -> str:
    return f"{format_number(lon, 8)},{format_number(lat, 8)},{alt:.3f}"


def _line(folder, name, style, coords, mode):
    pm = _sub(folder, "Placemark")
    _sub(pm, "name", name)
    _sub(pm, "styleUrl", f"#{style}")
    ls = _sub(pm, "LineString")
    _sub(ls, "tessellate", "1")
    _sub(ls, "altitudeMode", mode)
    _sub(ls, "coordinates", " ".join(coords))


def _point(folder, name, style, coord, mode, description=None):
    pm = _sub(folder, "Placemark")
    _sub(pm, "name", name)
    if description:
        _sub(pm, "description", description)
    _sub(pm, "styleUrl", f"#{style}")
    pt = _sub(pm, "Point")
    _sub(pt, "altitudeMode", mode)
    _sub(pt, "coordinates", coord)


def format_kml(mission: Mission, smoothed_path: Any = None, dense_waypoints: Any = None,
               title: str = "uavspline mission") -> str:
    """KML text of the mission's legs, and optionally the smoothed path and dense waypoints.

    Parameters
    ----------
    mission : Mission
        The original mission (validated).
    smoothed_path : (lat, lon, alt) arrays, (n, 3) array, or None
        The smoothed 3D path, degrees and metres.
    dense_waypoints : Mission, (lat, lon, alt) arrays, (n, 3) array, or None
        The dense waypoints (a Mission's positioned items are used).
    title : str
        Document name.
    """
    check_mission(mission)
    path = as_path("smoothed_path", smoothed_path)
    dense = as_path("dense_waypoints", dense_waypoints)
    ref, offset = altitude_reference(mission)
    mode = "absolute" if ref == "absolute" else "relativeToGround"
    kml = ET.Element("kml", xmlns=KML_NS)
    doc = _sub(kml, "Document")
    _sub(doc, "name", title)
    for sid, (kind, props) in STYLES.items():
        st = _sub(doc, "Style", id=sid)
        s = _sub(st, kind)
        for k, v in props.items():
            _sub(s, k, v)
        if kind == "IconStyle":
            icon = _sub(s, "Icon")
            _sub(icon, "href", ICON)

    legs = leg_items(mission)
    folder = _sub(doc, "Folder")
    _sub(folder, "name", "Original mission")
    if mission.home is not None:
        h = mission.home
        if h.has_position:
            _point(folder, "home", "home", _coord(h.lat_deg, h.lon_deg, h.alt_m), "absolute")
    if len(legs) >= 2:
        _line(folder, "original legs", "legs", [_coord(it.lat_deg, it.lon_deg, it.alt_m + offset) for it in legs], mode)
    for it in legs:
        _point(folder, f"{it.seq} {command_name(it.command)}", "waypoint",
               _coord(it.lat_deg, it.lon_deg, it.alt_m + offset), mode,
               f"seq {it.seq}, command {it.command}, frame {it.frame}, alt {it.alt_m:g} m")
    if path is not None:
        f = _sub(doc, "Folder")
        _sub(f, "name", "Smoothed path")
        _line(f, "smoothed path", "smoothed", [_coord(a, b, c + offset) for a, b, c in zip(*path)], mode)
    if dense is not None:
        f = _sub(doc, "Folder")
        _sub(f, "name", f"Dense waypoints ({dense[0].size})")
        for i, (a, b, c) in enumerate(zip(*dense)):
            _point(f, str(i), "dense", _coord(a, b, c + offset), mode)
    ET.indent(kml, space=" ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def write_kml(mission: Mission, path: str | os.PathLike, smoothed_path: Any = None,
              dense_waypoints: Any = None, title: str | None = None) -> None:
    """Write :func:`format_kml` to ``path`` atomically (temp file + ``os.replace``)."""
    try:
        text = format_kml(mission, smoothed_path, dense_waypoints, title or os.path.basename(str(path)))
    except MissionFormatError as exc:
        raise MissionFormatError(f"refusing to export an invalid mission: {exc.message}", path=str(path)) from None
    atomic_write_text(path, text)


def write(mission: Mission, path: str | os.PathLike) -> None:
    """``write_mission`` entry: the mission's legs only."""
    write_kml(mission, path)


__all__ = ["format_kml", "write_kml"]
