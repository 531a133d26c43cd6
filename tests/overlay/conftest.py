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
