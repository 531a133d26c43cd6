"""Named types used across modules."""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

TileFormat = Literal["webp", "jpeg", "png"]
LayerKind = Literal["image", "dem", "mosaic"]
DemStyle = Literal["hillshade", "colour"]
FrameConvention = Literal["enu", "mer"]
"""enu: +x east, +y north, +z up; mer: MER site frame, +X north, +Y east, +Z down."""
ExportFormat = Literal["kml", "geojson", "gpkg", "csv"]

FloatArray = npt.NDArray[np.float64]
"""An array of float64 values."""

XY = tuple[float, float]
"""A position in site-frame metres: (x east, y north)."""
