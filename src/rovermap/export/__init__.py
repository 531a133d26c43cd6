"""GIS export of the traverse: KML (Google Earth's Mars mode), GeoJSON, GeoPackage and CSV.

The paper's GIS section (section V) delivers corrected traverse paths to Google Earth's Mars mode
as KML and notes that the same data "is also useful in other GIS tools such as ESRI ArcGIS";
this package writes the corrected path (or, with ``original=True``, the reported one) as a line
plus one point per Navcam location (:func:`rovermap.traverse.locations.locations`), with its
sol, site, drive, pair count and whether the location carries a correction (an *anchor*).

Coordinates are Mars planetocentric longitude (east, -180..180 as returned by
:meth:`rovermap.body.SiteFrame.to_lonlat`) and latitude in degrees on the body's sphere
(IAU Mars 2000/2015 sphere, radius 3,396,190 m, CRS ``IAU_2015:49900``):

* **KML** (:mod:`.kml`): ``hint="target=mars"`` on the root element, so Google Earth shows the
  file on Mars; ``lon,lat`` coordinates; ``ExtendedData`` with the attributes.
* **GeoPackage** (:mod:`.vector`): two layers, ``traverse`` (one LineString) and ``locations``
  (Points), both in ``IAU_2015:49900`` (written into ``gpkg_spatial_ref_sys`` with organisation
  ``IAU_2015``, code 49900, and the Mars sphere's WKT).
* **GeoJSON** (:mod:`.vector`): RFC 7946 says GeoJSON coordinates are WGS 84.  There is no
  standard way to say "Mars", so we write Mars lon/lat (in RFC 7946's axis order) and name the
  CRS with the pre-RFC top-level ``"crs"`` member (``urn:ogc:def:crs:IAU_2015::49900``), exactly
  as GDAL writes a non-WGS 84 GeoJSON; GDAL/QGIS honour it, strict RFC 7946 readers will draw
  the path at the same lon/lat on Earth.
* **CSV** (:mod:`.vector`): one row per traverse point (or per location with
  ``locations_only``): ``idx, sol, site, drive, x, y, lon, lat, pairs, corrected``; ``x``/``y``
  are site metres (x east, y north).

Every file is written to a temporary name in the target folder and renamed into place, so an
interrupted export never leaves a half-written file.

Examples
--------
>>> sorted(FORMATS)
['csv', 'geojson', 'gpkg', 'kml']
>>> FORMATS["kml"].media_type
'application/vnd.google-earth.kml+xml'
"""

from __future__ import annotations

import errno
import json
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..body import SiteFrame
from ..build import atomic_file
from ..errors import DiskSpaceError, InputError, InputNotFoundError, NotFoundError
from ..project import Project
from ..tables import jsonable
from ..traverse.locations import MIN_PAIRS
from ..traverse.locations import locations as traverse_locations
from ..types import XY, FloatArray

ROW_FIELDS = ("idx", "sol", "site", "drive", "pairs", "corrected", "x", "y", "lon", "lat", "z")
"""The fields of :meth:`ExportData.row`."""

LOCATION_MIN_PAIRS = MIN_PAIRS
"""A traverse point with at least this many Navcam stereo pairs is a Navcam location (with
pairs information; without, every drive end is: :func:`rovermap.traverse.locations.locations`)."""

MARS_CRS_URN = "urn:ogc:def:crs:IAU_2015::49900"


@dataclass(frozen=True)
class Format:
    """An export format: file extension and HTTP media type."""

    name: str
    ext: str
    media_type: str


FORMATS: dict[str, Format] = {
    "kml": Format("kml", ".kml", "application/vnd.google-earth.kml+xml"),
    "geojson": Format("geojson", ".geojson", "application/geo+json"),
    "gpkg": Format("gpkg", ".gpkg", "application/geopackage+sqlite3"),
    "csv": Format("csv", ".csv", "text/csv"),
}


