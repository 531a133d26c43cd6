"""GeoJSON, GeoPackage and CSV writers (see the package docstring for the CRS choices).

GeoJSON and CSV are written by hand (``json``/``csv``; full float precision, no GDAL needed);
GeoPackage goes through pyogrio (GDAL), which records the Mars CRS in ``gpkg_spatial_ref_sys``.

Examples
--------
>>> CSV_COLUMNS
('idx', 'sol', 'site', 'drive', 'x', 'y', 'lon', 'lat', 'z', 'pairs', 'corrected', 'location')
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

CSV_COLUMNS = ("idx", "sol", "site", "drive", "x", "y", "lon", "lat", "z", "pairs", "corrected",
               "location")
LOCATION_FIELDS = ("name", "idx", "sol", "site", "drive", "pairs", "corrected", "x", "y", "z")
"""The fixed fields of a location; the imported file's own attributes follow them."""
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
    if data.reference is not None and len(data.reference) >= 2:
        features.append({
            "type": "Feature",
            "properties": {"kind": "reference", "name": "Reference path", "path": "reference",
                           "points": len(data.reference)},
            "geometry": {"type": "LineString",
                         "coordinates": [[float(a), float(b)] for a, b in data.reference]},
        })
    for i in data.locations:
        row = data.row(int(i))
        props = {"kind": "location", "name": data.location_name(int(i))}
        props.update({k: row[k] for k in LOCATION_FIELDS if k != "name"})
        props.update(data.attributes(int(i)))
        features.append({
            "type": "Feature", "properties": props,
            "geometry": {"type": "Point", "coordinates": [row["lon"], row["lat"]]},
        })
    for pl in data.places:
        features.append({
            "type": "Feature",
            "properties": {**{f"src_{k}" if k in ("kind", "name", "x", "y") else k: v
                              for k, v in pl["props"].items()},
                           "kind": "place", "name": pl["name"], "place_kind": pl["kind"],
                           "x": pl["x"], "y": pl["y"]},
            "geometry": {"type": "Point", "coordinates": [pl["lon"], pl["lat"]]},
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
    if data.reference is not None and len(data.reference) >= 2:
        ref = shapely.to_wkb(shapely.linestrings(data.reference))
        pyogrio.raw.write(
            path, np.array([ref], dtype=object),
            [np.array(["Reference path"], dtype=object), np.array(["reference"], dtype=object),
             np.array([len(data.reference)], dtype=np.int64)],
            fields=["name", "path", "points"], layer="reference", geometry_type="LineString",
            dataset_options={"VERSION": GPKG_VERSION} if first else None,
            layer_options={"DESCRIPTION": "the imported reference path (e.g. the Analyst's "
                           "Notebook CORRECTED positions)"},
            **common,
        )
        first = False
    loc = data.locations
    pts = shapely.points(np.column_stack([data.lon[loc], data.lat[loc]]).reshape(-1, 2))
    rows = [data.row(int(i)) for i in loc]
    rows = [{"name": data.location_name(int(i)), **r, **data.attributes(int(i))}
            for i, r in zip(loc, rows, strict=True)]
    names = [*LOCATION_FIELDS, *(a for a in data.attribute_names(loc) if a not in LOCATION_FIELDS)]
    values, masks = _columns(rows, names, ints=("idx", "sol", "site", "drive", "pairs"),
                             bools=("corrected",))
    pyogrio.raw.write(
        path, np.asarray(shapely.to_wkb(pts), dtype=object).reshape(-1), values,
        fields=names, field_mask=masks, layer="locations", geometry_type="Point",
        dataset_options={"VERSION": GPKG_VERSION} if first else None,
        layer_options={"DESCRIPTION": "Navcam locations (every drive end, or pairs >= 3); "
                       "x, y in site metres; empty where unknown"},
        **common,
    )
    if data.places:
        prow = [{"name": p["name"], "kind": p["kind"], "x": p["x"], "y": p["y"],
                 **{f"src_{k}" if k in ("name", "kind", "x", "y") else k:
                    json.dumps(v) if isinstance(v, (list, dict)) else v
                    for k, v in p["props"].items()}} for p in data.places]
        pnames: list[str] = list(dict.fromkeys(k for r in prow for k in r))
        pvals, pmasks = _columns(prow, pnames, ints=(), bools=())
        ppts = shapely.points([[p["lon"], p["lat"]] for p in data.places])
        pyogrio.raw.write(
            path, np.asarray(shapely.to_wkb(ppts), dtype=object).reshape(-1), pvals,
            fields=pnames, field_mask=pmasks, layer="places", geometry_type="Point",
            layer_options={"DESCRIPTION": "places (science targets, named features)"},
            **common,
        )


def _columns(rows: list[dict[str, Any]], names: list[str], *, ints: tuple[str, ...],
             bools: tuple[str, ...]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Field arrays and null masks for GDAL: integers, booleans, floats for numbers, text
    otherwise; None is null (empty), never -1."""
    values: list[np.ndarray] = []
    masks: list[np.ndarray] = []
    for name in names:
        col = [r.get(name) for r in rows]
        mask = np.array([v is None for v in col], dtype=bool)
        kinds = {type(v) for v in col if v is not None}
        if name in bools or kinds == {bool}:
            arr = np.array([bool(v) for v in col], dtype=bool)
        elif name in ints or kinds == {int}:
            arr = np.array([0 if v is None else int(v) for v in col], dtype=np.int64)
        elif kinds and kinds <= {int, float}:
            arr = np.array([np.nan if v is None else float(v) for v in col], dtype=np.float64)
        else:
            arr = np.array(["" if v is None else str(v) for v in col], dtype=object)
        values.append(arr)
        masks.append(mask)
    return values, masks


# -- CSV -------------------------------------------------------------------------------------
def write_csv(data: ExportData, path: Path) -> None:
    """One row per traverse point (or per location with ``locations_only``), the imported
    file's own attributes after the fixed columns; unknown values are empty cells."""
    rows = data.locations if data.locations_only else np.arange(len(data))
    is_loc = np.zeros(len(data), dtype=bool)
    is_loc[data.locations] = True
    extra = [a for a in data.attribute_names(rows) if a not in CSV_COLUMNS]

    def cell(v: Any) -> str:
        if v is None:
            return ""
        if isinstance(v, bool):
            return str(int(v))
        return repr(v) if isinstance(v, float) else str(v)

    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([*CSV_COLUMNS, *extra])
        for i in rows:
            r = data.row(int(i))
            r["location"] = bool(is_loc[int(i)])
            a = data.attributes(int(i))
            w.writerow([cell(r[c]) for c in CSV_COLUMNS] + [cell(a.get(c)) for c in extra])
        _fsync_close(fh)
