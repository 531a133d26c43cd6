"""rovermap: map and localize a planetary rover on orbital imagery.

Conventions (written down once, kept everywhere):

* Map coordinates are *site-frame metres*: ``x`` east, ``y`` north, from the site's reference
  point, in the site's equirectangular projection on the body's sphere (:mod:`rovermap.body`).
* Geographic coordinates are planetocentric ``(lon, lat)`` in degrees, longitude east.
* Arrays are ``(row, col)``, row 0 at the north edge, col 0 at the west edge (GDAL's order).
* Tiles are ``z/x/y``: ``z = 0`` is the coarsest level (whole image in one tile), ``x`` counts
  columns from the west, ``y`` rows from the north.
"""

__version__ = "0.1.0"
