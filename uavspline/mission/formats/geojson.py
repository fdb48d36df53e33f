"""GeoJSON export for viewing: a FeatureCollection of the original legs, the mission's items,
the smoothed path and the dense waypoints.

Export only. Coordinates are ``[lon, lat, alt]`` (RFC 7946 order) with the altitude in the
mission's own frame, unchanged; each feature's ``properties.kind`` says what it is:
``"legs"`` (LineString), ``"mission_item"`` (Point, with seq/command/frame), ``"home"``,
``"smoothed_path"`` (LineString) and ``"dense_waypoint"`` (Point, with its index).
"""
from __future__ import annotations

import json
import os
from typing import Any

from uavspline.errors import MissionFormatError
from uavspline.mission.formats._export import as_path, check_mission, command_name, leg_items
from uavspline.mission.formats._io import atomic_write_text
from uavspline.mission.model import FRAME_ALT_REFERENCE, Mission


def _pos(lat: float, lon: float, alt: float) -> list[float]:
    return [float(lon), float(lat), float(alt)]


def _feature(geometry_type: str, coordinates: Any, **properties: Any) -> dict:
    return {"type": "Feature", "geometry": {"type": geometry_type, "coordinates": coordinates},
            "properties": properties}


def to_geojson(mission: Mission, smoothed_path: Any = None, dense_waypoints: Any = None) -> dict:
    """The FeatureCollection as a dict (see the module doc; arguments as in ``format_kml``)."""
    check_mission(mission)
    path = as_path("smoothed_path", smoothed_path)
    dense = as_path("dense_waypoints", dense_waypoints)
    features: list[dict] = []
    home = mission.home
    if home is not None and home.has_position:
        features.append(_feature("Point", _pos(home.lat_deg, home.lon_deg, home.alt_m), kind="home", seq=home.seq))
    legs = leg_items(mission)
    if len(legs) >= 2:
        features.append(_feature("LineString", [_pos(it.lat_deg, it.lon_deg, it.alt_m) for it in legs],
                                 kind="legs", seqs=[it.seq for it in legs]))
    for it in legs:
        features.append(_feature("Point", _pos(it.lat_deg, it.lon_deg, it.alt_m), kind="mission_item",
                                 seq=it.seq, command=it.command, command_name=command_name(it.command),
                                 frame=it.frame, alt_reference=FRAME_ALT_REFERENCE.get(it.frame, "other")))
    if path is not None:
        features.append(_feature("LineString", [_pos(*p) for p in zip(*path)], kind="smoothed_path",
                                 points=int(path[0].size)))
    if dense is not None:
        for i, p in enumerate(zip(*dense)):
            features.append(_feature("Point", _pos(*p), kind="dense_waypoint", index=i))
    return {"type": "FeatureCollection", "features": features}


def format_geojson(mission: Mission, smoothed_path: Any = None, dense_waypoints: Any = None) -> str:
    """GeoJSON text of :func:`to_geojson`."""
    return json.dumps(to_geojson(mission, smoothed_path, dense_waypoints), allow_nan=False) + "\n"


def write_geojson(mission: Mission, path: str | os.PathLike, smoothed_path: Any = None,
                  dense_waypoints: Any = None) -> None:
    """Write :func:`format_geojson` to ``path`` atomically (temp file + ``os.replace``)."""
    try:
        text = format_geojson(mission, smoothed_path, dense_waypoints)
    except MissionFormatError as exc:
        raise MissionFormatError(f"refusing to export an invalid mission: {exc.message}", path=str(path)) from None
    atomic_write_text(path, text)


def write(mission: Mission, path: str | os.PathLike) -> None:
    """``write_mission`` entry: the mission's legs only."""
    write_geojson(mission, path)


__all__ = ["format_geojson", "to_geojson", "write_geojson"]
