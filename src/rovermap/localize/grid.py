"""Re-gridding a location's DEM for its corrected heading (issue 13, follow-up).

A location's Navcam DEM is a square north-up grid centred on the location (paper section III.A;
:mod:`rovermap.navcam.query` for the cell convention).  When its correction carries a heading,
the page and the query tool draw the DEM rotated about the location by ``phi`` degrees clockwise
(:func:`rovermap.localize.run.mosaic_rotations`).  :func:`rotate_dem` produces that rotated
DEM as a new north-up grid of the same size and cell, so exported files need no rotated
geotransform (which most GIS and COG tooling handles poorly).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import ndimage

Float = npt.NDArray[np.float64]


def rotate_dem(z: npt.ArrayLike, phi_deg: float) -> npt.NDArray[np.float32]:
    """The DEM ``z`` (north-up, centred on the location, NaN = no data) turned ``phi_deg``
    clockwise about its centre, re-gridded on the same north-up cells.

    The output cell at map offset ``q`` from the location (its centre) reads the input at
    ``R(-phi) q`` (:func:`rovermap.navcam.query.unrotate`), bilinearly; no-data cells are left
    out of the interpolation by normalised convolution (``interp(z w) / interp(w)``, ``w`` the
    validity), and an output cell is no data where ``interp(w) < 0.5`` or outside the input.

    Examples
    --------
    >>> z = np.array([[2.0, 2.0], [1.0, 1.0]])  # higher to the north
    >>> rotate_dem(z, 90.0).tolist()          # turned clockwise: higher to the east
    [[1.0, 2.0], [1.0, 2.0]]
    >>> bool(np.isnan(rotate_dem(np.ones((8, 8)), 45.0)[0, 0]))  # a corner comes from outside
    True
    """
    a = np.asarray(z, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"a DEM is 2-D, not {a.shape}")
    rows, cols = a.shape
    phi = np.radians(float(phi_deg))
    c, s = np.cos(phi), np.sin(phi)
    # offsets of the output cell centres in cells (x east, y north), from the grid centre
    qx = np.arange(cols) + 0.5 - cols / 2
    qy = rows / 2 - (np.arange(rows) + 0.5)
    gx, gy = np.meshgrid(qx, qy)
    sx = gx * c - gy * s  # R(-phi) q
    sy = gx * s + gy * c
    col_f = sx + cols / 2 - 0.5
    row_f = rows / 2 - sy - 0.5
    valid = np.isfinite(a)
    w = ndimage.map_coordinates(valid.astype(np.float64), [row_f, col_f], order=1,
                                mode="grid-constant", cval=0.0)
    zw = ndimage.map_coordinates(np.where(valid, a, 0.0), [row_f, col_f], order=1,
                                 mode="grid-constant", cval=0.0)
    out = np.full(a.shape, np.nan, dtype=np.float32)
    ok = w >= 0.5
    out[ok] = (zw[ok] / w[ok]).astype(np.float32)
    return out
