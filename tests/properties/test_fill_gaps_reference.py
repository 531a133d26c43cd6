"""fill_gaps (coarse to fine) equals the level-by-level reference it replaced, bit for bit."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from hypothesis import given, settings
from hypothesis import strategies as st

from rovermap.dem import fill_gaps


def fill_gaps_reference(img: npt.NDArray[np.uint8], levels: int = 4) -> npt.NDArray[np.uint8]:
    """The previous implementation: every level's block means from the full-resolution
    image, finest level first, each filling the pixels still empty."""
    a = np.asarray(img, dtype=np.uint8)
    h, w, nb = a.shape
    out = a.copy()
    valid = a[..., -1] > 0
    filled = valid.copy()
    colour = a[..., :-1].astype(np.float32) * valid[..., None]
    for k in range(1, levels + 1):
        f = 1 << k
        hh, ww = -(-h // f), -(-w // f)
        ph, pw = hh * f - h, ww * f - w
        cnt = np.pad(valid, ((0, ph), (0, pw))).reshape(hh, f, ww, f).sum(axis=(1, 3))
        sums = np.pad(colour, ((0, ph), (0, pw), (0, 0))).reshape(hh, f, ww, f, nb - 1
                                                                   ).sum(axis=(1, 3))
        has = cnt > 0
        mean = np.zeros((hh, ww, nb), np.uint8)
        mean[..., :-1] = np.round(sums / np.maximum(cnt, 1)[..., None]).clip(0, 255)
        mean[..., -1] = 255 * has
        todo = ~filled & np.repeat(np.repeat(has, f, 0), f, 1)[:h, :w]
        if todo.any():
            rr, cc = np.nonzero(todo)
            out[rr, cc] = mean[rr // f, cc // f]
            filled |= todo
    return out


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0), st.integers(0, 5),
       st.sampled_from([2, 4]))
def test_equals_the_reference(seed: int, density: float, levels: int, bands: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(1, 80, 2))
    img = rng.integers(0, 256, (h, w, bands)).astype(np.uint8)
    valid = rng.random((h, w)) < density
    img[..., -1] = np.where(valid, rng.integers(1, 256, (h, w)), 0)  # colour under alpha 0 too
    np.testing.assert_array_equal(fill_gaps(img, levels=levels),
                                  fill_gaps_reference(img, levels=levels))


def test_equals_the_reference_on_a_navcam_like_speckle() -> None:
    rng = np.random.default_rng(3)
    img = np.zeros((600, 600, 2), np.uint8)
    r = np.hypot(*np.indices((600, 600)) - 300.0)
    valid = rng.random((600, 600)) < np.clip(40.0 / (r + 1.0), 0, 1)  # dense near, sparse far
    img[valid] = np.column_stack([rng.integers(0, 256, valid.sum()),
                                  np.full(valid.sum(), 255)]).astype(np.uint8)
    np.testing.assert_array_equal(fill_gaps(img), fill_gaps_reference(img))
