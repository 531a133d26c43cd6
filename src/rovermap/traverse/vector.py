"""Vector traverse readers (GeoJSON, KML, shapefile, GeoPackage) through pyogrio.

Each point feature is one traverse row; a line feature gives one row per vertex (a vertex equal
to the previous row's position, as where consecutive line records meet, is dropped).  Feature
properties become columns, matched as in :mod:`.tables`.  Coordinates are read in the CRS the
file carries (a shapefile's ``.prj``, a GeoPackage's SRS); GeoJSON and KML can only say
"WGS 84", which on Mars means "lon/lat degrees", so they are read as lon/lat on the site's body.
``--crs`` overrides the file's CRS.  Shapefiles/GeoPackages of the Analyst's Notebook table
carry positions in their attributes (one row per feature); the features' own last vertices are
kept (``Table.extra["feature_xy"]``) to check them against the columns
(:func:`rovermap.traverse.tables.compare_positions`).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..body import is_geojson_default
from ..errors import InputError
from ..tables import Table, jsonable, norm

MER_REQUIRED = ("site", "drive", "rawx", "rawy", "correctedx", "correctedy")

#: Fields GDAL's LIBKML driver adds to every placemark (kept out of the traverse's props).
KML_STANDARD = {"id", "timestamp", "begin", "end", "altitudeMode", "tessellate", "extrude",
                "visibility", "drawOrder", "icon"}

DRIVERS = {"geojson": "GeoJSON", "kml": "KML", "shp": "ESRI Shapefile", "gpkg": "GPKG"}


def read_vector(path: Path, fmt: str) -> Table:
    """Read the first layer of a vector file into a :class:`Table`."""
    import pyogrio  # here, not at import: it pulls in pandas (~0.3 s on every CLI start)
    import shapely

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            meta, _fids, wkb, values = pyogrio.raw.read(path)
    except Exception as exc:  # pyogrio raises DataSourceError, DataLayerError, ...
        raise InputError(f"{path}: cannot read as {fmt}: {exc}") from None
    names = [str(f) for f in meta["fields"]]
    keep = [j for j, f in enumerate(names) if not (fmt == "kml" and f in KML_STANDARD)]
    names = [names[j] for j in keep]
    values = [values[j] for j in keep]
    if wkb is None or len(wkb) == 0:
        raise InputError(f"{path}: no features")
    n = len(wkb)
    geoms = shapely.from_wkb(wkb)
    cols: dict[str, list[Any]] = {name: [] for name in names}
    where: list[str] = []
    xy: list[tuple[float, float]] = []
    zs: list[float] = []
    per_feature = {norm(c) for c in names} >= set(MER_REQUIRED)  # attributes carry positions
    ends: list[tuple[float, float]] = []
    for i in range(n):
        g = geoms[i]
        label = f"feature {i + 1}"
        if per_feature:
            where.append(label)
            for j, name in enumerate(names):
                cols[name].append(_py(values[j][i]))
            # the feature's own position (its last vertex), to compare with the columns
            c = None if g is None or g.is_empty else shapely.get_coordinates(g)
            ends.append((np.nan, np.nan) if c is None or not len(c) else
                        (float(c[-1][0]), float(c[-1][1])))
            continue
        if g is None or g.is_empty:
            raise InputError(f"{path}: {label}: no geometry")
        parts = list(g.geoms) if g.geom_type in ("MultiPoint", "MultiLineString") else [g]
        rows: list[tuple[float, float, float]] = []
        for part in parts:
            if part.geom_type not in ("Point", "LineString"):
                raise InputError(f"{path}: {label}: {g.geom_type} geometry is not a traverse "
                                 "(points or lines)")
            c = shapely.get_coordinates(part, include_z=True)
            for k, (a, b, z) in enumerate(c):
                prev = rows[-1][:2] if rows else (xy[-1] if xy else None)
                if part.geom_type == "LineString" and k == 0 and prev == (a, b):
                    continue
                rows.append((float(a), float(b), float(z)))
        for k, (a, b, z) in enumerate(rows):
            xy.append((a, b))
            zs.append(z)
            where.append(label if len(rows) == 1 else f"{label} vertex {k + 1}")
            for j, name in enumerate(names):
                cols[name].append(_py(values[j][i]))
    extra: dict[str, Any] = {"crs_implied": implied_crs(path, fmt)}
    if per_feature:
        extra["feature_xy"] = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
        return Table(path, cols, where, geom_crs=meta.get("crs"), kind=fmt, extra=extra)
    arr = np.asarray(xy, dtype=np.float64)
    z = np.asarray(zs, dtype=np.float64)
    crs = meta.get("crs")
    return Table(path, cols, where, geom=arr, geom_z=z if np.isfinite(z).any() else None,
                 geom_crs=crs, kind=fmt, extra=extra)


def implied_crs(path: Path, fmt: str) -> bool:
    """True when the format only implies its CRS (see :func:`rovermap.body.resolve_crs`): KML
    always, GeoJSON without a ``crs`` member or with one naming the default (CRS84)."""
    if fmt == "kml":
        return True
    if fmt != "geojson":
        return False
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (ValueError, UnicodeDecodeError):
        return True
    member = doc.get("crs") if isinstance(doc, dict) else None
    if not isinstance(member, dict):
        return True
    name = (member.get("properties") or {}).get("name")
    return isinstance(name, str) and is_geojson_default(name)


def _py(v: Any) -> Any:
    return jsonable(v)
