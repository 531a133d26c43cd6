"""Footprints of placed Navcam mosaics and their tiles, and the spatial index over them.

A mosaic's ``pyramid.json`` (docs/api.md) gives its extent *relative to its location*; placed at
the location's current (corrected) position ``(px, py)`` in site metres, its extent is
``[px + xmin, py + ymin, px + xmax, py + ymax]``.  Level ``mz`` of a pyramid with maximum zoom
``Z`` and finest resolution ``res`` has pixels of ``r(mz) = res * 2**(Z - mz)`` metres; tile
``(mx, my)`` of that level covers, from the top-left corner ``(X0, Y1) = (px + xmin, py + ymax)``::

    x in [X0 + mx * T * r,  X0 + (mx + 1) * T * r]
    y in [Y1 - (my + 1) * T * r,  Y1 - my * T * r]          (T = tile_size)

The map view is tiled by a :class:`MapGrid`: a quadtree of ``tile_size`` square tiles with
resolution ``res0 / 2**z`` from a fixed top-left origin.  The default grid has 1 cm pixels at
``z = 15`` (so map levels and the Navcam pyramids' power-of-two resolutions line up) and covers
about 84 x 84 km around the site origin.

The paper (section III.C) keeps the mosaics' bounding boxes in a quadtree; we use shapely 2's
``STRtree`` (a packed R-tree) over the same boxes, rebuilt whenever a mosaic moves (a few hundred
boxes: well under a millisecond).  ``benchmarks/overlay.py`` times it against a brute-force
numpy box test.
"""

from __future__ import annotations

import json
import math
from collections.abc import Hashable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np
import shapely

from ..errors import InputError

Bounds = tuple[float, float, float, float]
"""A box in site metres: (xmin, ymin, xmax, ymax)."""

ZChoice = Literal["finer", "nearest"]

_EPS = 1e-9


def intersects(a: Bounds, b: Bounds) -> bool:
    """True when two boxes share interior area (touching edges do not count).

    Examples
    --------
    >>> intersects((0, 0, 2, 2), (1, 1, 3, 3)), intersects((0, 0, 1, 1), (1, 0, 2, 1))
    (True, False)
    """
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@dataclass(frozen=True)
class MapGrid:
    """The map view's tile grid: tile ``(z, x, y)`` is ``tile_size`` pixels of
    ``res0 / 2**z`` metres, counted east (x) and south (y) from ``origin = (x0, y0)``, the
    top-left corner in site metres.

    Examples
    --------
    >>> g = MapGrid()
    >>> g.resolution(15)
    0.01
    >>> g.tile_at(15, 0.0, 0.0), g.tile_bounds(15, 16384, 16384)
    ((16384, 16384), (0.0, -2.56, 2.56, 0.0))
    """

    origin: tuple[float, float] = (-41943.04, 41943.04)
    res0: float = 327.68
    tile_size: int = 256

    def resolution(self, z: int) -> float:
        return self.res0 / 2.0**z

    def tile_span(self, z: int) -> float:
        return self.tile_size * self.resolution(z)

    def tile_bounds(self, z: int, x: int, y: int) -> Bounds:
        s = self.tile_span(z)
        x0 = self.origin[0] + x * s
        y1 = self.origin[1] - y * s
        return (x0, y1 - s, x0 + s, y1)

    def tile_at(self, z: int, px: float, py: float) -> tuple[int, int]:
        s = self.tile_span(z)
        return (math.floor((px - self.origin[0]) / s), math.floor((self.origin[1] - py) / s))

    def tile_range(self, z: int, b: Bounds) -> tuple[int, int, int, int]:
        """Inclusive ``(x0, x1, y0, y1)`` of the tiles whose area meets box ``b``."""
        s = self.tile_span(z)
        return (
            math.floor((b[0] - self.origin[0]) / s + _EPS),
            math.ceil((b[2] - self.origin[0]) / s - _EPS) - 1,
            math.floor((self.origin[1] - b[3]) / s + _EPS),
            math.ceil((self.origin[1] - b[1]) / s - _EPS) - 1,
        )

    def to_dict(self) -> dict[str, Any]:
        return {"origin": list(self.origin), "res0": self.res0, "tile_size": self.tile_size}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> MapGrid:
        x0, y0 = d["origin"]
        return cls((float(x0), float(y0)), float(d["res0"]), int(d["tile_size"]))


