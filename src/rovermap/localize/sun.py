"""The sun of an orbital basemap, for localization's relief shading (issue 13, follow-up).

Localization multiplies a location's overhead image by its DEM's shading under the basemap's
sun (:func:`rovermap.localize.register.relief_shade`), so the mosaic looks like the orbital
image.  The sun is recorded on the layer as ``info.sun = [azimuth, elevation]`` (degrees;
azimuth clockwise from north toward the sun, elevation above the horizon), given on the command
line (``rovermap basemap add --sun AZ,EL``) or read from the image's PDS3 label (HiRISE RDRs).

HiRISE RDR labels (PDS3) give ``SUB_SOLAR_AZIMUTH`` and ``NORTH_AZIMUTH``, both measured
clockwise from the image's 3 o'clock direction, and ``INCIDENCE_ANGLE`` from the vertical, so

    azimuth = (SUB_SOLAR_AZIMUTH - NORTH_AZIMUTH) mod 360,  elevation = 90 - INCIDENCE_ANGLE.

(A map-projected RDR has NORTH_AZIMUTH = 270: north is up.)
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from ..errors import InputError, NotFoundError

LABEL_BYTES = 1 << 17
"""How much of a file is read looking for an attached label."""

_KEY = r"^\s*{}\s*=\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)"


def parse_sun(text: str) -> tuple[float, float]:
    """``"AZ,EL"`` (degrees) -> ``(azimuth mod 360, elevation)``; InputError when it is not
    two numbers or the elevation is not in (0, 90].

    Examples
    --------
    >>> parse_sun("292.5, 40")
    (292.5, 40.0)
    >>> parse_sun("-90,30")
    (270.0, 30.0)
    """
    try:
        az, el = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"the sun is AZIMUTH,ELEVATION in degrees, not {text!r}") from None
    if not (math.isfinite(az) and math.isfinite(el) and 0.0 < el <= 90.0):
        raise InputError(f"the sun {text!r}: azimuth must be finite and the elevation in "
                         "(0, 90] degrees")
    return az % 360.0, el


def sun_from_label(text: str) -> tuple[float, float] | None:
    """The sun ``(azimuth, elevation)`` from a PDS3 label's ``SUB_SOLAR_AZIMUTH``,
    ``NORTH_AZIMUTH`` (default 270, north up) and ``INCIDENCE_ANGLE``; None without them.

    Examples
    --------
    >>> lbl = '''SUB_SOLAR_AZIMUTH = 199.070696 <DEG>
    ... NORTH_AZIMUTH = 270 <DEG>
    ... INCIDENCE_ANGLE = 51.386108 <DEG>'''
    >>> [round(v, 3) for v in sun_from_label(lbl)]   # ESP_028269_1755, Gale, 15:16 local
    [289.071, 38.614]
    >>> sun_from_label("PRODUCT_ID = X") is None
    True
    """
    def value(key: str) -> float | None:
        m = re.search(_KEY.format(key), text, re.MULTILINE)
        return float(m.group(1)) if m else None

    sub, inc = value("SUB_SOLAR_AZIMUTH"), value("INCIDENCE_ANGLE")
    if sub is None or inc is None or not 0.0 <= inc < 90.0:
        return None
    north = value("NORTH_AZIMUTH")
    north = 270.0 if north is None else north
    return (sub - north) % 360.0, 90.0 - inc


def label_text(image: str | Path) -> str | None:
    """The PDS3 label of ``image``: a detached ``.LBL`` beside it (same stem; HiRISE JP2 and
    IMG products), the file itself when it is a label, or an attached label at the start of a
    ``.IMG``; None when there is none."""
    p = Path(image)
    if p.suffix.lower() == ".lbl" and p.is_file():
        return p.read_text(errors="replace")
    for suffix in (".LBL", ".lbl", ".Lbl"):
        lbl = p.with_suffix(suffix)
        if lbl.is_file():
            return lbl.read_text(errors="replace")
    if p.suffix.lower() == ".img" and p.is_file():
        with open(p, "rb") as f:
            head = f.read(LABEL_BYTES).decode("latin-1")
        if head.lstrip().startswith(("PDS_VERSION_ID", "ODL_VERSION_ID")):
            end = re.search(r"^\s*END\s*$", head, re.MULTILINE)
            return head[:end.start()] if end else head
    return None


def image_sun(image: str | Path) -> tuple[float, float] | None:
    """The sun of ``image`` from its PDS3 label (:func:`label_text`, :func:`sun_from_label`)."""
    text = label_text(image)
    return None if text is None else sun_from_label(text)


def record_sun(project: Any, layer_id: str, sun: tuple[float, float]) -> dict[str, Any]:
    """Set layer ``layer_id``'s ``info.sun`` to ``[azimuth, elevation]`` (one transaction,
    with ``layers_version``); returns the new info."""
    from ..project import bump_counter

    az, el = float(sun[0]) % 360.0, float(sun[1])
    with project.transaction() as db:
        row = db.execute("SELECT info FROM layers WHERE id = ?", (layer_id,)).fetchone()
        if row is None:
            raise NotFoundError(f"no layer {layer_id!r}")
        info = json.loads(row[0]) if row[0] else {}
        info["sun"] = [round(az, 4), round(el, 4)]
        db.execute("UPDATE layers SET info = ? WHERE id = ?", (json.dumps(info), layer_id))
        bump_counter(db, "layers_version")
    return dict(info)
