"""The tile path validator: nothing outside DATA/tiles can ever be named."""

from __future__ import annotations

import os
import re

from hypothesis import given
from hypothesis import strategies as st

from rovermap.layers import new_build_id, tile_url
from rovermap.server.tiles import TileStore

store = TileStore(os.path.abspath("/srv/data/tiles"))
segment = st.one_of(st.sampled_from(["..", ".", "", "%2e", "a", "0", "12", "x.webp", "/",
                                     "b1a2b3c4d5e6", "7.png"]),
                    st.text(max_size=8))
layer_id = st.from_regex(r"\A[A-Za-z0-9_-]{1,20}\Z")
build = st.one_of(st.just("0"), st.from_regex(r"\Ab[0-9a-z]{6,12}\Z"))
ext = st.sampled_from(["webp", "jpg", "jpeg", "png"])


def well_formed(parts: list[str]) -> bool:
    """The independent statement of what a tile path is (docs/api.md)."""
    if len(parts) != 5:
        return False
    lay, b, z, x, last = parts
    return bool(re.fullmatch(r"[A-Za-z0-9_-]{1,128}", lay)
                and re.fullmatch(r"0|b[0-9a-z]{6,40}", b)
                and re.fullmatch(r"[0-9]{1,3}", z) and re.fullmatch(r"[0-9]{1,9}", x)
                and re.fullmatch(r"[0-9]{1,9}\.(webp|jpg|jpeg|png)", last))


def inside(file: str) -> bool:
    return os.path.normpath(file) == file and file.startswith(str(store.root) + os.sep) \
        and ".." not in file.split("/")


@given(st.lists(segment, min_size=1, max_size=8))
def test_any_path_resolves_exactly_when_well_formed(parts: list[str]) -> None:
    resolved = store.resolve("/tiles/" + "/".join(parts))
    assert (resolved is not None) == well_formed("/".join(parts).split("/"))
    assert resolved is None or inside(resolved[1])


@given(layer_id, build, st.integers(0, 30), st.integers(0, 10**6), st.integers(0, 10**6), ext)
def test_every_tile_url_resolves_inside_its_build(lay: str, b: str, z: int, x: int, y: int,
                                                  e: str) -> None:
    url = tile_url(lay, b, e).format(z=z, x=x, y=y)
    resolved = store.resolve(url)
    assert resolved is not None
    key, file = resolved
    folder = f"{store.root}/{lay}" if b == "0" else f"{store.root}/{lay}/{b}"
    assert key == url and file == f"{folder}/{z}/{x}/{y}.{e}" and inside(file)


def test_well_formed_tile_paths_resolve() -> None:
    b = new_build_id()
    resolved = store.resolve(f"/tiles/hirise-1/{b}/3/10/7.webp")
    assert resolved is not None and resolved[1] == f"{store.root}/hirise-1/{b}/3/10/7.webp"
    resolved = store.resolve("/tiles/hirise-1/0/3/10/7.webp")       # a pre-build pyramid
    assert resolved is not None and resolved[1] == f"{store.root}/hirise-1/3/10/7.webp"
    assert store.resolve("/tiles/hirise-1/3/10/7.webp") is None     # no build: not a tile
    assert store.resolve(f"/tiles/hirise/{b}/3/10/7.exe") is None
    assert store.resolve(f"/tiles/hi.rise/{b}/3/10/7.webp") is None
    assert store.resolve(f"/tiles/hirise/{b}/-3/10/7.webp") is None
    assert store.resolve("/tiles/hirise/12/3/10/7.webp") is None    # digits are not a build
