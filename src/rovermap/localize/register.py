"""Register a Navcam overhead image to the orbital basemap: position, heading, confidence.

Paper sections II and III.B: a geologist corrects a location by dragging its Navcam mosaic until
its features sit on the basemap's.  This module does the same search automatically, as JPL's
MSL ground tools matched ortho-rectified Navcam mosaics to HiRISE, but estimates the heading
too (rotation about the location) and says how sure it is.

Method: masked normalised cross-correlation (NCC), exhaustive over a grid of headings and
computed for every translation at once with FFTs, coarse to fine.

For a template ``T`` with mask ``M`` (1 where the mosaic sees the ground, ``N = sum M``) and an
image ``I``, the masked NCC at offset ``u`` is::

    ncc(u) = sum_k T'(k) I(u+k) / sqrt( sum_k T'(k)^2 * [ sum_k M(k) I(u+k)^2
                                                          - (sum_k M(k) I(u+k))^2 / N ] )

with ``T' = M (T - mean_M T)`` (zero-mean over the mask), so that only the pixels the mosaic
sees take part and the mean/variance of the basemap are taken over the same footprint
(Padfield, "Masked object registration in the Fourier domain", IEEE TIP 21(5), 2012; the
image mask is all-ones here).  The three sums are correlations of the whole search window with
``T'``, ``M`` and (for ``I^2``) ``M``: three FFT products per heading, the window's spectra
shared (:func:`masked_ncc`).

The mask leaves out what the mosaic does not see (:func:`mosaic_template`): cells without
Navcam data (occlusion shadows behind rocks, the mast's blind wedge, what is outside a partial
panorama), the disc under and around the rover (its deck, its own shadow) and everything past
the useful stereo range (about 12 m: paper III.A, "the useful data generally extends to a
distance of 10 to 12 meters").

Search (:func:`register`): at a coarse level (twice the basemap cell) every translation within
the search radius and headings on a 1-degree grid; the best :data:`CANDIDATES` distinct peaks
(at least 2 m apart) are refined at the basemap's cell (headings every 0.25 degree within 1.5
degrees, translations within 1.5 m); the final pose is the sub-pixel, sub-step vertex of
parabolas through the best NCC and its neighbours in x, y and heading.  While the answer is
not confident the search radius doubles (``widen_to_m``).

Confidence (:func:`confidence`): a logistic function of the fine peak NCC and of its margin
over the best *other* refined candidate (more than 2 m away); the margin is what tells a
unique match from repeated texture (ripples) or featureless ground.  Its two weights were
fitted on the demo (``benchmarks/localize.py``) so that of the proposals at confidence ``>= c``
at least a fraction ``c`` lie within 0.5 m of the truth; :data:`ACCEPT` is the tool's own
accept rule ("confident"), below it the answer is "no confident match".

Conventions: site metres, x east / y north; arrays (row, col), row 0 north.  Headings and
heading corrections are degrees clockwise (from north); a heading correction ``phi`` rotates the
mosaic clockwise about the location by ``phi``.

Examples
--------
>>> rng = np.random.default_rng(0)
>>> from scipy import ndimage
>>> base = ndimage.gaussian_filter(rng.random((240, 240)), 1.5)
>>> win = Window(base, 0.25, -30.0, 30.0)          # the basemap around the site origin
>>> truth = (2.0, -1.25)                          # where the rover really is
>>> img, valid = window_patch(win, truth, 0.25, 100)  # what its mosaic shows, seen from there
>>> r = register(img, valid, 0.25, win, (0.0, 0.0), radius_m=5.0, max_heading_deg=3.0)
>>> bool(np.hypot(r.x - 2.0, r.y + 1.25) < 0.1), abs(r.heading_deg) < 0.3, r.confident
(True, True, True)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import fft as sfft
from scipy import ndimage

__all__ = [
    "ACCEPT",
    "Registration",
    "Window",
    "block_mean",
    "confidence",
    "masked_ncc",
    "mosaic_template",
    "register",
    "relief_shade",
    "rotate_template",
    "window_patch",
]

Float = npt.NDArray[np.float64]
Bool = npt.NDArray[np.bool_]

ACCEPT = 0.9
"""Confidence at and above which a proposal is ``confident`` (the tool's accept rule)."""

CONF_W = (-9.0, 7.0, 40.0)
"""Logistic weights ``(w0, w_peak, w_margin)`` of :func:`confidence`, set by hand and checked by
``benchmarks/localize.py`` (seeds 0-2 and the dense campaign): at every ``c`` the proposals at
confidence ``>= c`` are all within 0.5 m, and none of the decoys (each location searched 40 m
from its truth) reaches :data:`ACCEPT`.  The benchmark's plain logistic fit, about (-6.7, 10.0,
7.1), weighs the margin less; it is as well calibrated but leaves 87 % of the locations
confident instead of 91 % (the widening stops on a confident answer)."""

CANDIDATES = 5
"""Coarse peaks refined at the basemap's cell (the best is the answer, the others the margin)."""

MIN_RANGE_M = 1.5
"""Radius around the rover left out of the match (its deck and its own shadow)."""
MAX_RANGE_M = 12.0
"""Radius beyond which the mosaic is left out (stereo range error grows with range squared)."""


@dataclass(frozen=True)
class Window:
    """A north-up raster window of the basemap in site metres.

    ``image`` (rows, cols) float, ``cell_m`` square cells, ``x0`` the west edge and ``y0`` the
    north edge of pixel (0, 0) (site metres).  ``valid`` (optional) marks pixels with data.
    """

    image: Float
    cell_m: float
    x0: float
    y0: float
    valid: Bool | None = None

    def sample(self, x: Float, y: Float) -> Float:
        """Bilinear samples at site metres (x, y); outside the window: NaN."""
        col = (x - self.x0) / self.cell_m - 0.5
        row = (self.y0 - y) / self.cell_m - 0.5
        h, w = self.image.shape
        out = ndimage.map_coordinates(self.image, [row, col], order=1, mode="nearest")
        bad = (row < -0.5) | (col < -0.5) | (row > h - 0.5) | (col > w - 0.5)
        if self.valid is not None:
            v = ndimage.map_coordinates(self.valid.astype(np.float64), [row, col], order=0,
                                        mode="nearest") < 0.5
            bad |= v
        return np.where(bad, np.nan, out)


@dataclass(frozen=True)
class Registration:
    """One location's answer.

    ``x``, ``y``: the proposed position (site metres); ``heading_deg``: the proposed heading
    correction (degrees clockwise, rotate the mosaic by it about the location); ``ncc``: the
    masked NCC there; ``margin``: ``ncc`` minus the best other peak more than 2 m away;
    ``confidence`` in [0, 1]; ``confident``: ``confidence >= ACCEPT``; ``valid_fraction``: the
    part of the template the mosaic covers.
    """

    x: float
    y: float
    heading_deg: float
    ncc: float
    margin: float
    confidence: float
    confident: bool
    valid_fraction: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def block_mean(img: npt.ArrayLike, valid: npt.ArrayLike, k: int,
               min_fraction: float = 0.5) -> tuple[Float, Bool]:
    """``k x k`` block means of the valid pixels; a block is valid when ``min_fraction`` is.

    Rows/columns that do not fill a whole block are dropped.

    Examples
    --------
    >>> a = np.arange(16.0).reshape(4, 4); v = np.ones((4, 4), bool); v[0, 0] = False
    >>> m, ok = block_mean(a, v, 2)
    >>> m.round(2).tolist(), ok.tolist()
    ([[3.33, 4.5], [10.5, 12.5]], [[True, True], [True, True]])
    """
    a = np.asarray(img, dtype=np.float64)
    va = np.asarray(valid, dtype=bool)
    if k < 1:
        raise ValueError(f"block size must be >= 1, got {k}")
    h, w = a.shape[0] // k, a.shape[1] // k
    a4 = a[:h * k, :w * k].reshape(h, k, w, k)
    v4 = va[:h * k, :w * k].reshape(h, k, w, k)
    n = v4.sum((1, 3))
    mean = np.where(v4, a4, 0.0).sum((1, 3)) / np.maximum(n, 1)
    return mean, n >= min_fraction * k * k


def mosaic_template(grey: npt.ArrayLike, valid: npt.ArrayLike, cell_m: float, out_cell_m: float,
                    *, min_range_m: float = MIN_RANGE_M, max_range_m: float = MAX_RANGE_M
                    ) -> tuple[Float, Bool, float]:
    """The overhead image reduced to about ``out_cell_m`` and masked for what it does not see.

    ``grey``/``valid``: the overhead image (rover at the array centre, ``cell_m`` cells).
    Returns ``(template, mask, cell)``: block means over ``k = max(1, floor(out_cell_m /
    cell_m))`` pixels (``cell = k cell_m``), valid where half the block has data and the block
    centre is between ``min_range_m`` and ``max_range_m`` from the rover.

    Examples
    --------
    >>> t, m, c = mosaic_template(np.ones((300, 300)), np.ones((300, 300), bool), 0.1, 0.5)
    >>> t.shape, c, bool(m[30, 30]), bool(m[0, 0]), bool(m[30, 45])
    ((60, 60), 0.5, False, False, True)
    """
    k = max(1, math.floor(out_cell_m / cell_m + 1e-9))
    t, m = block_mean(grey, valid, k)
    cell = k * cell_m
    n_r, n_c = t.shape
    yy = (n_r / 2 - np.arange(n_r) - 0.5)[:, None] * cell
    xx = (np.arange(n_c) + 0.5 - n_c / 2)[None, :] * cell
    r = np.hypot(xx, yy)
    return t, m & (r >= min_range_m) & (r <= max_range_m), cell


def rotate_template(t: Float, m: Bool, cell_m: float, heading_deg: float, out_cell_m: float,
                    n_out: int) -> tuple[Float, Bool]:
    """The template rotated clockwise by ``heading_deg`` about its centre, on an
    ``n_out x n_out`` grid of ``out_cell_m`` cells (centred on the rover).

    Each output cell averages 2 x 2 bilinear samples of ``t M`` and ``M`` (the rotated image is
    ``rot(t M) / rot(M)``, valid where ``rot(M) >= 0.5``).  An output cell at offset ``q`` from
    the rover shows the input at ``R(-phi) q`` (``R(phi)`` the clockwise rotation).

    Examples
    --------
    >>> t = np.zeros((4, 4)); t[0, 2] = 1.0                # north-east of the centre
    >>> r, ok = rotate_template(t, np.ones((4, 4), bool), 1.0, 90.0, 1.0, 4)
    >>> int(np.argmax(r)) == 2 * 4 + 3                    # now south-east (row 2, col 3)
    True
    """
    n_r, n_c = t.shape
    s = 2
    f = out_cell_m / s
    off = (np.arange(n_out * s) + 0.5 - n_out * s / 2) * f
    qx, qy = np.meshgrid(off, -off)  # row 0 north
    a = math.radians(heading_deg)
    c, sn = math.cos(a), math.sin(a)
    # p = R(-phi) q  with R(phi) (x, y) = (x cos + y sin, -x sin + y cos)
    px = qx * c - qy * sn
    py = qx * sn + qy * c
    col = px / cell_m + n_c / 2 - 0.5
    row = n_r / 2 - py / cell_m - 0.5
    mf = m.astype(np.float64)
    tm = ndimage.map_coordinates(t * mf, [row, col], order=1, mode="constant", cval=0.0)
    mm = ndimage.map_coordinates(mf, [row, col], order=1, mode="constant", cval=0.0)
    tm = tm.reshape(n_out, s, n_out, s).sum((1, 3))
    mm = mm.reshape(n_out, s, n_out, s).sum((1, 3))
    ok = mm >= 0.5 * s * s
    return np.where(ok, tm / np.maximum(mm, 1e-12), 0.0), ok


def relief_shade(dem: npt.ArrayLike, cell_m: float, sun: tuple[float, float]) -> Float:
    """Lambertian shading ``max(n . s, 0) / sin(e)`` of a height grid under the sun ``(azimuth,
    elevation)`` degrees (the orbital image's illumination); 1 on flat ground and where the
    gradient is unknown (NaN neighbours).

    ``n`` is the surface normal from central differences (row 0 north), ``s`` the unit vector
    toward the sun.  Multiplying the overhead image (albedo) by it renders the mosaic the way
    the orbital camera saw the same ground: without it, a rock's lit side pulls the match
    toward the sun by a fraction of a pixel.

    Examples
    --------
    >>> ramp = np.tile(np.arange(5.0), (5, 1))        # rising to the east: faces west
    >>> lit = relief_shade(ramp, 1.0, (270.0, 45.0))  # the sun in the west
    >>> dim = relief_shade(ramp, 1.0, (90.0, 45.0))   # the sun in the east
    >>> bool(lit[2, 2] > 1.0), bool(dim[2, 2] < 1.0), float(relief_shade(np.zeros((3, 3)), 1.0,
    ...                                                     (0.0, 30.0))[1, 1])
    (True, True, 1.0)
    """
    z = np.asarray(dem, dtype=np.float64)
    dzdx = np.full(z.shape, np.nan)
    dzdy = np.full(z.shape, np.nan)
    dzdx[:, 1:-1] = (z[:, 2:] - z[:, :-2]) / (2 * cell_m)
    dzdy[1:-1, :] = (z[:-2, :] - z[2:, :]) / (2 * cell_m)
    a, e = math.radians(sun[0]), math.radians(sun[1])
    sx, sy, sz = math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)
    with np.errstate(invalid="ignore"):
        shade = (-dzdx * sx - dzdy * sy + sz) / np.sqrt(dzdx * dzdx + dzdy * dzdy + 1.0)
    return np.where(np.isfinite(shade), np.maximum(shade, 0.0) / sz, 1.0)


