"""Per-location Navcam products: DEM GeoTIFF, overhead image, its tile pyramid (paper III.A).

For the traverse location ``P`` (its row index in the project's traverse) the products are::

    DATA/navcam/<P>/dem.tif          float32 heights (z up, metres relative to the rover), 2 cm,
                                     nodata -32767, in the site CRS at the location's position
    DATA/navcam/<P>/overhead.tif     grey + alpha uint8 (RGBA for colour clouds), 1 cm, same CRS
    DATA/navcam/<P>/product.json     written last: the inputs, site/drive, position, figures
    DATA/tiles/mosaic-<P>/<build>/   the overhead image's pyramid, kind "mosaic", extent relative
                                     to the location: [-15, -15, 15, 15]

A location is *done* exactly when its ``product.json`` and the ``pyramid.json`` of the build
it names (``tiles/mosaic-<P>/<build>/``, :mod:`rovermap.layers`) exist and ``product.json``
names the same inputs (path, size, mtime); every file is written under a temporary name and
renamed into place (:mod:`rovermap.build`), and a rebuild makes a new build, so a rebuilt
mosaic has new tile URLs.

The GeoTIFFs are georeferenced in the site's projected CRS: the grid's north-west corner is
at site metres ``(x0 - 15, y0 + 15)`` (``(x0, y0)`` the location's position when they were
made), i.e. projected ``site.to_projected(x0 - 15, y0 + 15)``.  The tile pyramid is relative
to the location, so a correction moves it without rebuilding; ``rovermap dem export``
re-georeferences the DEM at the current (corrected) position.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import rasterio
from affine import Affine
from rasterio.enums import ColorInterp

from .. import corrections
from ..body import SiteFrame
from ..build import atomic_file, pause_at, settle, sweep
from ..dem import dem_and_overhead, fill_gaps, hillshade
from ..errors import InputError, NotFoundError, RovermapError
from ..layers import LEGACY_BUILD, new_build_id, pyramid_dir
from .readers import read_cloud

if TYPE_CHECKING:
    from ..project import Project

__all__ = [
    "DEM_NODATA",
    "SIZE_M",
    "build_location",
    "is_done",
    "location_position",
    "mosaic_id",
    "register",
    "write_dem_tif",
    "write_hillshade_tif",
    "write_overhead_tif",
]

DEM_NODATA = -32767.0
SIZE_M = 30.0
DEM_CELL_M = 0.02
IMAGE_CELL_M = 0.01
ZLEVEL = 1
"""Deflate level of the product GeoTIFFs."""


def mosaic_id(point: int) -> str:
    """The layer id of a location's overhead-image pyramid: ``mosaic-<point>``."""
    return f"mosaic-{int(point)}"


def location_position(project: Project, point: int) -> tuple[float, float]:
    """Where location ``point`` is on the map now: its corrected position, else the reported.

    Uses :func:`rovermap.corrections.current_positions` (the fabric-stretched path through the
    anchors) when that module is present; otherwise the traverse's reported position.
    """
    trav = project.traverse()
    if trav is None:
        raise NotFoundError(f"{project.root}: the project has no traverse")
    if not 0 <= int(point) < len(trav):
        raise NotFoundError(f"no traverse location {point} (the traverse has {len(trav)})")
    pos = np.asarray(corrections.current_positions(project)[0], dtype=np.float64)
    if pos.shape == trav.xy.shape and np.isfinite(pos[point]).all():
        return float(pos[point, 0]), float(pos[point, 1])
    return float(trav.xy[point, 0]), float(trav.xy[point, 1])


# -- GeoTIFF writers ----------------------------------------------------------------------------
def _transform(site: SiteFrame, x0: float, y0: float, size_m: float, cell_m: float) -> Affine:
    e, n = site.to_projected(x0 - size_m / 2, y0 + size_m / 2)
    return Affine(cell_m, 0.0, float(e), 0.0, -cell_m, float(n))  # north-up, square cells


def _atomic_tif(path: Path, profile: dict[str, Any], bands: npt.NDArray[Any],
                colorinterp: Sequence[ColorInterp] | None = None) -> None:
    with atomic_file(Path(path)) as tmp, rasterio.open(tmp, "w", **profile) as ds:
        ds.write(bands)
        if colorinterp is not None:
            ds.colorinterp = colorinterp


def _profile(site: SiteFrame, x0: float, y0: float, shape: tuple[int, int], cell_m: float,
             size_m: float, dtype: str, count: int, nodata: float | None) -> dict[str, Any]:
    h, w = shape
    prof: dict[str, Any] = {
        "driver": "GTiff", "width": w, "height": h, "count": count, "dtype": dtype,
        "crs": site.crs_wkt, "transform": _transform(site, x0, y0, size_m, cell_m),
        "tiled": True, "blockxsize": 256, "blockysize": 256, "compress": "deflate",
        # deflate level 1: ~2.5x less CPU than the default 6 for files ~3 % (DEM) to ~30 %
        # (overhead image) bigger; every location writes both (the dense demo: 395)
        "zlevel": ZLEVEL,
    }
    if dtype == "float32":
        prof["predictor"] = 3
    if nodata is not None:
        prof["nodata"] = nodata
    return prof


