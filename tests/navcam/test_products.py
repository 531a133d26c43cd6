"""build_location from clouds already in memory equals building from the files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio

from rovermap.errors import InputError
from rovermap.navcam.products import ZLEVEL, build_location, is_done
from rovermap.navcam.synth import synthesize_cloud
from rovermap.project import Project

AFFINE_WARNING = "ignore:.*(Affine|affine).*:DeprecationWarning"


@pytest.mark.filterwarnings(AFFINE_WARNING)
def test_clouds_in_memory_build_what_the_files_build(tmp_path: Path, terrain: Any,
                                                     project: Project) -> None:
    h, a = terrain
    pts, inten = synthesize_cloud(h, a, (1.0, 2.0), 10.0, seed=4, size_px=96)
    f = tmp_path / "c.npz"
    np.savez(f, points=pts, intensity=inten)
    site = project.require_site().to_dict()
    kw: dict[str, Any] = {"site": site, "position": (1.0, 2.0), "site_drive": (1, 9)}
    from_file = build_location(project.root, 9, [f], **kw)
    dem_f = rasterio.open(project.root / from_file["dem"]).read()
    ovh_f = rasterio.open(project.root / from_file["overhead"]).read()
    from_mem = build_location(project.root, 9, [f], clouds=[(pts, inten)], **kw)
    with rasterio.open(project.root / from_mem["dem"]) as ds:
        np.testing.assert_array_equal(ds.read(), dem_f)
        assert ds.profile["compress"] == "deflate"
    with rasterio.open(project.root / from_mem["overhead"]) as ds:
        np.testing.assert_array_equal(ds.read(), ovh_f)
    for k in ("inputs", "points", "valid_cells", "z_range", "position", "layer_id"):
        assert from_mem[k] == from_file[k]
    assert is_done(project.root, 9, [f]) == json.loads(
        (project.root / "navcam" / "9" / "product.json").read_text())
    assert ZLEVEL == 1
    with pytest.raises(InputError, match="2 clouds given for 1 files"):
        build_location(project.root, 9, [f], clouds=[(pts, inten)] * 2, **kw)