def masked_ncc(image: Float, template: Float, mask: Bool,
               spectra: tuple[Any, Any, tuple[int, int]] | None = None) -> Float:
    """Masked NCC (module docstring) of ``template`` over every placement inside ``image``.

    Returns ``(H - h + 1, W - w + 1)``: entry ``(r, c)`` places the template's top-left pixel
    on ``image[r, c]``.  ``spectra`` may pass the image's precomputed ``(rfft2(I),
    rfft2(I^2), shape)`` (:func:`_spectra`) to share them between templates.  Placements where
    the basemap under the mask is flat get 0.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> im = rng.random((40, 40)); m = np.ones((10, 10), bool); m[0] = False
    >>> s = masked_ncc(im, 3.0 * im[7:17, 21:31] + 1.0, m)
    >>> s.shape, np.unravel_index(int(np.argmax(s)), s.shape), round(float(s.max()), 6)
    ((31, 31), (np.int64(7), np.int64(21)), 1.0)
    """
    h, w = template.shape
    big_h, big_w = image.shape
    if h > big_h or w > big_w:
        raise ValueError(f"template {template.shape} larger than the search window {image.shape}")
    if spectra is None:
        spectra = _spectra(image)
    f_i, f_i2, shape = spectra
    mf = mask.astype(np.float64)
    n = float(mf.sum())
    if n < 2:
        return np.zeros((big_h - h + 1, big_w - w + 1))
    tz = np.where(mask, template - (template * mf).sum() / n, 0.0)
    t_energy = float((tz * tz).sum())

    def corr(f_img: Any, k: Float) -> Float:
        fk = sfft.rfft2(k[::-1, ::-1], shape)
        out = sfft.irfft2(f_img * fk, shape)
        return np.asarray(out[h - 1:big_h, w - 1:big_w], dtype=np.float64)

    num = corr(f_i, tz)
    s1 = corr(f_i, mf)
    s2 = corr(f_i2, mf)
    var = s2 - s1 * s1 / n
    floor = 1e-9 * max(float(np.abs(s2).max()), 1e-300)
    ok = (var > floor) & (t_energy > 0)
    return np.where(ok, num / np.sqrt(np.where(ok, var, 1.0) * max(t_energy, 1e-300)), 0.0)


