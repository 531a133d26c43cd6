"""OGC WMTS 1.0.0, RESTful: ``GET /wmts/1.0.0/WMTSCapabilities.xml`` (docs/api.md).

GIS clients (QGIS, GDAL's WMTS driver, ArcGIS, MMGIS) open every image, DEM and Navcam mosaic
layer live from this one document, and every DEM layer's heights as a layer of its own
(``<layer>-heights``: Terrarium PNG tiles on the DEM's grid, ``h = R*256 + G + B/256 - 32768``
metres, :mod:`rovermap.elevation`).  Tiles are not resampled for it: each layer's
``ResourceURL`` template is its ordinary tile URL (``/tiles/...``, the server's fast path) with
``{TileMatrix}/{TileCol}/{TileRow}`` in place of ``{z}/{x}/{y}``.

Tile matrix sets.  Every pyramid is its own grid (docs/api.md, pyramid.json: the top-left
corner of the layer's extent, ``resolution * 2**(Z - z)`` metres per pixel at level z), all in
the site frame's projected CRS: the site's Mars CRS, an equirectangular projection on the IAU
Mars 2000 sphere.  So a set is one site frame's grid for one pyramid geometry; layers with the
same geometry share one.  ``SupportedCRS`` is the ``urn:ogc:def:crs:IAU:2015:<code>`` URN when
the site CRS is a registered IAU 2015 CRS, else its WKT (which GDAL and QGIS both read: a site
projection centred on the site is generally not a registered code).  Coordinates are
projected metres, easting first; ``ScaleDenominator = metres per pixel / 0.00028`` (the
standard 0.28 mm pixel).  A mosaic's grid sits at its location's current (corrected)
position, so the document changes with corrections (it is sent with ``no-cache``).

Identifiers: layer = the layer id; tile matrix set = ``<site>-<n>``; tile matrix = the zoom
level ``z`` as a decimal string; style ``default``.
"""

from __future__ import annotations

from functools import lru_cache
from xml.etree import ElementTree as ET

import pyproj
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Route

from ..body import SiteFrame
from .profile import TERRARIUM, elevation_grids
from .tilejson import Grid, base_url, grids

NS = {
    "": "http://www.opengis.net/wmts/1.0",
    "ows": "http://www.opengis.net/ows/1.1",
    "xlink": "http://www.w3.org/1999/xlink",
}
PIXEL_M = 0.00028
"""The standardized rendering pixel size of WMTS 1.0.0 (0.28 mm), for ScaleDenominator."""


def _q(tag: str) -> str:
    prefix, _, name = tag.rpartition(":")
    return f"{{{NS[prefix]}}}{name}"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrs: str) -> ET.Element:
    el = ET.SubElement(parent, _q(tag), {(_q(k) if ":" in k else k): v for k, v in attrs.items()})
    if text is not None:
        el.text = text
    return el


@lru_cache(maxsize=32)
def crs_identifier(crs_wkt: str) -> str:
    """The ``SupportedCRS`` of a site CRS: an IAU 2015 URN when it is registered, else WKT.

    Examples
    --------
    >>> crs_identifier(pyproj.CRS("IAU_2015:49910").to_wkt())
    'urn:ogc:def:crs:IAU:2015:49910'
    >>> crs_identifier(SiteFrame.from_reference(-1.9, 354.5).crs_wkt).startswith("PROJCRS[")
    True
    """
    crs = pyproj.CRS(crs_wkt)
    auth = crs.to_authority(auth_name="IAU_2015", min_confidence=100)
    if auth is not None:
        return f"urn:ogc:def:crs:IAU:2015:{auth[1]}"
    return crs_wkt


def _num(v: float) -> str:
    return repr(float(v))


def _matrix_key(g: Grid) -> tuple[float, float, float, int, int, int, int]:
    return (g.extent[0], g.extent[3], g.resolution, g.max_zoom, g.tile_size, g.width, g.height)


