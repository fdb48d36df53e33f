"""One local east/north/up frame per mission (pyproj, azimuthal equidistant).

The horizontal plane is the ellipsoidal (WGS84) azimuthal equidistant projection centred on the
origin: distances and bearings from the origin are exact, and any distance between two points
within 100 km of the origin is off by less than about 4e-5 relative (the scale error grows as
ρ²/6R²). It works at any latitude (tested to ±85°) and across the ±180° meridian, because the
projection is centred on the origin rather than on a zone. PROJ's aeqd maps a point within
1e-10 rad of the origin in both latitude and longitude (under 0.9 mm away) to (0, 0) exactly.

"Up" is not a tangent-plane height: ``u = alt_m - alt0_m``, the altitude in the mission's own
frame shifted by the origin's altitude. :func:`frame_for_mission` uses ``alt0_m = 0`` so that
``u`` is the item's altitude unchanged (missions mix AMSL, relative and terrain frames, and the
vertical plane is smoothed in the mission's own frame).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pyproj import Transformer
from pyproj.enums import TransformDirection

from uavspline.errors import InputError
from uavspline.mission.model import Mission, MissionItem


def _as_array(name: str, v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a.ravel()))[0]
        raise InputError(f"{name}[{bad}] is {float(a.ravel()[bad])!r}; every value must be finite")
    return a


def _check_lat_lon(lat: np.ndarray, lon: np.ndarray) -> None:
    if np.any(np.abs(lat) > 90.0):
        bad = np.flatnonzero(np.abs(lat.ravel()) > 90.0)[0]
        raise InputError(f"lat_deg[{bad}] = {float(lat.ravel()[bad])!r} is outside [-90, 90]")
    if np.any(np.abs(lon) > 540.0):
        bad = np.flatnonzero(np.abs(lon.ravel()) > 540.0)[0]
        raise InputError(f"lon_deg[{bad}] = {float(lon.ravel()[bad])!r} is outside [-540, 540]")


@dataclass(frozen=True)
class LocalFrame:
    """A local east/north/up frame centred on (``lat0_deg``, ``lon0_deg``, ``alt0_m``).

    Parameters
    ----------
    lat0_deg, lon0_deg : float
        Origin, degrees (WGS84). Latitude in [-90, 90], longitude in [-180, 180].
    alt0_m : float
        Altitude subtracted to get ``u`` (metres).

    Examples
    --------
    >>> f = LocalFrame(-35.363262, 149.165237, 584.0)
    >>> e, n, u = f.geodetic_to_enu([-35.36], [149.17], [600.0])
    """

    lat0_deg: float
    lon0_deg: float
    alt0_m: float = 0.0
    _pipe: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("lat0_deg", "lon0_deg", "alt0_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(float(v)):
                raise InputError(f"{name} = {v!r}; must be a finite number")
            object.__setattr__(self, name, float(v))
        if not -90.0 <= self.lat0_deg <= 90.0:
            raise InputError(f"lat0_deg = {self.lat0_deg!r} is outside [-90, 90]")
        if not -180.0 <= self.lon0_deg <= 180.0:
            raise InputError(f"lon0_deg = {self.lon0_deg!r} is outside [-180, 180]")
        # A pipeline, not Transformer.from_crs(CRS.from_proj4(...)): building a CRS object
        # snaps every angular parameter below 1e-8 degrees to 0 (seen with PROJ 9.5.1), which would
        # silently centre the frame up to 1.1 mm away from an origin such as lon0 = 9.4e-9.
        # The pipeline hands the origin to the aeqd operation unchanged.
        pipe = ("+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
                f"+step +proj=aeqd +lat_0={self.lat0_deg!r} +lon_0={self.lon0_deg!r} "
                "+x_0=0 +y_0=0 +ellps=WGS84")
        object.__setattr__(self, "_pipe", Transformer.from_pipeline(pipe))

    @property
    def projection(self) -> str:
        """The PROJ string of the horizontal projection (for reports; rebuild with pyproj).

        Rebuilt through ``pyproj.CRS``, an origin coordinate below 1e-8 degrees becomes 0 (about
        1 mm); ``Transformer.from_pipeline`` with ``+proj=unitconvert`` and ``+proj=aeqd`` steps,
        as this class does, keeps it.
        """
        return (f"+proj=aeqd +lat_0={self.lat0_deg!r} +lon_0={self.lon0_deg!r} "
                "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs")

    def geodetic_to_enu(self, lat_deg, lon_deg, alt_m=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic degrees/metres to local east, north, up metres (arrays, broadcast).

        Raises
        ------
        InputError
            Non-finite input, or a latitude outside [-90, 90].
        """
        lat = _as_array("lat_deg", lat_deg)
        lon = _as_array("lon_deg", lon_deg)
        alt = _as_array("alt_m", alt_m)
        _check_lat_lon(lat, lon)
        lat, lon, alt = np.broadcast_arrays(lat, lon, alt)
        e, n = self._pipe.transform(lon, lat, errcheck=True, direction=TransformDirection.FORWARD)
        return np.asarray(e, dtype=float), np.asarray(n, dtype=float), alt - self.alt0_m

    def enu_to_geodetic(self, e_m, n_m, u_m=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local east, north, up metres to latitude, longitude (in [-180, 180]) degrees and altitude."""
        e = _as_array("e_m", e_m)
        n = _as_array("n_m", n_m)
        u = _as_array("u_m", u_m)
        e, n, u = np.broadcast_arrays(e, n, u)
        lon, lat = self._pipe.transform(e, n, errcheck=True, direction=TransformDirection.INVERSE)
        lon = (np.asarray(lon, dtype=float) + 180.0) % 360.0 - 180.0
        return np.asarray(lat, dtype=float), lon, u + self.alt0_m

    def to_dict(self) -> dict:
        """``{"origin": {"lat_deg", "lon_deg", "alt_m"}, "projection": str}`` for reports."""
        return {"origin": {"lat_deg": self.lat0_deg, "lon_deg": self.lon0_deg, "alt_m": self.alt0_m},
                "projection": self.projection}

    @classmethod
    def from_dict(cls, d: dict) -> "LocalFrame":
        o = d["origin"]
        return cls(o["lat_deg"], o["lon_deg"], o.get("alt_m", 0.0))


def geodetic2enu(lat_deg, lon_deg, alt_m, lat0_deg, lon0_deg, alt0_m=0.0):
    """pymap3d-style function form of :meth:`LocalFrame.geodetic_to_enu`."""
    return LocalFrame(lat0_deg, lon0_deg, alt0_m).geodetic_to_enu(lat_deg, lon_deg, alt_m)


def enu2geodetic(e_m, n_m, u_m, lat0_deg, lon0_deg, alt0_m=0.0):
    """pymap3d-style function form of :meth:`LocalFrame.enu_to_geodetic`."""
    return LocalFrame(lat0_deg, lon0_deg, alt0_m).enu_to_geodetic(e_m, n_m, u_m)


def is_usable_position(item: MissionItem) -> bool:
    """A real, finite, in-range horizontal position (not 0/0 "here", not NaN)."""
    return (item.has_position and math.isfinite(item.lat_deg) and math.isfinite(item.lon_deg)
            and -90.0 <= item.lat_deg <= 90.0 and -180.0 <= item.lon_deg <= 180.0)


def origin_item(mission: Mission) -> MissionItem:
    """The item the local frame is centred on: home if usable, else the first positioned item.

    A home of 0/0 (not yet set, as vehicles report before a GPS fix) is not usable.

    Raises
    ------
    InputError
        When no item has a usable position.
    """
    home = mission.home
    if home is not None and is_usable_position(home):
        return home
    for it in mission.items:
        if (home is None or it is not home) and is_usable_position(it):
            return it
    raise InputError("mission has no item with a usable position to centre the local frame on")


def frame_for_mission(mission: Mission, alt0_m: float = 0.0) -> LocalFrame:
    """The mission's local frame (origin: :func:`origin_item`; ``u`` = altitude − ``alt0_m``)."""
    it = origin_item(mission)
    return LocalFrame(it.lat_deg, it.lon_deg, alt0_m)


__all__ = ["LocalFrame", "enu2geodetic", "frame_for_mission", "geodetic2enu", "is_usable_position",
           "origin_item"]
