"""Heights as data: DEM layers as elevation tiles a client can decode (Terrarium PNG).

Each DEM layer (``rovermap basemap add --dem``) keeps its float DEM (``info.dem.file``); its
elevation tiles use the layer's own pyramid grid (docs/api.md, pyramid.json: level z has
``resolution * 2**(Z - z)`` m/px from the top-left corner of the extent) at every level, with
heights read from that DEM: nearest pixel at the full-resolution level (the DEM's own values)
and GDAL's nodata-aware average of the pixels a tile pixel covers at coarser levels.

Encoding: Terrarium (Mapzen/AWS Terrain Tiles; MapLibre ``raster-dem`` ``"encoding":
"terrarium"``), RGBA PNG::

    height_m = (R * 256 + G + B / 256) - 32768

so heights from -32768 m to +32767.996 m in steps of 1/256 m (3.9 mm); alpha 0 where the DEM
has no data.  Heights are those of the DEM file (metres above the Mars areoid or sphere, as
the source states; the server does not convert datums).
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import rasterio
from PIL import Image
from rasterio.enums import Resampling
from rasterio.vrt import WarpedVRT
from rasterio.windows import Window, from_bounds

from .body import SiteFrame

OFFSET = 32768.0


def terrarium_encode(z: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """Heights (NaN = no data) -> (h, w, 4) RGBA Terrarium pixels (alpha 0 where NaN).

    Examples
    --------
    >>> terrarium_encode([[0.0, -1.5, np.nan]])[0].tolist()
    [[128, 0, 0, 255], [127, 254, 128, 255], [0, 0, 0, 0]]
    >>> float(terrarium_decode(terrarium_encode([[1234.56789]]))[0, 0])
    1234.56640625
    """
    a = np.atleast_2d(np.asarray(z, dtype=np.float64))
    ok = np.isfinite(a)
    v = np.clip(np.round((np.where(ok, a, 0.0) + OFFSET) * 256.0), 0, 2**24 - 1).astype(np.int64)
    out = np.zeros((*a.shape, 4), dtype=np.uint8)
    out[..., 0] = (v >> 16) & 255
    out[..., 1] = (v >> 8) & 255
    out[..., 2] = v & 255
    out[..., 3] = np.where(ok, 255, 0)
    out[~ok] = 0
    return out


def terrarium_decode(rgba: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """(h, w, 3 or 4) Terrarium pixels -> heights in metres (NaN where alpha is 0).

    Examples
    --------
    >>> terrarium_decode([[[128, 0, 0, 255], [1, 2, 3, 0]]]).tolist()
    [[0.0, nan]]
    """
    p = np.asarray(rgba, dtype=np.float64)
    h = p[..., 0] * 256.0 + p[..., 1] + p[..., 2] / 256.0 - OFFSET
    if p.shape[-1] == 4:
        h = np.where(p[..., 3] > 0, h, np.nan)
    return h.astype(np.float32)


def encode_png(z: npt.ArrayLike) -> bytes:
    """A Terrarium PNG of the heights ``z``."""
    buf = io.BytesIO()
    Image.fromarray(terrarium_encode(z), "RGBA").save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def read_heights(path: Path, frame: SiteFrame, bounds: tuple[float, float, float, float],
                 size: tuple[int, int]) -> npt.NDArray[np.float32]:
    """Heights of the DEM ``path`` on a (rows, cols) = ``size`` grid over the site-metre
    ``bounds`` (xmin, ymin, xmax, ymax), NaN outside the DEM or on nodata.

    The DEM may be in any CRS (warped into the site's when it differs).  Where a grid cell is
    larger than the DEM's pixels the cell's value is the average of the valid pixels it covers
    (GDAL ``average``); otherwise the nearest pixel.
    """
    rows, cols = size
    out = np.full((rows, cols), np.nan, dtype=np.float32)
    e0, n0 = frame.origin
    xmin, ymin, xmax, ymax = bounds
    with rasterio.open(path) as ds:
        same = ds.crs is not None and ds.crs.to_wkt() and \
            rasterio.crs.CRS.from_wkt(frame.crs_wkt) == ds.crs
        src = ds if same else WarpedVRT(ds, crs=frame.crs_wkt, resampling=Resampling.bilinear)
        try:
            win = from_bounds(xmin + e0, ymin + n0, xmax + e0, ymax + n0, transform=src.transform)
            c0 = max(0.0, win.col_off)
            r0 = max(0.0, win.row_off)
            c1 = min(float(src.width), win.col_off + win.width)
            r1 = min(float(src.height), win.row_off + win.height)
            if c1 <= c0 or r1 <= r0:
                return out
            sx, sy = cols / win.width, rows / win.height
            dc0 = round((c0 - win.col_off) * sx)
            dc1 = round((c1 - win.col_off) * sx)
            dr0 = round((r0 - win.row_off) * sy)
            dr1 = round((r1 - win.row_off) * sy)
            if dc1 <= dc0 or dr1 <= dr0:
                return out
            coarser = sx < 0.999 or sy < 0.999
            data = src.read(1, window=Window(c0, r0, c1 - c0, r1 - r0),
                            out_shape=(dr1 - dr0, dc1 - dc0), masked=True,
                            resampling=Resampling.average if coarser else Resampling.nearest)
            out[dr0:dr1, dc0:dc1] = np.ma.filled(data.astype(np.float32), np.nan)
        finally:
            if src is not ds:
                src.close()
    return out


def tile_bounds(extent: tuple[float, float, float, float], resolution: float, max_zoom: int,
                tile_size: int, z: int, x: int, y: int) -> tuple[float, float, float, float]:
    """Site-metre bounds of tile (z, x, y) of a pyramid (docs/api.md).

    Examples
    --------
    >>> tile_bounds((-256.0, -256.0, 256.0, 256.0), 1.0, 1, 256, 1, 1, 0)
    (0.0, 0.0, 256.0, 256.0)
    >>> tile_bounds((-256.0, -256.0, 256.0, 256.0), 1.0, 1, 256, 0, 0, 0)
    (-256.0, -256.0, 256.0, 256.0)
    """
    span = tile_size * resolution * 2 ** (max_zoom - z)
    x0, y1 = extent[0] + x * span, extent[3] - y * span
    return (x0, y1 - span, x0 + span, y1)


def tile_count(width: int, height: int, max_zoom: int, tile_size: int, z: int) -> tuple[int, int]:
    """(tiles across, tiles down) at level z.

    Examples
    --------
    >>> tile_count(700, 500, 2, 256, 2), tile_count(700, 500, 2, 256, 0)
    ((3, 2), (1, 1))
    """
    f = 2 ** (max_zoom - z)
    return (math.ceil(math.ceil(width / f) / tile_size),
            math.ceil(math.ceil(height / f) / tile_size))
