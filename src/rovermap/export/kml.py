"""KML for Google Earth's Mars mode (paper section V, "GIS").

Google Earth draws a KML file on Mars when its root element carries ``hint="target=mars"``;
coordinates are ``lon,lat`` in planetocentric degrees (east longitude) on the Mars sphere.
The document holds one line Placemark for the traverse (white-ish line style) and a folder of
point Placemarks, one per Navcam location, each with ``ExtendedData`` (idx, sol, site, drive,
pairs, corrected, x, y in site metres).  KML colours are ``aabbggrr`` hex.

Examples
--------
>>> _coord(137.5, -4.25)
'137.5,-4.25'
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from . import ExportData

KML_NS = "http://www.opengis.net/kml/2.2"
LINE_COLOUR = "fff0f0f0"  # aabbggrr: opaque, near white
LOCATION_COLOUR = "ff00c8ff"  # amber
CORRECTED_COLOUR = "ff50ff50"  # green
REFERENCE_COLOUR = "ffffe500"  # cyan (aabbggrr), as the map's reference layer
PLACE_COLOUR = "ffff80c0"  # violet
ICON = "http://maps.google.com/mapfiles/kml/shapes/placemark_circle.png"


def _coord(lon: float, lat: float) -> str:
    """``lon,lat`` with repr precision (17 significant digits: exact round trip)."""
    return f"{float(lon)!r},{float(lat)!r}"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, tag, attrib)
    if text is not None:
        el.text = text
    return el


def _point_style(doc: ET.Element, sid: str, colour: str) -> None:
    style = _sub(doc, "Style", id=sid)
    icon_style = _sub(style, "IconStyle")
    _sub(icon_style, "color", colour)
    _sub(icon_style, "scale", "0.8")
    icon = _sub(icon_style, "Icon")
    _sub(icon, "href", ICON)
    label = _sub(style, "LabelStyle")
    _sub(label, "scale", "0.7")


def build_kml(data: ExportData) -> ET.Element:
    """The ``<kml>`` element tree of an export."""
    root = ET.Element("kml", {"xmlns": KML_NS, "hint": "target=mars"})
    doc = _sub(root, "Document")
    _sub(doc, "name", data.title)
    _sub(doc, "description",
         f"{data.which.capitalize()} traverse of {data.site_name}: Mars planetocentric "
         "longitude (east) and latitude, IAU Mars sphere (radius 3396190 m). "
         f"{len(data.locations)} Navcam locations, "
         f"{int(data.corrected[data.locations].sum())} corrected.")
    style = _sub(doc, "Style", id="traverse")
    line = _sub(style, "LineStyle")
    _sub(line, "color", LINE_COLOUR)
    _sub(line, "width", "3")
    _point_style(doc, "location", LOCATION_COLOUR)
    _point_style(doc, "location-corrected", CORRECTED_COLOUR)

    if not data.locations_only and len(data) >= 2:
        trav = _sub(doc, "Folder")
        _sub(trav, "name", "Traverse")
        pm = _sub(trav, "Placemark")
        _sub(pm, "name", f"{data.which.capitalize()} traverse")
        _sub(pm, "styleUrl", "#traverse")
        ed = _sub(pm, "ExtendedData")
        for k, v in (("path", data.which), ("points", str(len(data)))):
            d = _sub(ed, "Data", name=k)
            _sub(d, "value", v)
        ls = _sub(pm, "LineString")
        _sub(ls, "tessellate", "1")
        _sub(ls, "coordinates", " ".join(_coord(a, b) for a, b in zip(data.lon, data.lat,
                                                                      strict=True)))

    if data.reference is not None and len(data.reference) >= 2:
        style = _sub(doc, "Style", id="reference")
        line = _sub(style, "LineStyle")
        _sub(line, "color", REFERENCE_COLOUR)
        _sub(line, "width", "2")
        ref = _sub(doc, "Folder")
        _sub(ref, "name", "Reference path")
        pm = _sub(ref, "Placemark")
        _sub(pm, "name", "Reference path")
        _sub(pm, "styleUrl", "#reference")
        ls = _sub(pm, "LineString")
        _sub(ls, "tessellate", "1")
        _sub(ls, "coordinates", " ".join(_coord(a, b) for a, b in data.reference))

    folder = _sub(doc, "Folder")
    _sub(folder, "name", "Navcam locations")
    for i in data.locations:
        row = data.row(int(i))
        pm = _sub(folder, "Placemark")
        _sub(pm, "name", data.location_name(int(i)))
        _sub(pm, "styleUrl", "#location-corrected" if row["corrected"] else "#location")
        ed = _sub(pm, "ExtendedData")
        attrs = {k: row[k] for k in ("idx", "sol", "site", "drive", "pairs", "corrected", "x",
                                     "y", "z")}
        for k, v in {**attrs, **data.attributes(int(i))}.items():
            d = _sub(ed, "Data", name=str(k))
            _sub(d, "value", _text(v))
        pt = _sub(pm, "Point")
        _sub(pt, "coordinates", _coord(row["lon"], row["lat"]))

    if data.places:
        _point_style(doc, "place", PLACE_COLOUR)
        pf = _sub(doc, "Folder")
        _sub(pf, "name", "Places")
        for p in data.places:
            pm = _sub(pf, "Placemark")
            _sub(pm, "name", str(p["name"]))
            _sub(pm, "styleUrl", "#place")
            ed = _sub(pm, "ExtendedData")
            for k, v in {"kind": p["kind"], "x": p["x"], "y": p["y"], **p["props"]}.items():
                d = _sub(ed, "Data", name=str(k))
                _sub(d, "value", _text(v))
            pt = _sub(pm, "Point")
            _sub(pt, "coordinates", _coord(p["lon"], p["lat"]))
    return root


def _text(v: object) -> str:
    """An ExtendedData value: empty for unknown, true/false, repr for floats."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def write_kml(data: ExportData, path: Path) -> None:
    """Write ``data`` as a KML file at ``path`` (UTF-8, with XML declaration)."""
    tree = ET.ElementTree(build_kml(data))
    ET.indent(tree, space=" ")
    with open(path, "wb") as fh:
        tree.write(fh, encoding="UTF-8", xml_declaration=True)
        fh.flush()
        os.fsync(fh.fileno())