@dataclass(frozen=True)
class PlacedMosaic:
    """A mosaic placed at its location: ``info`` is its pyramid.json (extent relative to the
    location), ``position`` the location's current site position, ``draw_order`` its rank in the
    stack (higher is drawn later, i.e. on top)."""

    point: int
    layer_id: str
    info: Mapping[str, Any] = field(compare=False, hash=False)
    draw_order: int
    position: tuple[float, float]
    pyramid_dir: Path | None = field(default=None, compare=False, hash=False)
    _levels: dict[tuple[float, str], tuple[int, float, float, float, int, int]] = field(
        default_factory=dict, init=False, compare=False, hash=False, repr=False)

    def level(self, map_resolution: float, z_choice: ZChoice = "finer"
              ) -> tuple[int, float, float, float, int, int]:
        """``(mz, s, x0, y1, nx, ny)`` at map resolution ``m``: the level to draw
        (:func:`choose_level`) and :meth:`level_at` of it; computed once per resolution."""
        key = (map_resolution, z_choice)
        got = self._levels.get(key)
        if got is None:
            got = self._levels[key] = self.level_at(
                choose_level(self.info, map_resolution, z_choice))
        return got

    def level_at(self, mz: int) -> tuple[int, float, float, float, int, int]:
        """``(mz, s, x0, y1, nx, ny)``: level ``mz``, its tile span ``s`` in metres, the placed
        top-left corner ``(x0, y1)`` and its tile columns and rows (:func:`level_tiles`), with
        the same operations as :func:`mosaic_tile_range`."""
        info = self.info
        r = float(info["resolution"]) * 2 ** (int(info["max_zoom"]) - mz)
        return (mz, int(info["tile_size"]) * r, self.position[0] + float(info["extent"][0]),
                self.position[1] + float(info["extent"][3]), *level_tiles(info, mz))

    @property
    def max_zoom(self) -> int:
        return int(self.info["max_zoom"])

    @cached_property
    def bounds(self) -> Bounds:
        return placed_bounds(self.info, self.position)

    def level_resolution(self, mz: int) -> float:
        return float(self.info["resolution"]) * 2.0 ** (self.max_zoom - mz)

    def tile_bounds(self, mz: int, mx: int, my: int) -> Bounds:
        return mosaic_tile_bounds(self.info, self.position, mz, mx, my)

    @cached_property
    def signature(self) -> tuple[Any, ...]:
        """What a cached plan depends on for this mosaic."""
        return (self.point, self.layer_id, self.draw_order,
                round(self.position[0], 6), round(self.position[1], 6),
                hash(json.dumps(self.info, sort_keys=True, default=str)))


def round9(a: np.ndarray) -> np.ndarray:
    """``round(x, 9)`` of every element, as Python's correctly rounded ``round`` gives it (the
    tile edges of :func:`mosaic_tile_bounds`), vectorised: ``N / 1e9`` with ``N`` the integer
    nearest ``x * 10**9`` (ties to even), which Python's ``round`` also converts back
    correctly rounded.  ``p = fl(x * 1e9)`` is within half an ulp of ``x * 10**9``, so
    ``rint(p)`` is ``N`` unless ``p`` lies within an ulp of a half-integer (or beyond
    ``2**52``): those few elements take Python's ``round``.

    Examples
    --------
    >>> x = np.array([0.1 + 0.2, -4.76, 2.5e-9, 1.0000000005, 12345.678901234])
    >>> round9(x).tolist() == [round(v, 9) for v in x.tolist()]
    True
    """
    x = np.asarray(a, dtype=np.float64)
    p = x * 1e9
    out = np.rint(p) / 1e9
    near = ~(np.abs(p - np.floor(p) - 0.5) > np.spacing(np.abs(p))) | ~(np.abs(p) < 2.0**52)
    if near.any():
        flat, ok = out.reshape(-1), near.reshape(-1)
        flat[ok] = [round(v, 9) for v in x.reshape(-1)[ok].tolist()]
    return out


def check_info(info: Mapping[str, Any], where: str = "pyramid.json") -> None:
    """Raise :class:`InputError` naming ``where`` unless ``info`` has the fields we use."""
    for k in ("tile_size", "width", "height", "max_zoom", "resolution", "extent", "path"):
        if k not in info:
            raise InputError(f"{where}: missing {k!r} (see docs/api.md)")
    if len(info["extent"]) != 4 or float(info["resolution"]) <= 0:
        raise InputError(f"{where}: bad extent or resolution")


