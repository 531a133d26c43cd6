"""Fixture factories for the overlay tests: tiny mosaic pyramids written as real PNG tiles."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

TS = 16  # tile size of the test pyramids (pixels)


def write_pyramid(d: Path, tiles: dict[tuple[int, int, int], np.ndarray], *, width: int,
                  height: int, max_zoom: int, resolution: float,
                  extent: list[float] | None = None) -> dict[str, Any]:
    """A docs/api.md pyramid in ``d`` with the given RGBA tiles (TS x TS uint8)."""
    for (z, x, y), rgba in tiles.items():
        p = d / str(z) / str(x) / f"{y}.png"
        p.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(rgba, "RGBA").save(p)
    if extent is None:
        extent = [-width * resolution / 2, -height * resolution / 2,
                  width * resolution / 2, height * resolution / 2]
    info = {"kind": "mosaic", "format": "png", "ext": "png", "tile_size": TS, "width": width,
            "height": height, "max_zoom": max_zoom, "resolution": resolution, "extent": extent,
            "path": "{z}/{x}/{y}.png", "bands": 4, "dtype": "uint8", "source": d.name}
    (d / "pyramid.json").write_text(json.dumps(info))
    return info


def rgba(mask: np.ndarray, colour: tuple[int, int, int] = (200, 100, 50)) -> np.ndarray:
    out = np.zeros((*mask.shape, 4), np.uint8)
    out[mask] = (*colour, 255)
    return out


@pytest.fixture
def one_tile_mosaic(tmp_path: Path) -> Callable[..., tuple[Path, dict[str, Any]]]:
    """``make(name, mask)``: a single-tile mosaic (TS x TS pixels of 1 m, extent [0, TS]^2
    relative to its location) whose valid data is ``mask``."""

    def make(name: str, mask: np.ndarray, colour: tuple[int, int, int] = (200, 100, 50)
             ) -> tuple[Path, dict[str, Any]]:
        d = tmp_path / "tiles" / name
        info = write_pyramid(d, {(0, 0, 0): rgba(mask, colour)}, width=TS, height=TS,
                             max_zoom=0, resolution=1.0, extent=[0.0, 0.0, TS, TS])
        return d, info

    return make


def masks_of(tiles: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]], n: int
             ) -> Any:
    """The :class:`~rovermap.overlay.cache.MosaicMasks` of one mosaic's ``(may, sure)``
    boolean ``n x n`` masks per tile, packed as ``masks.npz`` holds them (a sure mask stored
    only where it differs from the may mask)."""
    from rovermap.overlay.cache import MosaicMasks

    nb = -(-n * n // 8)
    sure: list[np.ndarray] = []
    sure_row: list[int] = []
    for a, s in tiles.values():
        sure_row.append(-1 if np.array_equal(a, s) else len(sure))
        if sure_row[-1] >= 0:
            sure.append(np.packbits(s.ravel()))
    return MosaicMasks(Path("memory"), 1, n, {k: i for i, k in enumerate(tiles)},
                       np.array([np.packbits(a.ravel()) for a, _ in tiles.values()],
                                np.uint8).reshape(-1, nb),
                       np.array(sure, np.uint8).reshape(-1, nb), sure_row, 0)


def blob_tiles(blob: np.ndarray, info: dict[str, Any], n: int, rng: np.random.Generator, *,
               keep_empty: bool, rims: bool = True
               ) -> dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]]:
    """The ``(may, sure)`` masks of the ``n``-cell tiles of a 3-level mosaic whose finest
    level is the boolean ``blob``: 5 % of the tiles have no file (and the empty ones, unless
    ``keep_empty``); with ``rims``, half have a semi-transparent rim (may but not sure)."""
    from scipy import ndimage

    from rovermap.overlay.index import level_tiles

    tiles: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}
    for z in range(3):
        lv = blob[:: 2 ** (2 - z), :: 2 ** (2 - z)]
        nx, ny = level_tiles(info, z)
        for ty in range(ny):
            for tx in range(nx):
                a = np.zeros((n, n), bool)
                part = lv[ty * n:(ty + 1) * n, tx * n:(tx + 1) * n]
                a[:part.shape[0], :part.shape[1]] = part
                if (not keep_empty and not a.any()) or rng.random() < 0.05:
                    continue  # no tile file
                s = a.copy()
                if rng.random() < 0.5 and rims:
                    s &= ndimage.binary_erosion(a, border_value=1)
                tiles[(z, tx, ty)] = (a, s)
    return tiles