@dataclass(frozen=True)
class ExportData:
    """Everything a writer needs, already in both site metres and Mars lon/lat.

    Arrays have one entry per traverse point; ``locations`` indexes the Navcam locations
    (``pairs >= 3``).  ``corrected[i]`` is True when point ``i`` is an anchor (a location the
    user moved).  ``which`` is ``"corrected"`` or ``"reported"``: the path ``xy`` holds.
    """

    frame: SiteFrame
    site_name: str
    which: str
    xy: FloatArray
    lon: FloatArray
    lat: FloatArray
    sol: np.ndarray
    site: np.ndarray
    drive: np.ndarray
    pairs: np.ndarray
    corrected: np.ndarray
    locations: np.ndarray
    locations_only: bool = False
    z: FloatArray | None = None
    """Heights (m, NaN unknown): from the file, or from a DEM with ``z_from_dem``."""
    props: list[dict[str, Any]] | None = None
    """Each row's other attributes from the imported file (sol/site/drive aside)."""
    index: np.ndarray | None = None
    """The traverse point index of each row (rows may be a subset: the reference path)."""
    reference: FloatArray | None = None
    """``(k, 2)`` lon/lat of the reference path written as a layer of its own, or None."""
    places: tuple[dict[str, Any], ...] = ()
    """Places (name, kind, x, y, lon, lat, props) written as a layer of their own."""

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @property
    def crs_wkt(self) -> str:
        """WKT of the body's geographic CRS (what every export's coordinates are in)."""
        return str(self.frame.body.crs.to_wkt())

    @property
    def title(self) -> str:
        return f"{self.site_name}: {self.which} traverse"

    def row(self, i: int) -> dict[str, Any]:
        """The attributes of row ``i`` as plain Python values; unknown ones are None (empty
        in every format, never -1)."""

        def known(v: Any) -> int | None:
            return None if int(v) < 0 else int(v)

        z = None if self.z is None or not np.isfinite(self.z[i]) else float(self.z[i])
        return {
            "idx": int(i if self.index is None else self.index[i]),
            "sol": known(self.sol[i]), "site": known(self.site[i]),
            "drive": known(self.drive[i]), "pairs": int(self.pairs[i]),
            "corrected": bool(self.corrected[i]),
            "x": float(self.xy[i, 0]), "y": float(self.xy[i, 1]),
            "lon": float(self.lon[i]), "lat": float(self.lat[i]), "z": z,
        }

    def attributes(self, i: int) -> dict[str, Any]:
        """Row ``i``'s other attributes from the imported file, as scalars (lists and objects
        as JSON text); names that clash with :meth:`row`'s are prefixed ``src_``."""
        if not self.props:
            return {}
        out: dict[str, Any] = {}
        for k, v in self.props[i].items():
            v = jsonable(v)
            if isinstance(v, (list, dict)):
                v = json.dumps(v, allow_nan=False)
            key = f"src_{k}" if k in ROW_FIELDS or k in ("name", "kind") else str(k)
            out[key] = v
        return out

    def attribute_names(self, rows: Iterable[int] | None = None) -> list[str]:
        """The union of :meth:`attributes` names over ``rows`` (default all), first seen first."""
        seen: dict[str, None] = {}
        for i in (range(len(self)) if rows is None else rows):
            seen.update(dict.fromkeys(self.attributes(int(i))))
        return list(seen)

    def location_name(self, i: int) -> str:
        parts = []
        if self.sol[i] >= 0:
            parts.append(f"Sol {int(self.sol[i])}")
        if self.site[i] >= 0:
            parts.append(f"site {int(self.site[i])}")
        if self.drive[i] >= 0:
            parts.append(f"drive {int(self.drive[i])}")
        name = ", ".join(parts) if parts else f"Location {i}"
        return name[0].upper() + name[1:]


def _corrected(project: Project) -> tuple[FloatArray, dict[int, XY]]:
    """The corrected path and its anchors, or the reported path and no anchors.

    Uses :func:`rovermap.corrections.current_positions`; while that module does not exist
    yet, the corrected path is the reported one.
    """
    try:
        from ..corrections import current_positions
    except ImportError as exc:
        if getattr(exc, "name", None) not in (None, "rovermap.corrections"):
            raise
        trav = project.traverse()
        xy = np.zeros((0, 2)) if trav is None else trav.xy
        return np.asarray(xy, dtype=np.float64), {}
    pos, anchors = current_positions(project)
    return np.asarray(pos, dtype=np.float64), {int(k): v for k, v in anchors.items()}


