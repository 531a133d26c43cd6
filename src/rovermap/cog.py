"""Cloud-Optimized GeoTIFF output (GDAL's COG driver through rasterio).

A COG is a tiled GeoTIFF whose overviews and tile index come first in the file, so GIS clients
(QGIS, GDAL ``/vsicurl/``, TiTiler) read any window at any scale with a few range requests.
:func:`write_cog` copies a finished GeoTIFF into one, atomically (the destination appears only
when complete).
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import rasterio
import rasterio.shutil

from .build import atomic_file


def write_cog(src: Path, dest: Path, *, resampling: str = "average",
              blocksize: int = 256) -> None:
    """Copy the GeoTIFF ``src`` to ``dest`` as a Cloud-Optimized GeoTIFF.

    Deflate-compressed with the predictor that suits the data type (floating point for
    heights), ``blocksize`` tiles, overviews down to one tile made with ``resampling``
    (``average`` ignores nodata, so heights stay heights), nodata and georeference kept.

    Examples
    --------
    >>> import numpy as np, tempfile
    >>> from affine import Affine
    >>> d = Path(tempfile.mkdtemp())
    >>> with rasterio.open(d / "a.tif", "w", driver="GTiff", width=600, height=600, count=1,
    ...                    dtype="float32", nodata=-32767.0,
    ...                    transform=Affine(0.02, 0, 0, 0, -0.02, 0)) as ds:
    ...     ds.write(np.ones((1, 600, 600), np.float32))
    >>> write_cog(d / "a.tif", d / "a.cog.tif")
    >>> with rasterio.open(d / "a.cog.tif") as ds:
    ...     ds.tags(ns="IMAGE_STRUCTURE")["LAYOUT"], ds.block_shapes[0], ds.overviews(1)
    ('COG', (256, 256), [2, 4])
    """
    with atomic_file(Path(dest)) as tmp:
        rasterio.shutil.copy(
            str(src), str(tmp), driver="COG", COMPRESS="DEFLATE", PREDICTOR="YES",
            BLOCKSIZE=str(blocksize), OVERVIEWS="AUTO", RESAMPLING=resampling.upper())


@contextmanager
def scratch_tif(name: str = "scratch.tif") -> Iterator[Path]:
    """A temporary GeoTIFF path (its folder is removed afterwards), to write then convert."""
    with tempfile.TemporaryDirectory(prefix="rovermap-cog-") as d:
        yield Path(d) / name