def write_dem_tif(path: Path, dem: npt.ArrayLike, site: SiteFrame, x0: float, y0: float,
                  *, cell_m: float = DEM_CELL_M, size_m: float = SIZE_M) -> None:
    """A float32 DEM GeoTIFF (NaN -> nodata -32767) centred on site metres ``(x0, y0)``."""
    z = np.asarray(dem, dtype=np.float32)
    out = np.where(np.isnan(z), np.float32(DEM_NODATA), z)[None]
    _atomic_tif(Path(path), _profile(site, x0, y0, z.shape, cell_m, size_m, "float32", 1,
                                     DEM_NODATA), out)


def write_hillshade_tif(path: Path, dem: npt.ArrayLike, site: SiteFrame, x0: float, y0: float,
                        *, cell_m: float = DEM_CELL_M, size_m: float = SIZE_M) -> None:
    """A uint8 hillshade GeoTIFF of a DEM (0 = nodata), same grid as :func:`write_dem_tif`."""
    hs = hillshade(dem, cell_m)
    _atomic_tif(Path(path), _profile(site, x0, y0, hs.shape, cell_m, size_m, "uint8", 1, 0),
                hs[None])


def write_overhead_tif(path: Path, img: npt.ArrayLike, site: SiteFrame, x0: float, y0: float,
                       *, cell_m: float = IMAGE_CELL_M, size_m: float = SIZE_M) -> None:
    """The overhead image (grey+alpha or RGBA uint8) as a GeoTIFF with an alpha band."""
    a = np.asarray(img, dtype=np.uint8)
    bands = np.moveaxis(a, -1, 0)
    ci = [ColorInterp.gray, ColorInterp.alpha] if a.shape[-1] == 2 else \
        [ColorInterp.red, ColorInterp.green, ColorInterp.blue, ColorInterp.alpha]
    prof = _profile(site, x0, y0, a.shape[:2], cell_m, size_m, "uint8", a.shape[-1], None)
    # ALPHA=YES writes the TIFF ExtraSamples tag, so every reader (libvips for the pyramid,
    # GDAL, QGIS) sees the last band as unassociated alpha, not as a colour band.
    prof["photometric"] = "RGB" if a.shape[-1] == 4 else "MINISBLACK"
    prof["alpha"] = "YES"
    _atomic_tif(Path(path), prof, bands, ci)


