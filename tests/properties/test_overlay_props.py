"""Properties of coverage culling (rovermap.overlay.cull, paper section III.C).

On random layouts of random masks (discs and sectors with holes, random offsets and scales in
a small map tile), compositing only the tiles the culler keeps gives the full picture except on
the specks it is allowed to drop: every differing pixel lies in the new area ``N_T`` of a
skipped tile ``T`` (its data minus what the drawn tiles above cover), and no ``N_T`` holds a
``k x k`` block.  With ``k = 1`` the pictures are identical.  Coarse (``may``/``sure``) masks
keep the same guarantee.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from rovermap.overlay.cache import downsample_masks
from rovermap.overlay.cull import (
    CoverageCuller,
    Placement,
    composite,
    has_block,
    window,
)

MAP = 32   # map tile side (pixels)
N = 16     # mosaic tile side (cells)


@st.composite
def tile_masks(draw: st.DrawFn) -> np.ndarray:
    """A disc or sector of data with a centre hole, wedges and random specks."""
    cy, cx = draw(st.floats(-4, N + 4)), draw(st.floats(-4, N + 4))
    r = draw(st.floats(3, 14))
    yy, xx = np.mgrid[0:N, 0:N] + 0.5
    d = np.hypot(yy - cy, xx - cx)
    th = np.degrees(np.arctan2(yy - cy, xx - cx)) % 360
    m = (d <= r) & (d >= draw(st.floats(0, 2)))
    a0, span = draw(st.floats(0, 360)), draw(st.floats(60, 360))
    m &= ((th - a0) % 360) <= span
    w0, ww = draw(st.floats(0, 360)), draw(st.floats(0, 20))
    m &= ~(((th - w0) % 360) <= ww)
    seed = draw(st.integers(0, 2**16))
    m &= np.random.default_rng(seed).random((N, N)) >= draw(st.sampled_from([0.0, 0.05, 0.2]))
    return m


placements = st.builds(
    Placement,
    col=st.floats(-N, MAP), row=st.floats(-N, MAP),
    size=st.sampled_from([8.0, 16.0, 24.0, 32.0, 13.7]),
)
layouts = st.lists(st.tuples(tile_masks(), placements), min_size=1, max_size=7)


def _render(layout: list[tuple[np.ndarray, Placement]], keep: list[bool]) -> np.ndarray:
    view = np.zeros((MAP, MAP, 4), np.uint8)
    for i, (m, pl) in enumerate(layout):         # back to front
        if keep[i]:
            rgba = np.zeros((N, N, 4), np.uint8)
            rgba[m] = (i * 30 % 256, 255 - i * 30 % 256, 77, 255)
            composite(view, rgba, pl)
    return view


def _check(layout: list[tuple[np.ndarray, Placement]], k: int, factor: int) -> None:
    culler = CoverageCuller((MAP, MAP), erosion=k)
    keep = [False] * len(layout)
    true_cov = np.zeros((MAP, MAP), bool)
    allowed = np.zeros((MAP, MAP), bool)
    for i in reversed(range(len(layout))):      # top-most first
        m, pl = layout[i]
        may, sure = downsample_masks(m, factor)
        keep[i] = culler.feed(may, pl, sure)
        w = window(pl, N, (MAP, MAP))
        here = np.zeros((MAP, MAP), bool)
        if not w.empty:
            here[w.slices] = w.sample(m)
        if keep[i]:
            true_cov |= here
        else:
            new = here & ~true_cov
            assert not has_block(new, k), "skipped a tile that adds a k x k block"
            allowed |= new
        # the culler's coverage never claims more than is drawn
        assert not (culler.covered & ~true_cov).any()
    full = _render(layout, [True] * len(layout))
    culled = _render(layout, keep)
    diff = np.any(full != culled, axis=2)
    assert not (diff & ~allowed).any()
    if k == 1 and factor == 1:
        assert not diff.any()


@settings(max_examples=150, deadline=None)
@given(layouts, st.sampled_from([1, 2, 3, 5]))
def test_culling_changes_only_specks(layout: list[tuple[np.ndarray, Placement]], k: int) -> None:
    _check(layout, k, 1)


@settings(max_examples=80, deadline=None)
@given(layouts, st.sampled_from([1, 3]), st.sampled_from([2, 4]))
def test_coarse_masks_keep_the_guarantee(layout: list[tuple[np.ndarray, Placement]], k: int,
                                         factor: int) -> None:
    _check(layout, k, factor)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.integers(1, 12), st.integers(1, 12), st.integers(0, 2**16),
       st.floats(0.2, 1.0))
def test_has_block_is_erosion(k: int, h: int, w: int, seed: int, p: float) -> None:
    a = np.random.default_rng(seed).random((h, w)) < p
    want = bool(ndimage.binary_erosion(a, np.ones((k, k), bool), border_value=1).any())
    assert has_block(a, k) == want
