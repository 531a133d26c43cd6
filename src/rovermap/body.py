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
from .types import FloatArray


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

    @cached_property
    def geod(self) -> pyproj.Geod:
        """Geodesics on the body's sphere (``a = b = radius_m``)."""
        return pyproj.Geod(a=self.radius_m, b=self.radius_m)

    def distance(self, lon1: Any, lat1: Any, lon2: Any, lat2: Any) -> FloatArray:
        """Ground (great-circle) distance in metres between lon/lat degrees, elementwise.

        >>> round(float(MARS.distance(0.0, 0.0, 1.0, 0.0)), 3)    # 1 degree of the equator
        59274.698
        """
        _, _, d = self.geod.inv(np.asarray(lon1, dtype=float), np.asarray(lat1, dtype=float),
                                np.asarray(lon2, dtype=float), np.asarray(lat2, dtype=float))
        return np.asarray(d, dtype=np.float64)


MARS = Body(name="Mars", radius_m=3_396_190.0, geographic_crs="IAU_2015:49900")
"""The IAU Mars 2000 sphere (radius 3,396,190 m), planetocentric latitude, east longitude."""


EARTH_RADIUS_M = 6_378_137.0
"""WGS 84's semi-major axis: a CRS on an ellipsoid this size is an Earth CRS."""


def parse_crs(crs: Any, where: str) -> pyproj.CRS:
    """``crs`` (PROJ string, WKT, authority code, :class:`pyproj.CRS`) or InputError naming
    ``where`` (the file, or the file and the option)."""
    if isinstance(crs, pyproj.CRS):
        return crs
    try:
        return pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as exc:
        raise InputError(f"{where}: unknown CRS {crs!r}: {exc}") from None


def on_body(crs: pyproj.CRS, body: Body) -> bool:
    """True when ``crs`` is defined on ``body``'s sphere (its ellipsoid has the body's radius
    to 1 ppm; a CRS without an ellipsoid, e.g. engineering, is not)."""
    e = crs.ellipsoid
    r = body.radius_m
    return e is not None and abs(e.semi_major_metre - r) <= 1e-6 * r


def check_body_crs(crs: Any, body: Body, *, where: str, source: str = "CRS") -> pyproj.CRS:
    """The CRS policy: positions on ``body`` are read only in a CRS on ``body``.

    An Earth CRS (WGS 84 and every other CRS on a 6378 km ellipsoid) or one of another body is
    an :class:`~rovermap.errors.InputError` naming ``where`` (the file) and ``source`` (``the
    file's CRS`` or ``--crs``) and saying how to give the body's CRS; so are CRSs that are
    neither geographic nor projected.  Used by every reader (traverses, places,
    observations): there is no silent "read WGS 84 degrees as Mars degrees".

    >>> check_body_crs("IAU_2015:49900", MARS, where="t.csv").name
    'Mars (2015) - Sphere / Ocentric'
    >>> check_body_crs("EPSG:4326", MARS, where="t.csv")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    rovermap.errors.InputError: t.csv: CRS 'WGS 84' is an Earth CRS (radius 6378137 m), ...
    """
    c = parse_crs(crs, where)
    if not on_body(c, body):
        e = c.ellipsoid
        r = None if e is None else e.semi_major_metre
        earth = r is not None and abs(r - EARTH_RADIUS_M) < 30_000.0
        what = "an Earth CRS" if earth else "a CRS of another body"
        radius = "no ellipsoid" if r is None else f"radius {r:.0f} m"
        src = "" if source == "CRS" else f" ({source})"
        raise InputError(
            f"{where}: CRS {c.name!r}{src} is {what} ({radius}), not on {body.name} "
            f"({body.radius_m:.0f} m); if the degrees are {body.name} lon/lat pass --crs "
            f"{body.geographic_crs}, else give the file's {body.name} CRS with --crs")
    if not (c.is_geographic or c.is_projected):
        raise InputError(f"{where}: CRS {c.name!r} is neither geographic nor projected")
    return c


GEOJSON_DEFAULT_NAMES = ("crs84", "epsg:4326", "epsg::4326", "ogc:1.3:crs84", "ogc::crs84")


def is_geojson_default(name: str) -> bool:
    """True for a GeoJSON ``crs`` member naming the format's default (WGS 84 lon/lat,
    ``urn:ogc:def:crs:OGC:1.3:CRS84``), which GDAL writes on every GeoJSON file: it says
    "lon/lat degrees", nothing about the body, and is read as the body's lon/lat.

    >>> is_geojson_default("urn:ogc:def:crs:OGC:1.3:CRS84"), is_geojson_default("EPSG:32633")
    (True, False)
    """
    n = name.strip().lower().replace("urn:ogc:def:crs:", "")
    return n in GEOJSON_DEFAULT_NAMES or n.endswith("crs84")


