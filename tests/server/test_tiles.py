"""The tile path validator: nothing outside DATA/tiles can ever be named."""

from __future__ import annotations

import os

from hypothesis import given
from hypothesis import strategies as st

from rovermap.server.tiles import TileStore

store = TileStore(os.path.abspath("/srv/data/tiles"))
segment = st.one_of(st.sampled_from(["..", ".", "", "%2e", "a", "0", "12", "x.webp", "/"]),
                    st.text(max_size=8))


@given(st.lists(segment, min_size=1, max_size=8))
def test_resolved_paths_stay_inside_the_tile_folder(parts):
    path = "/tiles/" + "/".join(parts)
    resolved = store.resolve(path)
    if resolved is not None:
        real = os.path.normpath(resolved[1])
        assert real.startswith(str(store.root) + os.sep)
        assert ".." not in resolved[1].split("/")


def test_well_formed_tile_paths_resolve():
    _key, file = store.resolve("/tiles/hirise-1/3/10/7.webp")  # type: ignore[misc]
    assert file == f"{store.root}/hirise-1/3/10/7.webp"
    assert store.resolve("/tiles/hirise/3/10/7.exe") is None
    assert store.resolve("/tiles/hi.rise/3/10/7.webp") is None
    assert store.resolve("/tiles/hirise/-3/10/7.webp") is None
