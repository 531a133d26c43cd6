"""The planetary body and the site frame.

Nothing Earth is hard-coded: the body (its sphere radius and geographic CRS) is data, and a
site's frame is an equirectangular (equidistant cylindrical) projection on that sphere.

Site-frame metres are projected metres minus the projected reference point::

    x = E(lon, lat) - E(lon0, lat0)        (east)
    y = N(lon, lat) - N(lon0, lat0)        (north)

with, for the sphere of radius R, standard parallel lat_ts and central meridian lon_c,
``E = R cos(lat_ts) (lon - lon_c)`` and ``N = R lat`` (angles in radians).  HiRISE RDRs are
distributed in exactly this projection (paper section III.A), so a basemap in it needs no
resampling; the site keeps the basemap's own projection parameters.

Examples
--------
>>> site = SiteFrame.from_reference(lat=-14.5692, lon=175.4729)
>>> x, y = site.from_lonlat(175.4729, -14.5692)
>>> round(float(x), 6), round(float(y), 6)
(0.0, 0.0)
>>> lon, lat = site.to_lonlat(1000.0, 0.0)     # 1 km east
>>> round(float(lon) - 175.4729, 5)
0.01743
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import pyproj
from pyproj.crs import ProjectedCRS
from pyproj.crs.coordinate_operation import EquidistantCylindricalConversion

from .errors import InputError


@dataclass(frozen=True)
class Body:
    """A planetary body: its name, sphere radius and geographic CRS (planetocentric, east)."""

    name: str
    radius_m: float
    geographic_crs: str

    @cached_property
    def crs(self) -> pyproj.CRS:
        """The body's geographic CRS as a :class:`pyproj.CRS`."""
        return pyproj.CRS(self.geographic_crs)


MARS = Body(name="Mars", radius_m=3_396_190.0, geographic_crs="IAU_2015:49900")
"""The IAU Mars 2000 sphere (radius 3,396,190 m), planetocentric latitude, east longitude."""


def equirectangular_crs(body: Body, lon_c: float, lat_ts: float = 0.0) -> pyproj.CRS:
    """The equidistant cylindrical CRS on ``body``'s sphere with the given parameters."""
    conv = EquidistantCylindricalConversion(
        latitude_first_parallel=lat_ts, longitude_natural_origin=lon_c
    )
    return ProjectedCRS(
        conversion=conv, geodetic_crs=body.crs, name=f"{body.name} equirectangular {lon_c:g}E"
    )


@dataclass(frozen=True)
class SiteFrame:
    """A site's reference point and map projection.

    ``crs_wkt`` is the site's projected CRS (an equirectangular projection on the body's
    sphere); ``lat0``/``lon0`` is the reference point that site-frame metres count from.
    """

    lat0: float
    lon0: float
    crs_wkt: str
    body: Body = field(default=MARS)

    @classmethod
    def from_reference(
        cls,
        lat: float,
        lon: float,
        *,
        body: Body = MARS,
        lon_c: float | None = None,
        lat_ts: float | None = None,
    ) -> SiteFrame:
        """A site at (lat, lon) in an equirectangular projection centred on it by default."""
        if not (-90.0 <= lat <= 90.0) or not math.isfinite(lon):
            raise InputError(f"site reference point out of range: lat={lat}, lon={lon}")
        crs = equirectangular_crs(
            body, lon if lon_c is None else lon_c, lat if lat_ts is None else lat_ts
        )
        return cls(lat0=float(lat), lon0=float(lon), crs_wkt=crs.to_wkt(), body=body)

    @classmethod
    def from_crs(cls, crs: Any, lat: float, lon: float, *, body: Body = MARS) -> SiteFrame:
        """A site at (lat, lon) drawn in an existing projected CRS (e.g. a basemap's)."""
        c = pyproj.CRS(crs)
        if not c.is_projected:
            raise InputError(f"site CRS must be projected, got {c.name!r}")
        return cls(lat0=float(lat), lon0=float(lon), crs_wkt=c.to_wkt(), body=body)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (for the database and the web API)."""
        return {
            "lat0": self.lat0,
            "lon0": self.lon0,
            "crs_wkt": self.crs_wkt,
            "body": {"name": self.body.name, "radius_m": self.body.radius_m,
                     "geographic_crs": self.body.geographic_crs},
            "origin": list(self.origin),
            "eqc": self.eqc_parameters(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SiteFrame:
        """Inverse of :meth:`to_dict`."""
        b = d.get("body") or {}
        body = Body(b["name"], float(b["radius_m"]), b["geographic_crs"]) if b else MARS
        return cls(float(d["lat0"]), float(d["lon0"]), d["crs_wkt"], body)

    @cached_property
    def crs(self) -> pyproj.CRS:
        """The site's projected CRS."""
        return pyproj.CRS(self.crs_wkt)

    @cached_property
    def _fwd(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(self.body.crs, self.crs, always_xy=True)

    @cached_property
    def _inv(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(self.crs, self.body.crs, always_xy=True)

    @cached_property
    def origin(self) -> tuple[float, float]:
        """Projected (E, N) of the reference point: site (0, 0)."""
        e, n = self._fwd.transform(self.lon0, self.lat0)
        return float(e), float(n)

    def eqc_parameters(self) -> dict[str, float] | None:
        """``{radius_m, lat_ts, lon_c}`` when the site CRS is equirectangular, else None.

        The browser converts site metres to lon/lat with these (the formulas in the module
        docstring), so it needs no projection library.
        """
        conv = self.crs.coordinate_operation
        if conv is None or "Equidistant Cylindrical" not in conv.method_name:
            return None
        params = {p.name: p.value for p in conv.params}
        return {
            "radius_m": self.body.radius_m,
            "lat_ts": float(params.get("Latitude of 1st standard parallel", 0.0)),
            "lon_c": float(params.get("Longitude of natural origin", 0.0)),
            "false_easting": float(params.get("False easting", 0.0)),
            "false_northing": float(params.get("False northing", 0.0)),
        }

    def to_lonlat(self, x: Any, y: Any) -> tuple[Any, Any]:
        """Site metres -> planetocentric (lon east, lat) degrees."""
        e0, n0 = self.origin
        return self._inv.transform(np.asarray(x) + e0, np.asarray(y) + n0)

    def from_lonlat(self, lon: Any, lat: Any) -> tuple[Any, Any]:
        """Planetocentric (lon east, lat) degrees -> site metres."""
        e, n = self._fwd.transform(lon, lat)
        e0, n0 = self.origin
        return np.asarray(e) - e0, np.asarray(n) - n0

    def from_projected(self, e: Any, n: Any, crs: Any = None) -> tuple[Any, Any]:
        """Projected coordinates (in ``crs``, default the site's) -> site metres."""
        if crs is not None and not pyproj.CRS(crs).equals(self.crs):
            t = pyproj.Transformer.from_crs(pyproj.CRS(crs), self.crs, always_xy=True)
            e, n = t.transform(e, n)
        e0, n0 = self.origin
        return np.asarray(e, dtype=float) - e0, np.asarray(n, dtype=float) - n0

    def to_projected(self, x: Any, y: Any) -> tuple[Any, Any]:
        """Site metres -> projected coordinates in the site's CRS."""
        e0, n0 = self.origin
        return np.asarray(x, dtype=float) + e0, np.asarray(y, dtype=float) + n0
