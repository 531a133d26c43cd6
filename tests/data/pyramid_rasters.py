"""Synthetic rasters for the pyramid / raster / basemap CLI tests (written on demand).

Test modules load this file by path (pytest runs with ``--import-mode=importlib``)::

    spec = importlib.util.spec_from_file_location("pyramid_rasters", <this file>)
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import rasterio
import rasterio.errors
from tests.conftest import REALDATA

from rovermap.body import MARS, equirectangular_crs
from rovermap.raster import north_up

REAL_DEM = (REALDATA / "orbital"
            / "msl_gale_mmgis_test_mission" / "Data" / "missionDEM.tif")

# Gale crater, in an equirectangular Mars projection with the central meridian at 0
# (like HiRISE RDRs / the MMGIS test mission DEM).
E0, N0 = 8_142_406.0, -276_455.0


def mars_eqc_wkt(lon_c: float = 0.0) -> str:
    return equirectangular_crs(MARS, lon_c).to_wkt()


def texture(h: int, w: int, bands: int, dtype: str = "uint8", seed: int = 0) -> np.ndarray:
    """A deterministic, non-constant (band, row, col) texture."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    out = []
    for b in range(bands):
        base = 0.5 + 0.25 * np.sin(xx / (7.0 + 3 * b)) * np.cos(yy / 11.0)
        base += 0.2 * rng.random((h, w))
        base = np.clip(base, 0, 1)
        if dtype == "uint8":
            out.append(np.rint(base * 255).astype(np.uint8))
        elif dtype == "uint16":
            out.append(np.rint(base * 1023).astype(np.uint16))
        else:
            out.append((base * 1000 - 4500).astype(dtype))
    return np.stack(out)


def write_geotiff(path: Path, data: np.ndarray, *, res: float = 0.25, e0: float = E0,
                  n0: float = N0, crs: str | None = "mars", nodata: float | None = None,
                  tiled: bool = True) -> Path:
    """A GeoTIFF of ``data`` (band, row, col) in a Mars eqc CRS (``crs=None``: no georef)."""
    profile = {"driver": "GTiff", "width": data.shape[2], "height": data.shape[1],
               "count": data.shape[0], "dtype": str(data.dtype)}
    if tiled:
        profile |= {"tiled": True, "blockxsize": 256, "blockysize": 256}
    if crs is not None:
        profile |= {"crs": mars_eqc_wkt() if crs == "mars" else crs,
                    "transform": north_up(e0, n0, res)}
    if nodata is not None:
        profile["nodata"] = nodata
    if data.shape[0] == 3 and data.dtype == np.uint8:
        profile["photometric"] = "RGB"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(path, "w", **profile) as dst:
            dst.write(data)
    return path


def write_jp2(path: Path, data: np.ndarray, *, res: float = 0.25) -> Path:
    """A lossless JPEG 2000 (GeoJP2/GMLJP2 georeferenced) written with JP2OpenJPEG."""
    profile = {"driver": "JP2OpenJPEG", "width": data.shape[2], "height": data.shape[1],
               "count": data.shape[0], "dtype": str(data.dtype), "crs": mars_eqc_wkt(),
               "transform": north_up(E0, N0, res), "QUALITY": 100,
               "REVERSIBLE": "YES", "RESOLUTIONS": 2}
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data)
    return path


def write_pds3(img: Path, data: np.ndarray, *, res: float = 0.25, detached: bool = True,
               lat0: float = -4.6, lon0: float = 137.4) -> Path:
    """A PDS3 image (MSB 16-bit or 8-bit, one band) in an EQUIRECTANGULAR map projection.

    ``detached``: the label goes to ``img.with_suffix('.LBL')`` and points at the ``.IMG``.
    Returns the label path (or the image when the label is attached).
    """
    band = data[0]
    lines, samples = band.shape
    bits = band.dtype.itemsize * 8
    stype = "MSB_UNSIGNED_INTEGER" if bits == 8 or band.dtype.kind == "u" else "MSB_INTEGER"
    raw = band.astype(band.dtype.newbyteorder(">")).tobytes()
    # sample/line projection offsets: the pixel (line, sample) of the projection origin
    # (lat 0 / lon_c), with x = (sample - SAMPLE_OFFSET) * scale and y = -(line - LINE_OFFSET)
    # * scale, in GDAL's convention (offsets of the centre of pixel (1, 1)).
    x_left = MARS.radius_m * np.radians(lon0)
    y_top = MARS.radius_m * np.radians(lat0)
    sample_off = -x_left / res
    line_off = y_top / res

    def label(record_bytes: int, image_ptr: str) -> str:
        return "\r\n".join([
            "PDS_VERSION_ID = PDS3",
            "RECORD_TYPE = FIXED_LENGTH",
            f"RECORD_BYTES = {record_bytes}",
            f"FILE_RECORDS = {lines + (0 if detached else 1)}",
            f"^IMAGE = {image_ptr}",
            "OBJECT = IMAGE_MAP_PROJECTION",
            '  ^DATA_SET_MAP_PROJECTION = "DSMAP.CAT"',
            '  MAP_PROJECTION_TYPE = "EQUIRECTANGULAR"',
            "  PROJECTION_LATITUDE_TYPE = PLANETOCENTRIC",
            "  A_AXIS_RADIUS = 3396.19 <KM>",
            "  B_AXIS_RADIUS = 3396.19 <KM>",
            "  C_AXIS_RADIUS = 3396.19 <KM>",
            "  COORDINATE_SYSTEM_NAME = PLANETOCENTRIC",
            '  POSITIVE_LONGITUDE_DIRECTION = "EAST"',
            "  CENTER_LATITUDE = 0.0 <DEG>",
            "  CENTER_LONGITUDE = 0.0 <DEG>",
            f"  LINE_PROJECTION_OFFSET = {line_off:.4f} <PIXEL>",
            f"  SAMPLE_PROJECTION_OFFSET = {sample_off:.4f} <PIXEL>",
            f"  MAP_SCALE = {res / 1000:.6f} <KM/PIXEL>",
            f"  MAP_RESOLUTION = {np.radians(1) * MARS.radius_m / res:.4f} <PIX/DEG>",
            "END_OBJECT = IMAGE_MAP_PROJECTION",
            "OBJECT = IMAGE",
            f"  LINES = {lines}",
            f"  LINE_SAMPLES = {samples}",
            "  BANDS = 1",
            f"  SAMPLE_TYPE = {stype}",
            f"  SAMPLE_BITS = {bits}",
            "END_OBJECT = IMAGE",
            "END",
            "",
        ])

    rb = samples * band.dtype.itemsize
    if detached:
        lbl = img.with_suffix(".LBL")
        lbl.write_text(label(rb, f'"{img.name}"'))
        img.write_bytes(raw)
        return lbl
    head = label(rb, "2").encode()
    if len(head) > rb:
        raise ValueError("label longer than one record; use a wider image")
    img.write_bytes(head.ljust(rb, b" ") + raw)
    return img


def write_dem(path: Path, h: int = 300, w: int = 400, res: float = 1.0,
              nodata: float = -32767.0) -> Path:
    """A float32 DEM: a smooth hill with a nodata corner."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    z = -4500.0 + 40.0 * np.exp(-(((xx - w / 2) / (w / 4)) ** 2 + ((yy - h / 2) / (h / 4)) ** 2))
    z = z.astype(np.float32)
    z[:20, :30] = nodata
    return write_geotiff(path, z[None], res=res, nodata=nodata)
