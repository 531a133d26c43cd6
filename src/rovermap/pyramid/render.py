"""DEM layers: the float copy in the site CRS and its 8-bit rendering (hillshade or colour).

A DEM is streamed in row strips into a float32 GeoTIFF (nodata :data:`DEM_NODATA`), then
rendered strip by strip (with a one-row halo for the hillshade's 3x3 gradient) to a grey+alpha
or RGBA TIFF that the tiler cuts like any image.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import rasterio
import rasterio.windows
from tqdm import tqdm

from ..errors import InputError
from ..raster import colour_ramp, hillshade, quiet_gdal
from .plan import _Plan, _read_error, _strips

__all__ = ["DEM_NODATA"]

DEM_NODATA = -32767.0


def _copy_dem(plan: _Plan, src: Path, out: Path, progress: bool) -> tuple[float, float]:
    """Copy band 1 of a DEM as float32 GeoTIFF in the site CRS; return its (min, max)."""
    ds = plan.ds
    band = plan.colour[0]
    profile = {
        "driver": "GTiff", "width": plan.width, "height": plan.height, "count": 1,
        "dtype": "float32", "nodata": DEM_NODATA, "crs": plan.site.crs_wkt,
        "transform": plan.transform, "tiled": True, "blockxsize": 256, "blockysize": 256,
        "compress": "deflate", "predictor": 3, "zlevel": 1, "BIGTIFF": "IF_SAFER",
    }
    zmin, zmax = math.inf, -math.inf
    bar = tqdm(total=plan.height, unit="row", desc=f"copying DEM {src.name}",
               disable=not progress, leave=False)
    try:
        with quiet_gdal(), rasterio.open(out, "w", **profile) as dst:
            for r0, nr in _strips(plan.width, plan.height, 8):
                win = rasterio.windows.Window(0, r0, plan.width, nr)
                try:
                    a = ds.read(band, window=win).astype(np.float32)
                    m = ds.dataset_mask(window=win)
                except rasterio.errors.RasterioError as exc:
                    raise _read_error(src, exc) from exc
                valid = (m > 0) & np.isfinite(a)
                if ds.nodata is not None:
                    valid &= a != np.float32(ds.nodata)
                if valid.any():
                    zmin = min(zmin, float(a[valid].min()))
                    zmax = max(zmax, float(a[valid].max()))
                dst.write(np.where(valid, a, np.float32(DEM_NODATA)), 1, window=win)
                bar.update(nr)
    finally:
        bar.close()
    if not math.isfinite(zmin):
        raise InputError(f"{src}: the DEM has no valid heights (all nodata)")
    return zmin, zmax


def _fill_ring(z: np.ndarray) -> np.ndarray:
    """Give NaN cells next to valid ones the mean of their valid 3x3 neighbours."""
    nan = np.isnan(z)
    if not nan.any():
        return z
    from scipy import ndimage  # lazy: scipy takes a second to import

    v = np.where(nan, 0.0, z)
    s = ndimage.uniform_filter(v, 3, mode="nearest")
    c = ndimage.uniform_filter((~nan).astype(np.float64), 3, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        ring = np.where(c > 0, s / np.where(c > 0, c, 1.0), np.nan)
    return np.where(nan, ring, z)


def _render_dem(dem: Path, out: Path, style: str, zmin: float, zmax: float, res: float,
                progress: bool) -> None:
    """Render the float DEM copy to an 8-bit TIFF: grey+alpha (hillshade) or RGBA (colour)."""
    nb = 2 if style == "hillshade" else 4
    with quiet_gdal(), rasterio.open(dem) as ds:
        profile = {
            "driver": "GTiff", "width": ds.width, "height": ds.height, "count": nb,
            "dtype": "uint8", "tiled": True, "blockxsize": 256, "blockysize": 256,
            "interleave": "pixel", "BIGTIFF": "IF_SAFER",
            "photometric": "RGB" if nb == 4 else "MINISBLACK", "alpha": "UNASSOCIATED",
        }
        bar = tqdm(total=ds.height, unit="row", desc=f"rendering {style}", disable=not progress,
                   leave=False)
        try:
            with rasterio.open(out, "w", **profile) as dst:
                for r0, nr in _strips(ds.width, ds.height, 8 * 8):
                    a0, a1 = max(0, r0 - 1), min(ds.height, r0 + nr + 1)
                    z = ds.read(1, window=rasterio.windows.Window(0, a0, ds.width, a1 - a0))
                    z = z.astype(np.float64)
                    z[z == DEM_NODATA] = np.nan
                    valid = ~np.isnan(z)
                    if style == "hillshade":
                        hs = hillshade(_fill_ring(z), res)
                        rgb = np.rint(255.0 * np.nan_to_num(hs, nan=0.0)).astype(np.uint8)[None]
                    else:
                        rgb = np.moveaxis(colour_ramp(z, zmin, zmax), -1, 0)
                    alpha = np.where(valid, 255, 0).astype(np.uint8)
                    s = slice(r0 - a0, r0 - a0 + nr)
                    win = rasterio.windows.Window(0, r0, ds.width, nr)
                    dst.write(rgb[:, s], list(range(1, nb)), window=win)
                    dst.write(alpha[s], nb, window=win)
                    bar.update(nr)
        finally:
            bar.close()
