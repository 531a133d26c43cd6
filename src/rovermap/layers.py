"""The layer model: one frozen :class:`Layer` per registered pyramid, and its tile URL.

Every tile pyramid (basemap, DEM, Navcam mosaic) is published as one *build*: a folder
``DATA/tiles/<layer>/<build>/`` holding ``pyramid.json`` and ``{z}/{x}/{y}.<ext>``.  The build
id is recorded in the layer's ``info`` (key ``"build"``) and is part of every tile URL::

    /tiles/<layer>/<build>/{z}/{x}/{y}.<ext>          (:func:`tile_url`)

so a tile's bytes never change under its URL (``Cache-Control: immutable`` holds in the
server's LRU, nginx and browsers) and a rebuilt layer, with a new build id, is new everywhere
at once.  Pyramids made before builds existed (``pyramid.json`` straight in
``DATA/tiles/<layer>/``) have the build :data:`LEGACY_BUILD` (``"0"``), whose URLs name that
folder.  Build ids are never all digits, so they cannot be mistaken for a zoom level folder.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError
from .types import LayerKind

__all__ = [
    "LEGACY_BUILD",
    "Layer",
    "PyramidInfo",
    "is_build_id",
    "new_build_id",
    "pyramid_dir",
    "tile_url",
]

LEGACY_BUILD = "0"
"""The build of a pyramid stored straight in ``DATA/tiles/<layer>/`` (before build ids)."""

_KINDS: dict[str, LayerKind] = {"image": "image", "dem": "dem", "mosaic": "mosaic"}
_BUILD = re.compile(r"^b[0-9a-z]{6,40}$")


def new_build_id() -> str:
    """A fresh build id: ``b`` + seconds since the epoch (base 36) + 6 random hex digits.

    Examples
    --------
    >>> b = new_build_id()
    >>> is_build_id(b), b != new_build_id()
    (True, True)
    """
    t, digits = int(time.time()), ""
    while t:
        t, r = divmod(t, 36)
        digits = "0123456789abcdefghijklmnopqrstuvwxyz"[r] + digits
    return f"b{digits}{os.urandom(3).hex()}"


def is_build_id(name: str) -> bool:
    """True for a build id made by :func:`new_build_id` (or :data:`LEGACY_BUILD`).

    Examples
    --------
    >>> is_build_id("bs1x2k0ab12cd"), is_build_id("0"), is_build_id("3"), is_build_id("../x")
    (True, True, False, False)
    """
    return name == LEGACY_BUILD or _BUILD.match(name) is not None


def tile_url(layer_id: str, build: str, ext: str) -> str:
    """The tile URL template of one build of a layer (placeholders kept literally).

    Examples
    --------
    >>> tile_url("mosaic-135", "bs1x2k0ab12cd", "webp")
    '/tiles/mosaic-135/bs1x2k0ab12cd/{z}/{x}/{y}.webp'
    """
    return f"/tiles/{layer_id}/{build}/{{z}}/{{x}}/{{y}}.{ext}"


def pyramid_dir(tiles_dir: Path, layer_id: str, build: str) -> Path:
    """The folder holding one build's ``pyramid.json`` and tiles.

    Examples
    --------
    >>> pyramid_dir(Path("/d/tiles"), "base", "bs1x2k0ab12cd").as_posix()
    '/d/tiles/base/bs1x2k0ab12cd'
    >>> pyramid_dir(Path("/d/tiles"), "base", LEGACY_BUILD).as_posix()
    '/d/tiles/base'
    """
    folder = Path(tiles_dir) / layer_id
    return folder if build == LEGACY_BUILD else folder / build


@dataclass(frozen=True)
class PyramidInfo:
    """What a client needs of ``pyramid.json`` to address tiles (docs/api.md)."""

    tile_size: int
    max_zoom: int
    ext: str
    format: str
    width: int
    height: int
    resolution: float
    extent: tuple[float, float, float, float]

    @classmethod
    def from_json(cls, info: Mapping[str, Any]) -> PyramidInfo | None:
        """The pyramid fields of a layer's ``info``, or None when it has none (not built)."""
        try:
            e = info["extent"]
            return cls(int(info["tile_size"]), int(info["max_zoom"]), str(info["ext"]),
                       str(info.get("format", info["ext"])), int(info["width"]),
                       int(info["height"]), float(info["resolution"]),
                       (float(e[0]), float(e[1]), float(e[2]), float(e[3])))
        except (KeyError, TypeError, ValueError, IndexError):
            return None


@dataclass(frozen=True)
class Layer:
    """A registered layer (a ``layers`` row) with its current build.

    Examples
    --------
    >>> lay = Layer.from_row({"id": "base", "name": "Base", "kind": "image", "position": 0,
    ...                       "info": {"build": "bs1x2k0ab12cd", "ext": "png"}})
    >>> lay.build, lay.tile_url, lay.pyramid is None
    ('bs1x2k0ab12cd', '/tiles/base/bs1x2k0ab12cd/{z}/{x}/{y}.png', True)
    """

    id: str
    name: str
    kind: LayerKind
    build: str
    position: int = 0
    visible: bool = True
    opacity: float = 1.0
    source: str | None = None
    info: Mapping[str, Any] | None = None
    pyramid: PyramidInfo | None = None

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> Layer:
        """From a ``Project.layers()`` dict (``info`` decoded) or a mosaic's ``{id, info}``."""
        info = row.get("info") or {}
        build = str(info.get("build") or LEGACY_BUILD)
        if not is_build_id(build):
            raise InputError(f"layer {row.get('id')!r}: bad build id {build!r} in its info")
        got = str(row.get("kind") or info.get("kind") or "image")
        kind = _KINDS.get(got)
        if kind is None:
            raise InputError(f"layer {row.get('id')!r}: unknown kind {got!r}")
        return cls(id=str(row["id"]), name=str(row.get("name") or row["id"]), kind=kind,
                   build=build, position=int(row.get("position") or 0),
                   visible=bool(row.get("visible", True)),
                   opacity=float(row.get("opacity", 1.0)), source=row.get("source"),
                   info=info, pyramid=PyramidInfo.from_json(info))

    @property
    def ext(self) -> str:
        """Tile file extension."""
        return str((self.info or {}).get("ext") or "webp")

    @property
    def tile_url(self) -> str:
        """``/tiles/<id>/<build>/{z}/{x}/{y}.<ext>``."""
        return tile_url(self.id, self.build, self.ext)

    def folder(self, tiles_dir: Path) -> Path:
        """This build's pyramid folder under ``tiles_dir``."""
        return pyramid_dir(tiles_dir, self.id, self.build)