# -- one location -------------------------------------------------------------------------------
def input_stamp(files: Sequence[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """What identifies a location's inputs: each file's resolved path, size and mtime."""
    out = []
    for f in sorted(str(Path(f).resolve()) for f in files):
        try:
            st = os.stat(f)
            out.append({"path": f, "size": st.st_size, "mtime_ns": st.st_mtime_ns})
        except OSError:
            out.append({"path": f, "size": None, "mtime_ns": None})
    return out


def product_dir(root: Path, point: int) -> Path:
    return Path(root) / "navcam" / str(int(point))


def is_done(
    root: Path, point: int, files: Sequence[str | os.PathLike[str]]
) -> dict[str, Any] | None:
    """The product.json of a finished location built from exactly ``files``, else None."""
    pj = product_dir(root, point) / "product.json"
    try:
        prod = json.loads(pj.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(prod, dict) or not isinstance(prod.get("info"), dict):
        return None
    build = str(prod["info"].get("build") or LEGACY_BUILD)
    if not (pyramid_dir(Path(root) / "tiles", mosaic_id(point), build) / "pyramid.json").exists():
        return None
    if prod.get("inputs") != input_stamp(files):
        return None
    for k in ("dem", "overhead"):
        if not (Path(root) / prod.get(k, "")).is_file():
            return None
    return dict(prod)


def _build_tiles(root: Path, point: int, overhead: Path, site: SiteFrame) -> dict[str, Any]:
    """The overhead image's pyramid, one new build ``tiles/mosaic-<point>/<build>/`` (kind
    mosaic, extent relative to the location), published with a pending marker that
    :func:`register` settles (:mod:`rovermap.build`)."""
    from ..pyramid import PyramidOptions, build_pyramid
    from ..pyramid.plan import MOSAIC_WEBP_EFFORT

    build = new_build_id()
    lid = mosaic_id(point)
    dest = pyramid_dir(Path(root) / "tiles", lid, build)
    pending = {"type": "mosaic", "point": int(point), "layer_id": lid,
               "dem_path": f"navcam/{int(point)}/dem.tif",
               "product": f"navcam/{int(point)}/product.json"}
    return build_pyramid(overhead, dest, PyramidOptions(
        fmt="webp", site=site, pixel_size=IMAGE_CELL_M, origin=(-SIZE_M / 2, SIZE_M / 2),
        progress=False, build=build, pending=pending, effort=MOSAIC_WEBP_EFFORT,
        overrides={"kind": "mosaic", "extent": [-SIZE_M / 2, -SIZE_M / 2, SIZE_M / 2, SIZE_M / 2],
                   "source": f"navcam/{int(point)}/overhead.tif"}))


def build_location(
    root: str | os.PathLike[str],
    point: int,
    files: Sequence[str | os.PathLike[str]],
    *,
    site: dict[str, Any],
    position: tuple[float, float],
    site_drive: tuple[int, int] | None = None,
    options: Sequence[dict[str, Any]] | None = None,
    clouds: Sequence[tuple[npt.NDArray[Any], npt.NDArray[Any]]] | None = None,
) -> dict[str, Any]:
    """Build one location's DEM, overhead image and pyramid from its point clouds.

    Runs on a Dask worker (plain arguments only; it never touches the database): ``site`` is
    ``SiteFrame.to_dict()``, ``position`` the location's site metres, ``options`` one dict of
    :func:`~rovermap.navcam.readers.read_cloud` keyword arguments per file.  Returns the
    product.json dict (``layer_id``, ``dem``, ``info``: the pyramid.json, ...).  Raises
    :class:`InputError` naming the file when one cannot be read.  ``clouds``, when given, are
    the files' ``(points, intensity)`` already in memory (the caller has just written them:
    the demo), one per file, used instead of reading the files again; the files still
    identify the inputs (:func:`input_stamp`).
    """
    root = Path(root)
    sf = SiteFrame.from_dict(site)
    t0 = time.perf_counter()
    pts_l, int_l = [], []
    if clouds is not None and len(clouds) != len(files):
        raise InputError(f"location {point}: {len(clouds)} clouds given for {len(files)} files")
    for i, f in enumerate(files):
        kw = dict(options[i]) if options else {}
        p, inten = clouds[i] if clouds is not None else read_cloud(f, **kw)
        pts_l.append(p)
        int_l.append(inten)
    if not pts_l:
        raise InputError(f"location {point}: no point cloud given")
    pts = np.concatenate(pts_l)
    if any(a.dtype != np.uint8 for a in int_l):  # mixed: all as float in [0, 1]
        int_l = [a.astype(np.float32) / np.float32(255) if a.dtype == np.uint8 else a
                 for a in int_l]
    inten_all = np.concatenate(int_l)
    t1 = time.perf_counter()
    dem, img = dem_and_overhead(pts, inten_all, SIZE_M, DEM_CELL_M, IMAGE_CELL_M)
    t2 = time.perf_counter()
    valid = ~np.isnan(dem)
    if not valid.any():
        raise InputError(f"{Path(files[0])}: no point falls in the {SIZE_M:g} m square around "
                         f"the rover (are the points rover-relative metres?)")
    out = product_dir(root, point)
    out.mkdir(parents=True, exist_ok=True)
    sweep(out)
    (out / "product.json").unlink(missing_ok=True)  # not done until rewritten
    x0, y0 = position
    write_dem_tif(out / "dem.tif", dem, sf, x0, y0)
    write_overhead_tif(out / "overhead.tif", fill_gaps(img), sf, x0, y0)
    info = _build_tiles(root, point, out / "overhead.tif", sf)
    t3 = time.perf_counter()
    prod = {
        "point": int(point),
        "site_drive": None if site_drive is None else [int(site_drive[0]), int(site_drive[1])],
        "inputs": input_stamp(files),
        "position": [float(x0), float(y0)],
        "layer_id": mosaic_id(point),
        "dem": f"navcam/{int(point)}/dem.tif",
        "overhead": f"navcam/{int(point)}/overhead.tif",
        "points": int(pts.shape[0]),
        "valid_cells": int(valid.sum()),
        "z_range": [float(np.nanmin(dem)), float(np.nanmax(dem))],
        "seconds": {"read": round(t1 - t0, 3), "dem": round(t2 - t1, 3),
                    "write": round(t3 - t2, 3)},
        "info": info,
    }
    with atomic_file(out / "product.json") as tmp:
        tmp.write_text(json.dumps(prod, indent=1))
    return prod


def register(project: Project, prod: dict[str, Any]) -> None:
    """Record a built location in the project (``mosaics`` table), from its product.json,
    then settle its build (marker and the mosaic's older builds removed)."""
    try:
        project.add_mosaic(int(prod["point"]), prod["layer_id"], prod["dem"], prod["info"])
    except RovermapError:
        raise
    except Exception as exc:  # sqlite3 errors: name the location
        raise InputError(f"location {prod.get('point')}: cannot register its mosaic: {exc}") \
            from exc
    pause_at("registered")
    build = str(prod["info"].get("build") or LEGACY_BUILD)
    settle(Path(project.tiles_dir) / str(prod["layer_id"]), build)