def placed_bounds(info: Mapping[str, Any], position: tuple[float, float]) -> Bounds:
    """The mosaic's extent moved to ``position``: ``extent + (px, py, px, py)``.

    Examples
    --------
    >>> placed_bounds({"extent": [-15, -15, 15, 15]}, (100.0, 5.0))
    (85.0, -10.0, 115.0, 20.0)
    """
    e = info["extent"]
    px, py = position
    return (px + float(e[0]), py + float(e[1]), px + float(e[2]), py + float(e[3]))


def mosaic_tile_bounds(info: Mapping[str, Any], position: tuple[float, float],
                       mz: int, mx: int, my: int) -> Bounds:
    """Footprint of mosaic tile ``(mz, mx, my)`` in site metres (module docstring).

    Examples
    --------
    >>> info = {"extent": [-15, -15, 15, 15], "resolution": 0.04, "max_zoom": 2, "tile_size": 256}
    >>> mosaic_tile_bounds(info, (0.0, 0.0), 2, 1, 0)
    (-4.76, 4.76, 5.48, 15.0)
    """
    ts = int(info["tile_size"])
    r = float(info["resolution"]) * 2 ** (int(info["max_zoom"]) - mz)
    x0 = position[0] + float(info["extent"][0])
    y1 = position[1] + float(info["extent"][3])
    s = ts * r
    return (round(x0 + mx * s, 9), round(y1 - (my + 1) * s, 9),
            round(x0 + (mx + 1) * s, 9), round(y1 - my * s, 9))


def level_tiles(info: Mapping[str, Any], mz: int) -> tuple[int, int]:
    """Number of tile columns and rows of level ``mz``: ``ceil(ceil(W / 2**(Z-mz)) / T)``.

    Examples
    --------
    >>> level_tiles({"width": 750, "height": 700, "max_zoom": 2, "tile_size": 256}, 1)
    (2, 2)
    """
    k = 2 ** (int(info["max_zoom"]) - mz)
    ts = int(info["tile_size"])
    w = math.ceil(int(info["width"]) / k)
    h = math.ceil(int(info["height"]) / k)
    return (math.ceil(w / ts), math.ceil(h / ts))


def mosaic_tile_range(info: Mapping[str, Any], position: tuple[float, float], mz: int,
                      b: Bounds) -> tuple[int, int, int, int]:
    """Inclusive ``(mx0, mx1, my0, my1)`` of level-``mz`` tiles meeting box ``b`` (may be
    empty, ``mx1 < mx0``), clipped to the tiles the pyramid has.

    Examples
    --------
    >>> info = {"extent": [-15, -15, 15, 15], "resolution": 0.04, "max_zoom": 2,
    ...         "tile_size": 256, "width": 750, "height": 750}
    >>> mosaic_tile_range(info, (0.0, 0.0), 2, (-1.0, -1.0, 1.0, 1.0))
    (1, 1, 1, 1)
    >>> mosaic_tile_range(info, (0.0, 0.0), 0, (-100, -100, 100, 100))
    (0, 0, 0, 0)
    """
    ts = int(info["tile_size"])
    r = float(info["resolution"]) * 2 ** (int(info["max_zoom"]) - mz)
    s = ts * r
    x0 = position[0] + float(info["extent"][0])
    y1 = position[1] + float(info["extent"][3])
    nx, ny = level_tiles(info, mz)
    return (
        max(0, math.floor((b[0] - x0) / s + _EPS)),
        min(nx - 1, math.ceil((b[2] - x0) / s - _EPS) - 1),
        max(0, math.floor((y1 - b[3]) / s + _EPS)),
        min(ny - 1, math.ceil((y1 - b[1]) / s - _EPS) - 1),
    )


def choose_level(info: Mapping[str, Any], map_resolution: float,
                 z_choice: ZChoice = "finer") -> int:
    """The mosaic level to draw at map resolution ``m`` metres/pixel.

    ``finer``: the coarsest level at least as detailed as the map,
    ``mz = Z - floor(log2(m / res))`` clipped to ``[0, Z]``; ``nearest``: the level whose
    resolution is nearest in log scale, ``Z - round(log2(m / res))``.

    Examples
    --------
    >>> info = {"resolution": 0.01, "max_zoom": 4}
    >>> [choose_level(info, m) for m in (0.005, 0.01, 0.015, 0.02, 0.04, 1.0)]
    [4, 4, 4, 3, 2, 0]
    >>> choose_level(info, 0.015, "nearest")
    3
    """
    z = int(info["max_zoom"])
    q = math.log2(map_resolution / float(info["resolution"]))
    step = math.floor(q + 1e-9) if z_choice == "finer" else math.floor(q + 0.5)
    return int(min(z, max(0, z - step)))