def _spectra(image: Float) -> tuple[Any, Any, tuple[int, int]]:
    shape = (sfft.next_fast_len(image.shape[0], real=True),
             sfft.next_fast_len(image.shape[1], real=True))
    return sfft.rfft2(image, shape), sfft.rfft2(image * image, shape), shape


def window_patch(win: Window, centre: tuple[float, float], cell_m: float, n: int
                 ) -> tuple[Float, Bool]:
    """The ``n x n`` grid of ``cell_m`` cells centred on site metres ``centre``, sampled from
    ``win`` (bilinear; NaN outside -> invalid).  Returns ``(image, valid)``.

    Examples
    --------
    >>> w = Window(np.arange(16.0).reshape(4, 4), 1.0, 0.0, 4.0)
    >>> img, ok = window_patch(w, (2.0, 2.0), 1.0, 2)
    >>> img.tolist(), bool(ok.all())
    ([[5.0, 6.0], [9.0, 10.0]], True)
    """
    off = (np.arange(n) + 0.5 - n / 2) * cell_m
    xx, yy = np.meshgrid(centre[0] + off, centre[1] - off)
    v = win.sample(xx, yy)
    ok = np.isfinite(v)
    return np.where(ok, v, 0.0), ok


def _window_at(win: Window, centre: tuple[float, float], cell_m: float, n: int) -> Float:
    """The search window on the template's lattice; no-data filled with the valid mean."""
    img, ok = window_patch(win, centre, cell_m, n)
    if not ok.all():
        img = np.where(ok, img, img[ok].mean() if ok.any() else 0.0)
    return img


