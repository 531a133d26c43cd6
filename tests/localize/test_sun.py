"""The basemap's sun: `rovermap basemap add --sun AZ,EL` or its HiRISE label -> ``info.sun``,
which localization's relief shading uses (:func:`rovermap.localize.run.basemap_sun`)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from click.testing import CliRunner

from rovermap.cli import main
from rovermap.errors import InputError
from rovermap.localize import run, sun
from rovermap.project import Project

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parents[1] / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

# the viewing geometry of ESP_028269_1755 (Gale; ../shared/realdata's HiRISE RDR index)
LABEL = """PDS_VERSION_ID = PDS3
PRODUCT_ID = ESP_028269_1755_RED
INCIDENCE_ANGLE = 51.386108 <DEG>
SUB_SOLAR_AZIMUTH = 199.070696 <DEG>
NORTH_AZIMUTH = 270 <DEG>
END
"""


def _add(data: Path, *args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, ["--data", str(data), "basemap", "add", *args,
                                  "--format", "png", "--no-progress"])
    return r.exit_code, r.output


def _sun(data: Path, layer_id: str) -> tuple[float, float] | None:
    p = Project(data, create=False)
    try:
        return run.basemap_sun(p, p.layer(layer_id))
    finally:
        p.close()


def test_sun_from_the_label_or_the_option(tmp_path: Path) -> None:
    data = tmp_path / "data"
    img = R.write_geotiff(tmp_path / "ESP_028269_1755_RED.tif", R.texture(64, 64, 1), res=0.5)
    img.with_suffix(".LBL").write_text(LABEL)
    code, out = _add(data, str(img))
    assert code == 0, out
    assert "sun: azimuth 289.1°, elevation 38.6°" in out
    assert _sun(data, "esp_028269_1755_red") == pytest.approx((289.0707, 38.6139), abs=1e-3)
    other = R.write_geotiff(tmp_path / "plain.tif", R.texture(64, 64, 1), res=0.5)
    code, out = _add(data, str(other))
    assert code == 0 and "sun:" not in out
    assert _sun(data, "plain") is None  # not a demo: no sun, no shading
    code, out = _add(data, str(other), "--replace", "--sun", "300,35")
    assert code == 0 and "sun: azimuth 300.0°, elevation 35.0°" in out
    assert _sun(data, "plain") == (300.0, 35.0)
    code, out = _add(data, str(other), "--replace")  # a rebuild keeps it
    assert code == 0 and _sun(data, "plain") == (300.0, 35.0)
    code, out = _add(data, str(other), "--replace", "--sun", "300")
    assert code == 1 and "AZIMUTH,ELEVATION" in out
    code, out = _add(data, str(other), "--replace", "--sun", "10,95")
    assert code == 1 and "(0, 90]" in out


def test_attached_label_and_errors(tmp_path: Path) -> None:
    img = tmp_path / "X.IMG"
    img.write_bytes(LABEL.encode() + b"\0" * 100)
    assert sun.image_sun(img) == pytest.approx((289.0707, 38.6139), abs=1e-3)
    assert sun.image_sun(tmp_path / "none.tif") is None
    with pytest.raises(InputError):
        sun.parse_sun("a,b")
