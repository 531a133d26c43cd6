"""fill_gaps: valid pixels never change, narrow gaps fill, wide holes stay holes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rovermap.dem import fill_gaps


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.01, 0.9), st.integers(1, 4))
def test_valid_pixels_are_kept_and_filled_pixels_are_near_data(seed, density, levels):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(8, 70, 2)
    img = np.zeros((h, w, 2), np.uint8)
    valid = rng.random((h, w)) < density
    img[valid] = np.column_stack([rng.integers(0, 256, valid.sum()),
                                  np.full(valid.sum(), 255)]).astype(np.uint8)
    out = fill_gaps(img, levels=levels)
    np.testing.assert_array_equal(out[valid], img[valid])
    f = 1 << levels
    filled = (out[..., 1] > 0) & ~valid
    for r, c in zip(*np.nonzero(filled), strict=True):
        # a filled pixel shares its 2**levels block with a valid pixel
        r0, c0 = (r // f) * f, (c // f) * f
        assert valid[r0:r0 + f, c0:c0 + f].any()


def test_a_hole_wider_than_the_coarsest_block_stays_a_hole():
    img = np.zeros((128, 128, 2), np.uint8)
    img[..., :] = (120, 255)
    img[32:96, 32:96] = 0          # a 64 px hole (the rover's shadow, at 1 cm)
    out = fill_gaps(img, levels=4)  # blocks of at most 16 px
    assert (out[48:80, 48:80, 1] == 0).all()
    assert (out[:32, :, 1] == 255).all()
