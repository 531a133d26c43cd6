"""GeoJSON, GeoPackage and CSV writers (see the package docstring for the CRS choices).

GeoJSON and CSV are written by hand (``json``/``csv``; full float precision, no GDAL needed);
GeoPackage goes through pyogrio (GDAL), which records the Mars CRS in ``gpkg_spatial_ref_sys``.

Examples
--------
>>> CSV_COLUMNS
('idx', 'sol', 'site', 'drive', 'x', 'y', 'lon', 'lat', 'pairs', 'corrected')
>>> _geojson_crs()["properties"]["name"]
'urn:ogc:def:crs:IAU_2015::49900'
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from . import ExportData

CSV_COLUMNS = ("idx", "sol", "site", "drive", "x", "y", "lon", "lat", "pairs", "corrected")
LOCATION_FIELDS = ("name", "idx", "sol", "site", "drive", "pairs", "corrected", "x", "y")
GPKG_VERSION = "1.2"  # widest reader support (ArcGIS, GDAL < 3.7, QGIS 3.x)


def _geojson_crs(urn: str = "urn:ogc:def:crs:IAU_2015::49900") -> dict[str, Any]:
    return {"type": "name", "properties": {"name": urn}}


def _crs_urn(data: ExportData) -> str:
    """``urn:ogc:def:crs:AUTH::CODE`` of the body CRS (what GDAL writes and reads back)."""
    auth = data.frame.body.crs.to_authority(min_confidence=90)
    if auth is None:
        raise InputError(f"the body CRS {data.frame.body.geographic_crs!r} has no authority code "
                         "to name in GeoJSON")
    return f"urn:ogc:def:crs:{auth[0]}::{auth[1]}"


def _fsync_close(fh: Any) -> None:
    fh.flush()
    os.fsync(fh.fileno())


# -- GeoJSON ---------------------------------------------------------------------------------
def build_geojson(data: ExportData) -> dict[str, Any]:
    """A FeatureCollection: the traverse LineString, then one Point per Navcam location."""
    features: list[dict[str, Any]] = []
    if not data.locations_only and len(data) >= 2:
        features.append({
            "type": "Feature",
            "properties": {"kind": "traverse", "name": f"{data.which.capitalize()} traverse",
                           "path": data.which, "points": len(data)},
            "geometry": {"type": "LineString",
                         "coordinates": [[float(a), float(b)]
                                         for a, b in zip(data.lon, data.lat, strict=True)]},
        })
    for i in data.locations:
        row = data.row(int(i))
        props = {"kind": "location", "name": data.location_name(int(i))}
        props.update({k: row[k] for k in LOCATION_FIELDS if k != "name"})
        features.append({
            "type": "Feature", "properties": props,
            "geometry": {"type": "Point", "coordinates": [row["lon"], row["lat"]]},
        })
    return {
        "type": "FeatureCollection",
        "name": data.title,
        "crs": _geojson_crs(_crs_urn(data)),
        "rovermap": {"path": data.which, "site": data.site_name,
                     "note": "coordinates are Mars planetocentric lon/lat (east), not WGS 84"},
        "features": features,
    }


def write_geojson(data: ExportData, path: Path) -> None:
    """Write ``data`` as GeoJSON (Mars lon/lat, top-level ``crs`` member) at ``path``."""
    text = json.dumps(build_geojson(data), allow_nan=False, ensure_ascii=False)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
        _fsync_close(fh)


# -- GeoPackage ------------------------------------------------------------------------------
def write_gpkg(data: ExportData, path: Path) -> None:
    """Write layers ``traverse`` (LineString) and ``locations`` (Point) in the Mars CRS."""
    import pyogrio.raw
    import shapely

    crs = data.frame.body.geographic_crs
    common: dict[str, Any] = {"driver": "GPKG", "crs": crs, "promote_to_multi": False}
    first = True
    if not data.locations_only:
        line = (shapely.linestrings(np.column_stack([data.lon, data.lat]))
                if len(data) >= 2 else None)
        geoms = np.array([] if line is None else [shapely.to_wkb(line)], dtype=object)
        k = len(geoms)
        pyogrio.raw.write(
            path, geoms,
            [np.array([f"{data.which.capitalize()} traverse"] * k, dtype=object),
             np.array([data.which] * k, dtype=object), np.full(k, len(data), dtype=np.int64)],
            fields=["name", "path", "points"], layer="traverse", geometry_type="LineString",
            dataset_options={"VERSION": GPKG_VERSION},
            layer_options={"DESCRIPTION": f"{data.title} (Mars planetocentric lon/lat)"},
            **common,
        )
        first = False
    loc = data.locations
    pts = shapely.points(np.column_stack([data.lon[loc], data.lat[loc]]).reshape(-1, 2))
    names = np.array([data.location_name(int(i)) for i in loc], dtype=object)
    fields = [names, loc.astype(np.int64), data.sol[loc].astype(np.int64),
              data.site[loc].astype(np.int64), data.drive[loc].astype(np.int64),
              data.pairs[loc].astype(np.int64), data.corrected[loc].astype(bool),
              data.xy[loc, 0].astype(np.float64), data.xy[loc, 1].astype(np.float64)]
    pyogrio.raw.write(
        path, np.asarray(shapely.to_wkb(pts), dtype=object).reshape(-1), fields,
        fields=list(LOCATION_FIELDS), layer="locations", geometry_type="Point",
        **({"dataset_options": {"VERSION": GPKG_VERSION}} if first else {}),
        layer_options={"DESCRIPTION": "Navcam locations (pairs >= 3); x, y in site metres"},
        **common,
    )


# -- CSV -------------------------------------------------------------------------------------
def write_csv(data: ExportData, path: Path) -> None:
    """One row per traverse point (or per location with ``locations_only``)."""
    rows = data.locations if data.locations_only else np.arange(len(data))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        for i in rows:
            r = data.row(int(i))
            w.writerow([r["idx"], r["sol"], r["site"], r["drive"], repr(r["x"]), repr(r["y"]),
                        repr(r["lon"]), repr(r["lat"]), r["pairs"], int(r["corrected"])])
        _fsync_close(fh)
