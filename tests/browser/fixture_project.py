"""A tiny project folder for the browser tests, built with the library (no `rovermap demo`).

Used only while ``rovermap demo`` is not available: a 1024 x 1024 px basemap at 0.25 m/px
(extent [-128, -128, 128, 128] site metres) tiled with Pillow following docs/api.md's
pyramid.json contract, a 200-point traverse with a diamond (>= 3 stereo pairs) every 20 points,
three places and one observation record.  Everything is synthetic and deterministic.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

from rovermap.body import SiteFrame
from rovermap.models import Place, Traverse
from rovermap.project import Project

SIZE = 1024
RES = 0.25
TILE = 256
EXTENT = [-SIZE * RES / 2, -SIZE * RES / 2, SIZE * RES / 2, SIZE * RES / 2]


def basemap_array() -> np.ndarray:
    """RGB uint8 (row, col): gradients plus a 32-px grid, so pixel values tell places apart."""
    r, c = np.mgrid[0:SIZE, 0:SIZE]
    img = np.zeros((SIZE, SIZE, 3), dtype=np.uint8)
    img[..., 0] = (c * 255 // (SIZE - 1)).astype(np.uint8)
    img[..., 1] = (r * 255 // (SIZE - 1)).astype(np.uint8)
    img[..., 2] = 90
    grid = (r % 32 == 0) | (c % 32 == 0)
    img[grid] = (230, 230, 230)
    return img


def write_pyramid(dest: Path, img: np.ndarray) -> dict:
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
        "kind": "image", "format": "png", "ext": "png", "tile_size": TILE,
        "width": w, "height": h, "max_zoom": max_zoom, "resolution": RES,
        "extent": EXTENT, "path": "{z}/{x}/{y}.png", "bands": 3, "dtype": "uint8",
        "source": "synthetic-basemap.png",
    }
    (dest / "pyramid.json").write_text(json.dumps(info))
    return info


def traverse() -> Traverse:
    """A meandering 200-point path from (-100, -80) to about (100, 90)."""
    n = 200
    t = np.linspace(0.0, 1.0, n)
    x = -100 + 200 * t
    y = -80 + 170 * t + 12 * np.sin(t * 6 * math.pi)
    pairs = np.where(np.arange(n) % 20 == 10, 4, 0)
    pairs[-1] = 3
    return Traverse.from_xy(np.column_stack([x, y]), sol=np.arange(n) // 10 + 100,
                            site=np.arange(n) // 50 + 1, drive=np.arange(n) % 50 * 10,
                            pairs=pairs)


def build(root: Path) -> Path:
    """Create the fixture project in ``root`` (empty or absent) and return it."""
    p = Project(root)
    p.set_site(SiteFrame.from_reference(lat=-1.9462, lon=354.4734), name="Fixture site")
    info = write_pyramid(p.tiles_dir / "basemap", basemap_array())
    p.add_layer("basemap", "Synthetic basemap", "image", info)
    # a second image layer, for the layer list tests: a half-transparent red square
    img2 = np.zeros((SIZE, SIZE, 3), dtype=np.uint8)
    img2[..., 0] = 200
    info2 = write_pyramid(p.tiles_dir / "overlay", img2)
    p.add_layer("overlay", "Red overlay", "image", info2, opacity=0.3, visible=False)
    trav = traverse()
    p.set_traverse(trav)
    p.add_places([
        Place("Alpha crater", -60.0, 40.0, "feature"),
        Place("Bravo rock", 20.0, -30.0, "target"),
        Place("Charlie ridge", 70.0, 70.0, "feature"),
    ])
    p.add_location_meta([(int(trav.site[10]), int(trav.drive[10]), "observation",
                          {"instrument": "Pancam", "sequence": "P2530"})])
    p.close()
    return root