def collect(
    project: Project,
    *,
    positions: npt.ArrayLike | None = None,
    anchors: Mapping[int, XY] | None = None,
    original: bool = False,
    locations_only: bool = False,
    reference: bool = False,
    with_reference: bool = False,
    with_places: bool = False,
    z_from_dem: bool = False,
) -> ExportData:
    """Gather the traverse, the path to write and its lon/lat from ``project``.

    ``reference`` writes the imported reference path (rows without a reference position are
    left out) instead of the corrected one; ``with_reference`` adds it as a layer of its own
    beside the corrected (or reported) path; ``with_places`` adds the project's places as a
    layer; ``z_from_dem`` fills heights the file did not give from the top-most DEM layer
    under each point.

    ``positions`` (n, 2) site metres overrides the corrected path; without it the corrected
    path comes from :func:`_corrected`.  ``anchors`` (default: the project's, from
    :func:`_corrected`) set the ``corrected`` flags.  With ``original`` the reported path is
    written; the flags still say which locations are anchored.
    """
    frame = project.require_site()
    trav = project.traverse()
    if trav is None or len(trav) == 0:
        raise NotFoundError(f"{project.root}: no traverse to export; import one first "
                            "(`rovermap traverse add`)")
    n = len(trav)
    if positions is None:
        pos, anc = _corrected(project)
        if anchors is None:
            anchors = anc
    else:
        pos = np.asarray(positions, dtype=np.float64)
        if anchors is None:
            anchors = _corrected(project)[1]
    if pos.shape != (n, 2):
        raise InputError(f"positions must have shape ({n}, 2) like the traverse, got {pos.shape}")
    if original and reference:
        raise InputError("choose --original or --reference, not both")
    rows = np.arange(n)
    ref = trav.corrected_xy
    if (reference or with_reference) and (ref is None or not np.isfinite(ref).all(axis=1).any()):
        raise NotFoundError(f"{project.root}: the traverse has no reference positions to "
                            "export (its file had no CORRECTED or other reference columns)")
    if original:
        pos = trav.xy
    if reference:
        assert ref is not None
        rows = np.flatnonzero(np.isfinite(ref).all(axis=1))
        pos = ref[rows]
    if not np.isfinite(pos).all():
        raise InputError("the traverse positions to export contain NaN or infinite values")
    pos = np.array(pos, dtype=np.float64)
    m = len(rows)
    lon, lat = frame.to_lonlat(pos[:, 0], pos[:, 1])
    corrected = np.zeros(n, dtype=bool)
    for k in anchors:
        if 0 <= int(k) < n:
            corrected[int(k)] = True
    z = np.array(trav.z, dtype=np.float64)
    if z_from_dem:
        z = _z_from_dem(project, pos, z, rows)
    loc = traverse_locations(trav, (int(m_["point"]) for m_ in project.mosaics()))
    # locations as row numbers of this export (the reference path may leave rows out)
    where = np.full(n, -1, dtype=np.int64)
    where[rows] = np.arange(m)
    loc = where[loc]
    loc = loc[loc >= 0]
    ref_ll = None
    if with_reference and ref is not None:
        ok = np.isfinite(ref).all(axis=1)
        rl, rb = frame.to_lonlat(ref[ok, 0], ref[ok, 1])
        ref_ll = np.column_stack([np.asarray(rl, float).reshape(-1), np.asarray(rb, float)
                                  .reshape(-1)])
    places: tuple[dict[str, Any], ...] = ()
    if with_places:
        pl = project.places()
        if pl:
            px = np.array([p.x for p in pl], dtype=np.float64)
            py = np.array([p.y for p in pl], dtype=np.float64)
            plon, plat = frame.to_lonlat(px, py)
            places = tuple(
                {"name": p.name, "kind": p.kind, "x": p.x, "y": p.y,
                 "lon": float(np.asarray(plon).reshape(-1)[j]),
                 "lat": float(np.asarray(plat).reshape(-1)[j]), "props": jsonable(p.props)}
                for j, p in enumerate(pl))
    name = project.get_meta("site_name") or project.root.resolve().name or "site"
    which = "reported" if original else "reference" if reference else "corrected"
    return ExportData(
        frame=frame, site_name=str(name), which=which,
        xy=pos, lon=np.asarray(lon, dtype=np.float64).reshape(m),
        lat=np.asarray(lat, dtype=np.float64).reshape(m),
        sol=trav.sol[rows], site=trav.site[rows], drive=trav.drive[rows],
        pairs=trav.pairs[rows], corrected=corrected[rows],
        locations=loc, locations_only=locations_only,
        z=z[rows], props=None if trav.props is None else [trav.props[int(i)] for i in rows],
        index=rows, reference=ref_ll, places=places,
    )


def _z_from_dem(project: Project, xy: FloatArray, z: FloatArray, rows: np.ndarray) -> FloatArray:
    """``z`` with its unknown (NaN) values at ``rows`` filled from the top-most DEM layer under
    each point (:func:`rovermap.raster.query_layers`); still NaN where no DEM covers it."""
    from ..raster import query_layers

    out = z.copy()
    for k, i in enumerate(rows.tolist()):
        if np.isfinite(out[i]):
            continue
        elev = query_layers(project, float(xy[k, 0]), float(xy[k, 1])).get("elevation")
        if elev is not None and elev.get("value") is not None:
            out[i] = float(elev["value"])
    return out