def _peaks(score: Float, k: int, exclude: int) -> list[tuple[int, int]]:
    """The ``k`` best maxima of ``score`` at least ``exclude`` cells apart (greedy)."""
    s = score.copy()
    out: list[tuple[int, int]] = []
    for _ in range(k):
        i = int(np.argmax(s))
        r, c = divmod(i, s.shape[1])
        if not np.isfinite(s[r, c]) or s[r, c] <= -1.0:
            break
        out.append((r, c))
        s[max(0, r - exclude):r + exclude + 1, max(0, c - exclude):c + exclude + 1] = -np.inf
    return out


def _vertex(fm: float, f0: float, fp: float) -> float:
    """Offset in [-0.5, 0.5] of the vertex of the parabola through (-1, fm), (0, f0), (1, fp).

    Examples
    --------
    >>> _vertex(0.0, 1.0, 0.0), _vertex(0.5, 1.0, 1.0)
    (0.0, 0.5)
    """
    d = fm - 2 * f0 + fp
    if d >= 0 or not math.isfinite(d):
        return 0.0
    return float(np.clip(0.5 * (fm - fp) / d, -0.5, 0.5)) + 0.0


def confidence(ncc: float, margin: float, weights: tuple[float, float, float] = CONF_W
               ) -> float:
    """``sigmoid(w0 + w1 ncc + w2 margin)``: the calibrated probability of being right.

    Examples
    --------
    >>> confidence(0.7, 0.3) > 0.99, confidence(0.2, 0.01) < 0.1
    (True, True)
    """
    z = weights[0] + weights[1] * ncc + weights[2] * margin
    return float(1.0 / (1.0 + math.exp(-max(min(z, 60.0), -60.0))))


