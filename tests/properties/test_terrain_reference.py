"""The demo terrain's bilinear reads (``Terrain._fine``, ``Terrain._smooth_channels``) equal
the row-gather versions they replaced, bit for bit; ``benchmarks/demo.py`` times those as its
reference."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from hypothesis import given, settings
from hypothesis import strategies as st

from rovermap.demo.terrain import Terrain


def fine_reference(self: Any, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]
                    ) -> npt.NDArray[np.float64]:
    """The previous ``Terrain._fine``: bilinear on the rotated 2 cm lattice, row gathers."""
    from rovermap.demo.terrain import FINE_M

    c, s = math.cos(self._fine_rot), math.sin(self._fine_rot)
    u = (x * c + y * s) / FINE_M
    v = (y * c - x * s) / FINE_M
    iu = np.floor(u).astype(np.int64)
    iv = np.floor(v).astype(np.int64)
    fu = u - iu
    fv = v - iv
    pf = self._ch.fine.shape[1]
    m = pf - 1
    i0, i1 = iu & m, (iu + 1) & m
    j0, j1 = (iv & m) * pf, ((iv + 1) & m) * pf
    if "_fine_flat" not in self.__dict__:  # made once per terrain, as __init__ did
        self._fine_flat = np.ascontiguousarray(self._ch.fine.reshape(2, -1).T)
    g = self._fine_flat
    a00, a10, a01, a11 = g[j0 + i0], g[j0 + i1], g[j1 + i0], g[j1 + i1]
    fu2, fv2 = fu[:, None], fv[:, None]
    out: npt.NDArray[np.float64] = ((a00 + (a10 - a00) * fu2) * (1 - fv2)
                                    + (a01 + (a11 - a01) * fu2) * fv2).T
    return out


def smooth_reference(self: Any, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]
                      ) -> npt.NDArray[np.float64]:
    """The previous ``Terrain._smooth_channels``: the 4 channels bilinear, row gathers."""
    from rovermap.demo.terrain import LATTICE_M, _used

    u, v = x / LATTICE_M, y / LATTICE_M
    iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - iu, v - iv
    i0, i1, j0, j1 = int(iu.min()), int(iu.max()) + 1, int(iv.min()), int(iv.max()) + 1
    nbox = (i1 - i0 + 1) * (j1 - j0 + 1)
    cap = min(max(32 * x.size, 4096), 1 << 22)
    ui = uj = np.zeros(0, dtype=np.int64)
    if nbox > min(4 * x.size, cap):
        ui, ia, ib = _used(iu, i0, i1)
        uj, ja, jb = _used(iv, j0, j1)
    if ui.size and ui.size * uj.size <= min(nbox, cap) // 2:
        lat = self._ch.grid(ui, uj).reshape(-1, 4)
        w = ui.size
        ja, jb = ja * w, jb * w
        a00, a10, a01, a11 = lat[ja + ia], lat[ja + ib], lat[jb + ia], lat[jb + ib]
    elif nbox <= cap:
        lat = self._ch.lattice(i0, i1, j0, j1).reshape(-1, 4)
        w = i1 - i0 + 1
        base = (iv - j0) * w + (iu - i0)
        a00, a10 = lat[base], lat[base + 1]
        a01, a11 = lat[base + w], lat[base + w + 1]
    else:
        n = x.size
        q = self._ch.nodes(np.concatenate([iu, iu + 1, iu, iu + 1]),
                           np.concatenate([iv, iv, iv + 1, iv + 1]))
        a00, a10, a01, a11 = q[:n], q[n:2 * n], q[2 * n:3 * n], q[3 * n:]
    fu2, fv2 = fu[:, None], fv[:, None]
    out: npt.NDArray[np.float64] = ((a00 + (a10 - a00) * fu2) * (1 - fv2)
                                    + (a01 + (a11 - a01) * fu2) * fv2).T
    return out


_TERRAIN = Terrain(3, 512.0)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3000), st.sampled_from([0.05, 1.0, 30.0, 400.0]), st.integers(0, 2**31))
def test_bilinear_reads_equal_the_previous_code(n: int, spread: float, seed: int) -> None:
    """Points dense and sparse against the lattice (each of ``_smooth_channels``' three
    gathers: the used nodes' grid, the bounding lattice, single nodes)."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-spread, spread, n), rng.uniform(-spread, spread, n)
    assert np.array_equal(_TERRAIN._smooth_channels(x, y), smooth_reference(_TERRAIN, x, y))
    assert np.array_equal(_TERRAIN._fine(x, y), fine_reference(_TERRAIN, x, y))