def check_format(fmt: str) -> Format:
    """The :class:`Format` named ``fmt`` (case-insensitive), or InputError."""
    f = FORMATS.get(str(fmt).lower().lstrip("."))
    if f is None:
        raise InputError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return f


def format_from_path(path: str | os.PathLike[str]) -> str:
    """The format implied by a file name's extension (``.json`` counts as GeoJSON)."""
    suffix = Path(path).suffix.lower()
    for f in FORMATS.values():
        if suffix == f.ext:
            return f.name
    if suffix == ".json":
        return "geojson"
    raise InputError(f"{path}: cannot tell the export format from the extension {suffix!r}; "
                     f"pass --format ({', '.join(FORMATS)})")


def default_filename(data: ExportData, fmt: str) -> str:
    """``<site>-traverse-<corrected|reported>[-locations].<ext>`` with a file-safe site name."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", data.site_name).strip("._") or "site"
    tail = "-locations" if data.locations_only else ""
    return f"{safe}-traverse-{data.which}{tail}{check_format(fmt).ext}"


def _writer(fmt: str) -> Callable[[ExportData, Path], None]:
    from . import kml, vector

    return {"kml": kml.write_kml, "geojson": vector.write_geojson,
            "gpkg": vector.write_gpkg, "csv": vector.write_csv}[fmt]


def write_atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary sibling of ``path``, then rename it to ``path``
    (:func:`rovermap.build.atomic_file`: fsync, rename, removed on any error)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give a file name to export to")
    parent = path.parent
    if not parent.is_dir():
        raise InputNotFoundError(f"{path}: the folder {parent} does not exist")
    try:
        with atomic_file(path) as tmp:
            write(tmp)
    except OSError as exc:
        if exc.errno == errno.ENOSPC:
            raise DiskSpaceError(f"{path}: not enough disk space; nothing was written") from exc
        if isinstance(exc, PermissionError):
            raise InputError(f"{path}: cannot write here ({exc.strerror})") from exc
        raise
    return path


def export_traverse(
    project: Project,
    path: str | os.PathLike[str],
    fmt: str,
    *,
    positions: npt.ArrayLike | None = None,
    original: bool = False,
    anchors: Mapping[int, XY] | None = None,
    locations_only: bool = False,
    **options: bool,
) -> Path:
    """Write the corrected (or, with ``original``, the reported) traverse to ``path``.

    ``fmt`` is ``kml``, ``geojson``, ``gpkg`` or ``csv``.  ``positions`` is the corrected path
    in site metres, shape (n, 2) (default: the project's current corrections);
    ``anchors`` marks which locations are corrected (default: the project's current anchors;
    pass them with ``positions`` to skip recomputing).  ``locations_only`` leaves out
    the line (and, in CSV, the non-location rows).  ``options`` are :func:`collect`'s
    ``reference``, ``with_reference``, ``with_places``, ``z_from_dem``.  Returns ``path``.
    """
    f = check_format(fmt)
    data = collect(project, positions=positions, anchors=anchors, original=original,
                   locations_only=locations_only, **options)
    return write_export(data, path, f.name)


def write_export(data: ExportData, path: str | os.PathLike[str], fmt: str) -> Path:
    """Write already collected ``data`` to ``path`` in ``fmt`` (atomically); returns ``path``."""
    write = _writer(check_format(fmt).name)
    return write_atomic(Path(path), lambda tmp: write(data, tmp))


def export_bytes(
    project: Project,
    fmt: str,
    *,
    positions: npt.ArrayLike | None = None,
    original: bool = False,
    anchors: Mapping[int, XY] | None = None,
    locations_only: bool = False,
    **options: bool,
) -> tuple[bytes, str, str]:
    """The export as ``(bytes, media_type, filename)`` for an HTTP download."""
    f = check_format(fmt)
    data = collect(project, positions=positions, anchors=anchors, original=original,
                   locations_only=locations_only, **options)
    write = _writer(f.name)
    with tempfile.TemporaryDirectory(prefix="rovermap-export-") as d:
        out = Path(d) / f"export{f.ext}"
        write(data, out)
        body = out.read_bytes()
    return body, f.media_type, default_filename(data, f.name)


__all__ = [
    "FORMATS", "LOCATION_MIN_PAIRS", "ExportData", "Format", "check_format", "collect",
    "default_filename", "export_bytes", "export_traverse", "format_from_path", "write_atomic",
    "write_export",
]