Rotated = dict[tuple[float, float], tuple[Float, Bool]]
"""Rotated templates by (heading, cell): shared by the candidates and the widened searches."""


def _surfaces(win: Window, t: Float, m: Bool, t_cell: float, cell: float,
              centre: tuple[float, float], radius_m: float, headings: Float, reach_m: float,
              rotated: Rotated) -> tuple[Float, int, int]:
    """NCC over translations (within ``radius_m`` of ``centre``) for each heading.

    ``reach_m``: the farthest masked-in template cell from the rover.  Returns ``(scores
    (len(headings), S, S), n, half)``: template side ``n`` cells, search half-width ``half``
    cells (offset ``(half, half)`` is ``centre``).
    """
    n = 2 * math.ceil(reach_m / cell) + 2
    half = math.ceil(radius_m / cell)
    big = n + 2 * half
    img = _window_at(win, centre, cell, big)
    spec = _spectra(img)
    out = np.empty((len(headings), 2 * half + 1, 2 * half + 1))
    for i, hd in enumerate(headings.tolist()):
        key = (round(hd, 6), cell)
        if key not in rotated:
            rotated[key] = rotate_template(t, m, t_cell, hd, cell, n)
        rt, rm = rotated[key]
        out[i] = masked_ncc(img, rt, rm, spec)
    return out, n, half