def capabilities(layers: list[Grid], frame: SiteFrame, base: str, site_name: str) -> bytes:
    """The WMTS 1.0.0 capabilities document (RESTful) of ``layers`` in ``frame``."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    root = ET.Element(_q("Capabilities"), {"version": "1.0.0"})
    ident = _sub(root, "ows:ServiceIdentification")
    _sub(ident, "ows:Title", f"rovermap: {site_name}")
    _sub(ident, "ows:Abstract", "Orbital basemaps, DEMs and Navcam mosaics of a Mars rover site "
         "in the site's projected CRS (equirectangular on the IAU Mars 2000 sphere)")
    _sub(ident, "ows:ServiceType", "OGC WMTS")
    _sub(ident, "ows:ServiceTypeVersion", "1.0.0")
    contents = _sub(root, "Contents")
    e0, n0 = frame.origin
    crs = crs_identifier(frame.crs_wkt)
    sets: dict[tuple[float, float, float, int, int, int, int], str] = {}
    tms_of: dict[str, str] = {}
    for g in layers:
        key = _matrix_key(g)
        if key not in sets:
            sets[key] = f"{_slug(site_name)}-{len(sets)}"
        tms_of[g.layer_id] = sets[key]
    for g in layers:
        x0, y0, x1, y1 = g.extent
        lay = _sub(contents, "Layer")
        _sub(lay, "ows:Title", g.name)
        _sub(lay, "ows:Abstract", TERRARIUM if g.kind == "elevation"
             else f"{g.kind} layer {g.layer_id}")
        lons, lats = frame.to_lonlat([x0, x1, x0, x1], [y0, y0, y1, y1])
        wgs = _sub(lay, "ows:WGS84BoundingBox")
        _sub(wgs, "ows:LowerCorner", f"{_num(min(lons))} {_num(min(lats))}")
        _sub(wgs, "ows:UpperCorner", f"{_num(max(lons))} {_num(max(lats))}")
        bbox = _sub(lay, "ows:BoundingBox", crs=crs)
        _sub(bbox, "ows:LowerCorner", f"{_num(x0 + e0)} {_num(y0 + n0)}")
        _sub(bbox, "ows:UpperCorner", f"{_num(x1 + e0)} {_num(y1 + n0)}")
        _sub(lay, "ows:Identifier", g.layer_id)
        style = _sub(lay, "Style", isDefault="true")
        _sub(style, "ows:Identifier", "default")
        _sub(lay, "Format", g.media)
        link = _sub(lay, "TileMatrixSetLink")
        _sub(link, "TileMatrixSet", tms_of[g.layer_id])
        template = (base + g.url).replace("{z}", "{TileMatrix}").replace(
            "{x}", "{TileCol}").replace("{y}", "{TileRow}")
        _sub(lay, "ResourceURL", format=g.media, resourceType="tile", template=template)
    done: set[str] = set()
    for g in layers:
        ident_tms = tms_of[g.layer_id]
        if ident_tms in done:
            continue
        done.add(ident_tms)
        tms = _sub(contents, "TileMatrixSet")
        _sub(tms, "ows:Identifier", ident_tms)
        _sub(tms, "ows:SupportedCRS", crs)
        for z in range(g.max_zoom + 1):
            res, cols, rows = g.level(z)
            tm = _sub(tms, "TileMatrix")
            _sub(tm, "ows:Identifier", str(z))
            _sub(tm, "ScaleDenominator", _num(res / PIXEL_M))
            _sub(tm, "TopLeftCorner", f"{_num(g.extent[0] + e0)} {_num(g.extent[3] + n0)}")
            _sub(tm, "TileWidth", str(g.tile_size))
            _sub(tm, "TileHeight", str(g.tile_size))
            _sub(tm, "MatrixWidth", str(max(1, cols)))
            _sub(tm, "MatrixHeight", str(max(1, rows)))
    _sub(root, "ServiceMetadataURL", **{"xlink:href": f"{base}/wmts/1.0.0/WMTSCapabilities.xml"})
    return bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True))


def _slug(name: str) -> str:
    """
    Examples
    --------
    >>> _slug("Gusev / Home Plate")
    'gusev-home-plate'
    """
    s = "".join(c.lower() if c.isalnum() else "-" for c in name)
    return "-".join(p for p in s.split("-") if p) or "site"


def wmts_capabilities(request: Request) -> Response:
    project = request.app.state.site.project
    frame = project.site
    if frame is None:
        body = ('<?xml version="1.0" encoding="UTF-8"?>\n<ows:ExceptionReport xmlns:ows='
                '"http://www.opengis.net/ows/1.1" version="1.1.0"><ows:Exception exceptionCode='
                '"NoApplicableCode"><ows:ExceptionText>the project has no site frame yet (add a '
                'basemap)</ows:ExceptionText></ows:Exception></ows:ExceptionReport>')
        return Response(body, status_code=404, media_type="application/xml")
    name = str(project.get_meta("site_name", project.root.name))
    layers = grids(request)
    xml = capabilities(layers + elevation_grids(request, layers), frame, base_url(request), name)
    return Response(xml, media_type="application/xml", headers={"Cache-Control": "no-cache"})


routes = [Route("/wmts/1.0.0/WMTSCapabilities.xml", wmts_capabilities)]

__all__ = ["capabilities", "crs_identifier", "routes"]