class MosaicIndex:
    """A spatial index of placed mosaics' footprints (shapely ``STRtree`` of their boxes).

    ``query(b)`` returns the mosaics whose placed extent shares area with ``b``, in draw order
    (bottom first, ties broken by point).  Below :attr:`TREE_FROM` mosaics it tests all boxes
    with numpy instead (``benchmarks/overlay.py``: 320 mosaics in 200 x 200 m, ~15-25 us
    against ~60-100 us through the tree; 20,000 over 5 x 5 km, ~25 us through the tree against
    ~250-600 us).

    Examples
    --------
    >>> info = {"extent": [-15, -15, 15, 15]}
    >>> idx = MosaicIndex([PlacedMosaic(1, "m1", info, 0, (0.0, 0.0)),
    ...                    PlacedMosaic(2, "m2", info, 1, (40.0, 0.0))])
    >>> [m.point for m in idx.query((10.0, -1.0, 30.0, 1.0))]
    [1, 2]
    >>> [m.point for m in idx.query((16.0, -1.0, 20.0, 1.0))]
    []
    """

    TREE_FROM = 2000
    """Mosaic count from which :meth:`query` uses the STRtree (measured crossover: below it
    one vectorised numpy box test over all mosaics is faster)."""

    def __init__(self, mosaics: Iterable[PlacedMosaic]) -> None:
        self.mosaics: list[PlacedMosaic] = sorted(mosaics, key=lambda m: (m.draw_order, m.point))
        self.by_point: dict[int, PlacedMosaic] = {m.point: m for m in self.mosaics}
        b = np.array([m.bounds for m in self.mosaics], dtype=np.float64).reshape(-1, 4)
        self.boxes = b
        """The placed extents of :attr:`mosaics`, ``(n, 4)`` (:attr:`PlacedMosaic.bounds`)."""
        self._tree = shapely.STRtree(shapely.box(b[:, 0], b[:, 1], b[:, 2], b[:, 3]))
        self.derived: dict[Hashable, Any] = {}
        """Data derived from this index once and kept with it (:mod:`.kernel`'s tables)."""

    def __len__(self) -> int:
        return len(self.mosaics)

    def query(self, b: Bounds) -> list[PlacedMosaic]:
        m = self.mosaics
        return [m[i] for i in self.query_ids(b).tolist()]

    def query_ids(self, b: Bounds) -> np.ndarray:
        """:meth:`query` as the (ascending) positions in :attr:`mosaics` of the hits."""
        if len(self.mosaics) < self.TREE_FROM:
            return self._ids_brute(b)
        return self._ids_tree(b)

    def query_tree(self, b: Bounds) -> list[PlacedMosaic]:
        """:meth:`query` through the STRtree."""
        m = self.mosaics
        return [m[i] for i in self._ids_tree(b).tolist()]

    def query_brute(self, b: Bounds) -> list[PlacedMosaic]:
        """:meth:`query` by testing every box at once."""
        m = self.mosaics
        return [m[i] for i in self._ids_brute(b).tolist()]

    def _ids_tree(self, b: Bounds) -> np.ndarray:
        hits = np.sort(self._tree.query(shapely.box(*b)))
        if len(hits) == 0:
            return np.zeros(0, dtype=np.intp)
        # STRtree answers "intersects", which includes touching edges: keep shared area only.
        x = self.boxes[hits]
        ok = (x[:, 0] < b[2]) & (b[0] < x[:, 2]) & (x[:, 1] < b[3]) & (b[1] < x[:, 3])
        out: np.ndarray = hits[ok].astype(np.intp, copy=False)
        return out

    def _ids_brute(self, b: Bounds) -> np.ndarray:
        x = self.boxes
        ok = (x[:, 0] < b[2]) & (b[0] < x[:, 2]) & (x[:, 1] < b[3]) & (b[1] < x[:, 3])
        return np.flatnonzero(ok)


def candidate_tiles(index: MosaicIndex, b: Bounds, map_resolution: float,
                    z_choice: ZChoice = "finer") -> Iterator[tuple[PlacedMosaic, int, int, int]]:
    """Mosaic tiles ``(mosaic, mz, mx, my)`` whose footprint shares area with map box ``b``,
    bottom-most mosaic first."""
    for m in index.query(b):
        mz = choose_level(m.info, map_resolution, z_choice)
        mx0, mx1, my0, my1 = mosaic_tile_range(m.info, m.position, mz, b)
        for my in range(my0, my1 + 1):
            for mx in range(mx0, mx1 + 1):
                yield m, mz, mx, my