def register(grey: npt.ArrayLike, valid: npt.ArrayLike, cell_m: float, win: Window,
             prior: tuple[float, float], *, radius_m: float = 10.0,
             max_heading_deg: float = 6.0, min_range_m: float = MIN_RANGE_M,
             max_range_m: float = MAX_RANGE_M, dem: npt.ArrayLike | None = None,
             dem_cell_m: float = 0.02, sun: tuple[float, float] | None = None,
             widen_to_m: float | None = None) -> Registration:
    """Find where (and at which heading correction) the overhead image matches ``win``.

    ``grey``/``valid``: the location's overhead image and its data mask, the rover at the
    array centre, ``cell_m`` cells; ``win``: the basemap around ``prior`` (at least
    ``radius_m + 15`` m each way); ``prior``: the location's current position (site metres).
    Searches translations within ``radius_m`` (square) of ``prior`` and heading corrections
    within ``+-max_heading_deg`` (module docstring for the method and the confidence).
    With the location's ``dem`` (same footprint, ``dem_cell_m`` cells, NaN holes) and the
    basemap's ``sun`` ``(azimuth, elevation)``, the template is the overhead image times the
    DEM's :func:`relief_shade` (the basemap is albedo times shading).  ``widen_to_m``: when
    the answer is not confident, search again with the radius doubled, up to this (a drive
    that slipped more than the drift allows for; ``win`` must cover it).

    Examples
    --------
    >>> rng = np.random.default_rng(3)
    >>> base = ndimage.gaussian_filter(rng.random((200, 200)), 1.2)
    >>> win = Window(base, 0.25, -25.0, 25.0)
    >>> img, ok = window_patch(win, (1.0, 1.0), 0.25, 96)
    >>> ok[44:52, 44:52] = False                         # no data under the rover
    >>> r = register(img, ok, 0.25, win, (-2.0, 3.0), radius_m=6.0, max_heading_deg=2.0)
    >>> round(r.x, 1), round(r.y, 1)
    (1.0, 1.0)
    """
    g = np.asarray(grey, dtype=np.float64)
    va = np.asarray(valid, dtype=bool)
    base = win.cell_m
    radius_m = max(float(radius_m), 2 * base)
    # The template at half the basemap cell (rotation resamples it onto the search lattice).
    t, m, t_cell = mosaic_template(g, va, cell_m, base / 2, min_range_m=min_range_m,
                                   max_range_m=max_range_m)
    if dem is not None and sun is not None:
        d = np.asarray(dem, dtype=np.float64)
        kd = max(1, round(t_cell / dem_cell_m))
        ok = np.isfinite(d)
        dz, dok = block_mean(np.where(ok, d, 0.0), ok, kd, min_fraction=0.25)
        dz = np.where(dok, dz, np.nan)
        if dz.shape != t.shape:
            dz = ndimage.zoom(np.nan_to_num(dz, nan=float(np.nanmean(dz)) if dok.any() else 0.0),
                              (t.shape[0] / dz.shape[0], t.shape[1] / dz.shape[1]), order=1)
        t = t * relief_shade(dz, t_cell, sun)
    rad = _radii(t.shape, t_cell)
    frac = float(m.sum()) / max(1, int(((rad >= min_range_m) & (rad <= max_range_m)).sum()))
    if m.sum() < 16:
        return Registration(prior[0], prior[1], 0.0, 0.0, 0.0, 0.0, False, frac)
    reach = float(rad[m].max()) + t_cell
    limit = max(radius_m, float(widen_to_m or 0.0))
    rotated: Rotated = {}
    while True:
        v, x, y, hd, margin = _search(win, t, m, t_cell, reach, prior, radius_m,
                                      max_heading_deg, rotated)
        conf = confidence(v, margin)
        if conf >= ACCEPT or radius_m >= limit:
            break
        radius_m = min(2 * radius_m, limit)
    return Registration(float(x), float(y), float(hd), v, margin, conf, conf >= ACCEPT, frac)