def resolve_crs(
    where: str, *, body: Body, user: Any = None, stated: Any = None, implied: bool = False
) -> pyproj.CRS | None:
    """The CRS to read a file's positions in; None means ``body`` lon/lat degrees.

    ``user`` (``--crs``) wins; else the CRS the file ``stated`` (a ``.prj``, a GeoPackage SRS,
    a GeoJSON ``crs`` member); ``implied`` marks a CRS the format implies without saying it
    (GeoJSON and KML are WGS 84 lon/lat by specification, and GeoJSON files carry a ``crs``
    member naming it only because GDAL writes one; see :func:`is_geojson_default`), read as
    lon/lat on ``body``: those formats cannot say anything else.  A CRS a shapefile or
    GeoPackage states, or a GeoJSON member naming any other CRS, is used as stated.
    Whatever is used must pass :func:`check_body_crs`.

    >>> resolve_crs("a.geojson", body=MARS, stated="EPSG:4326", implied=True) is None
    True
    """
    if user is not None:
        return check_body_crs(user, body, where=where, source="--crs")
    if stated is not None and not implied:
        return check_body_crs(stated, body, where=where, source="the file's CRS")
    return None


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

    # -- ground distances and the local scale (issue 10 item 3) ---------------------------
    def ground_distance(self, x1: Any, y1: Any, x2: Any, y2: Any) -> FloatArray:
        """Ground distance on the body's sphere (metres) between site-frame points.

        Site metres are projected metres, which are ground metres only on the standard
        parallel; this is the true distance (pyproj ``Geod``), good at any latitude.

        >>> s = SiteFrame.from_reference(lat=70.0, lon=10.0, lat_ts=0.0)
        >>> round(float(s.ground_distance(0, 0, 1000, 0)), 2)   # eqc metres at 70 N
        342.02
        """
        lon1, lat1 = self.to_lonlat(x1, y1)
        lon2, lat2 = self.to_lonlat(x2, y2)
        return self.body.distance(lon1, lat1, lon2, lat2)

    def path_length(self, xy: Any) -> float:
        """Ground length (metres) of the polyline of site-frame points ``xy`` (n, 2)."""
        a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(a) < 2:
            return 0.0
        return float(self.ground_distance(a[:-1, 0], a[:-1, 1], a[1:, 0], a[1:, 1]).sum())

    def local_scale(self, y: Any = 0.0) -> tuple[FloatArray, FloatArray]:
        """Projected metres per ground metre (east, north) at site-frame northing ``y``
        (on the reference meridian).

        For the site's equirectangular projection ``E = R cos(lat_ts) lon``, ``N = R lat``
        these are ``cos(lat_ts) / cos(lat)`` and 1 exactly (so 1 and 1 on the standard
        parallel); other projected CRSs are measured numerically (1 m steps).

        >>> s = SiteFrame.from_reference(lat=-14.6, lon=175.5, lat_ts=0.0)
        >>> [round(float(v), 5) for v in s.local_scale(0.0)]
        [1.03337, 1.0]
        """
        yy = np.asarray(y, dtype=np.float64)
        eqc = self.eqc_parameters()
        if eqc is not None:
            _, lat = self.to_lonlat(np.zeros_like(yy), yy)
            kx = math.cos(math.radians(eqc["lat_ts"])) / np.cos(np.radians(lat))
            return np.asarray(kx, dtype=np.float64), np.ones_like(yy)
        lon, lat = self.to_lonlat(np.zeros_like(yy), yy)
        r = self.body.radius_m
        dlon = np.degrees(1.0 / (r * np.cos(np.radians(lat))))
        dlat = math.degrees(1.0 / r)
        xe, ye = self.from_lonlat(lon + dlon, lat)
        xn, yn = self.from_lonlat(lon, lat + dlat)
        x0, y0 = self.from_lonlat(lon, lat)
        return (np.asarray(np.hypot(xe - x0, ye - y0), dtype=np.float64),
                np.asarray(np.hypot(xn - x0, yn - y0), dtype=np.float64))

    def place_ground(self, start: Any, offsets: Any) -> FloatArray:
        """Site-frame positions of points given as local ground metres from ``start``.

        ``offsets`` (n, 2) are east/north ground metres (the rover's odometry: RAW x/y, local
        site x/y) relative to the site-frame point ``start``; every step between consecutive
        offsets is scaled by :meth:`local_scale` at its own latitude, so a drive of ``L``
        ground metres is ``L`` ground metres on the map at any latitude (first order in the
        step: under 1e-6 relative for steps of 100 m at 80 degrees).

        >>> s = SiteFrame.from_reference(lat=70.0, lon=0.0, lat_ts=0.0)
        >>> p = s.place_ground((0.0, 0.0), [[0.0, 0.0], [100.0, 0.0]])
        >>> round(float(s.ground_distance(*p[0], *p[1])), 6)
        100.0
        """
        off = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
        x0, y0 = (float(v) for v in np.asarray(start, dtype=np.float64).reshape(2))
        if len(off) == 0:
            return off.copy()
        steps = np.diff(off, axis=0, prepend=np.zeros((1, 2)))

        def mid(v: FloatArray) -> FloatArray:
            return 0.5 * (np.concatenate([[y0], v[:-1]]) + v)

        # northward first (the north scale depends only on the latitude; 1 in eqc), then each
        # step east at its mid-latitude
        guess = y0 + np.cumsum(steps[:, 1])
        y = y0 + np.cumsum(steps[:, 1] * self.local_scale(mid(guess))[1])
        x = x0 + np.cumsum(steps[:, 0] * self.local_scale(mid(y))[0])
        return np.column_stack([x, y])
