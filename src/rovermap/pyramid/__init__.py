"""Basemap tile pyramids (paper section II, Maestro Map View).

"We begin by sectioning the full resolution map image in advance into tiles of equal size.
We then scale the image down by two and repeat the tiling. We continue iterations of scaling
and tiling until the reduced map image fits within a single tile."  The Map view then fetches
only the tiles of the right level for the current scale and view.

:func:`build_pyramid` cuts one orbital image (GeoTIFF / COG, JPEG 2000, PDS3) into that
pyramid, in the layout of ``docs/api.md``::

    DEST/pyramid.json              written last: the folder is complete exactly when it exists
    DEST/{z}/{x}/{y}.<ext>         z = 0 coarsest (whole image in one tile), z = max_zoom full res

With ``Z = max_zoom`` the smallest integer such that ``tile_size * 2**Z >= max(W, H)``, level
``z`` is the image shrunk by ``2**(Z - z)`` (2x2 box means per halving), ``ceil(W / 2**(Z-z))``
by ``ceil(H / 2**(Z-z))`` pixels, cut from its top-left corner into ``tile_size`` squares;
edge tiles are padded (transparent for WebP/PNG, black for JPEG), tiles wholly outside the
image are not written.

Memory stays bounded for any image size (the paper's map is 60763 x 129774 pixels): libvips
streams the image through ``dzsave`` in strips; GeoTIFFs and raw PDS3 lines it reads itself,
and everything else (JPEG 2000, floats, images to reproject, DEMs to shade) is decoded in row
strips by a reader thread while libvips tiles the strips before (:mod:`.stream`).
dzsave's ``google`` layout writes ``z/y/x``; the tiles are renamed to ``z/x/y`` afterwards
(renames only, no re-encoding).  Everything is built in a temporary sibling folder that is
renamed into place at the end, and removed on error, Ctrl-C or SIGTERM
(:mod:`rovermap.build`).

Modules (one-way dependencies, top to bottom):

* :mod:`.plan`: :class:`PyramidOptions`, CRS planning, levels, disk-space estimate;
* :mod:`.render`: DEM copy and rendering (hillshade / colour);
* :mod:`.openjpeg`: single-tile JPEG 2000 codestreams decoded by OpenJPEG in row strips;
* :mod:`.stream`: GDAL strip streaming, libvips tiling (the read + tile pipeline);
* :mod:`.builder`: :func:`build_pyramid` (atomic publication of one pyramid);
* :mod:`.registry`: project layers (:func:`add_image_layer`, :func:`remove_layer`).
"""

from __future__ import annotations

from .builder import build_pyramid
from .plan import (
    FORMATS,
    WEBP_EFFORT,
    PyramidOptions,
    default_site,
    level_shape,
    max_zoom_for,
    same_crs,
)
from .registry import add_image_layer, remove_layer, slugify

__all__ = [
    "FORMATS",
    "WEBP_EFFORT",
    "PyramidOptions",
    "add_image_layer",
    "build_pyramid",
    "default_site",
    "level_shape",
    "max_zoom_for",
    "remove_layer",
    "same_crs",
    "slugify",
]