def _search(win: Window, t: Float, m: Bool, t_cell: float, reach: float,
            prior: tuple[float, float], radius_m: float, max_heading_deg: float,
            rotated: Rotated) -> tuple[float, float, float, float, float]:
    """One coarse-to-fine search: ``(ncc, x, y, heading, margin)`` (module docstring)."""
    base = win.cell_m
    # -- coarse: every translation, headings on a 1-degree grid, at twice the basemap cell --
    c_cell = 2 * base
    step = 1.0
    k = max(0, math.ceil(max_heading_deg / step))
    hc = np.arange(-k, k + 1, dtype=np.float64) * step
    sc, _, half = _surfaces(win, t, m, t_cell, c_cell, prior, radius_m, hc, reach, rotated)
    best_per = sc.max(axis=0)
    cands = _peaks(best_per, CANDIDATES, math.ceil(2.0 / c_cell))
    # -- fine: around each candidate at the basemap cell -------------------------------------
    best: tuple[float, float, float, float] | None = None
    fine_rad = 1.5
    found: list[tuple[float, float, float]] = []  # (ncc, x, y) of every refined candidate
    for r, c in cands:
        hd0 = float(hc[int(np.argmax(sc[:, r, c]))])
        cx = prior[0] + (c - half) * c_cell
        cy = prior[1] - (r - half) * c_cell
        hf = hd0 + np.arange(-6, 7, dtype=np.float64) * 0.25
        hf = hf[np.abs(hf) <= max_heading_deg + 0.5]
        sf, _, fh = _surfaces(win, t, m, t_cell, base, (cx, cy), fine_rad, hf, reach,
                              rotated)
        i, rr, cc = np.unravel_index(int(np.argmax(sf)), sf.shape)
        v = float(sf[i, rr, cc])
        found.append((v, float(cx + (int(cc) - fh) * base), float(cy - (int(rr) - fh) * base)))
        if best is None or v > best[0]:
            dr = _vertex(float(sf[i, rr - 1, cc]), v, float(sf[i, rr + 1, cc])) \
                if 0 < rr < sf.shape[1] - 1 else 0.0
            dc = _vertex(float(sf[i, rr, cc - 1]), v, float(sf[i, rr, cc + 1])) \
                if 0 < cc < sf.shape[2] - 1 else 0.0
            dh = _vertex(float(sf[i - 1, rr, cc]), v, float(sf[i + 1, rr, cc])) \
                if 0 < i < len(hf) - 1 else 0.0
            x = float(cx + (int(cc) + dc - fh) * base)
            y = float(cy - (int(rr) + dr - fh) * base)
            best = (v, x, y, float(hf[i]) + dh * 0.25)
    assert best is not None
    v, x, y, hd = best
    # -- margin: over the best refined candidate more than 2 m away (else the coarse surface) -
    others = [f[0] for f in found if math.hypot(f[1] - x, f[2] - y) > 2.0]
    if others:
        return v, x, y, hd, max(0.0, v - max(others))
    rr_, cc_ = np.mgrid[0:best_per.shape[0], 0:best_per.shape[1]]
    px = prior[0] + (cc_ - half) * c_cell
    py = prior[1] - (rr_ - half) * c_cell
    far = np.hypot(px - x, py - y) > 2.0
    at = float(best_per[~far].max()) if (~far).any() else v
    other = float(best_per[far].max()) if far.any() else -1.0
    return v, x, y, hd, max(0.0, at - other)


def _radii(shape: tuple[int, ...], cell: float) -> Float:
    n_r, n_c = shape[0], shape[1]
    yy = (n_r / 2 - np.arange(n_r) - 0.5)[:, None] * cell
    xx = (np.arange(n_c) + 0.5 - n_c / 2)[None, :] * cell
    return np.asarray(np.hypot(xx, yy), dtype=np.float64)
