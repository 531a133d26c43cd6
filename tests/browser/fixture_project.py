"""Synthetic Navcam mosaics for the browser tests' project.

``rovermap demo --no-navcam`` builds the site in seconds; its Navcam mosaics take minutes, so
the tests give three of its Navcam locations a small synthetic mosaic instead: a 30 m disc
(0.05 m/px, RGBA, transparent outside and under the rover) tiled with Pillow following
docs/api.md's pyramid.json contract (extent relative to the location).  Deterministic.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

from rovermap.project import Project

TILE = 256
MOSAIC_RES = 0.05
MOSAIC_SIDE_M = 30.0


def write_pyramid(dest: Path, img: np.ndarray, *, res: float, extent: list[float],
                  kind: str = "mosaic") -> dict:
    """Tile ``img`` into ``dest/{z}/{x}/{y}.png`` and write ``pyramid.json`` last."""
    h, w = img.shape[:2]
    max_zoom = max(0, math.ceil(math.log2(max(w, h) / TILE)))
    pil = Image.fromarray(img)
    for z in range(max_zoom + 1):
        f = 2 ** (max_zoom - z)
        lw, lh = math.ceil(w / f), math.ceil(h / f)
        level = pil.resize((lw, lh), Image.Resampling.BOX) if f > 1 else pil
        for tx in range(math.ceil(lw / TILE)):
            for ty in range(math.ceil(lh / TILE)):
                tile = Image.new("RGBA", (TILE, TILE), (0, 0, 0, 0))
                tile.paste(level.crop((tx * TILE, ty * TILE, min(lw, (tx + 1) * TILE),
                                       min(lh, (ty + 1) * TILE))), (0, 0))
                p = dest / str(z) / str(tx) / f"{ty}.png"
                p.parent.mkdir(parents=True, exist_ok=True)
                tile.save(p)
    info = {
        "kind": kind, "format": "png", "ext": "png", "tile_size": TILE,
        "width": w, "height": h, "max_zoom": max_zoom, "resolution": res,
        "extent": extent, "path": "{z}/{x}/{y}.png", "bands": img.shape[2],
        "dtype": "uint8",
        "source": "synthetic-mosaic.png",
    }
    (dest / "pyramid.json").write_text(json.dumps(info))
    return info


def mosaic_array() -> np.ndarray:
    """A 30 m disc of Navcam-like texture (RGBA; transparent outside, a hole in the middle)."""
    n = int(MOSAIC_SIDE_M / MOSAIC_RES)
    r, c = np.mgrid[0:n, 0:n]
    d = np.hypot(r - n / 2, c - n / 2) * MOSAIC_RES
    img = np.zeros((n, n, 4), dtype=np.uint8)
    v = (128 + 60 * np.sin(r / 7.0) * np.cos(c / 5.0)).astype(np.uint8)
    img[..., 0] = img[..., 1] = img[..., 2] = v
    img[..., 3] = np.where((d < 14.0) & (d > 0.6), 255, 0).astype(np.uint8)
    return img


def add_mosaics(root: Path, count: int = 3) -> list[int]:
    """Give ``count`` Navcam locations of the project in ``root`` a synthetic mosaic pyramid
    (extent relative to the location, docs/api.md); returns their traverse indices."""
    p = Project(root, create=False)
    trav = p.traverse()
    assert trav is not None
    points = [int(i) for i in np.flatnonzero(trav.pairs >= 3)[:count]]
    half = MOSAIC_SIDE_M / 2
    img = mosaic_array()
    for i in points:
        layer = f"mosaic-test-{i}"
        info = write_pyramid(p.tiles_dir / layer, img, res=MOSAIC_RES,
                             extent=[-half, -half, half, half], kind="mosaic")
        p.add_mosaic(i, layer, f"navcam/{i}/dem.tif", info)
    p.close()
    return points
