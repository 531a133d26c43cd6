"""The query tool's Navcam height: the DEM of the location drawn there, wherever it is now."""

from __future__ import annotations

import numpy as np

from rovermap import corrections
from rovermap.navcam.batch import run_batch
from rovermap.navcam.query import query_height


def test_height_follows_the_corrected_location(project, tmp_path):
    # A flat 0.25 m high pad east of the rover, nothing to the west (a hole).
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0.5, 10, 400_000), rng.uniform(-5, 5, 400_000),
                           np.full(400_000, 0.25)])
    d = tmp_path / "clouds"
    d.mkdir()
    np.savez(d / "pad_s1d9.npz", points=pts, intensity=np.full(len(pts), 0.5))
    res = run_batch(project, [d], workers=0, progress=False)
    assert not res.failed
    pos, _ = corrections.current_positions(project)
    x, y = pos[9]
    hit = query_height(project, pos, x + 5.0, y)
    assert hit is not None and hit["point"] == 9 and abs(hit["height"] - 0.25) < 1e-6
    assert query_height(project, pos, x - 5.0, y) is None        # a hole stays a hole
    assert query_height(project, pos, x + 20.0, y) is None       # outside the 30 m square
    corrections.append(project, "move", user="t", base_version=None, point=9,
                       to=(x + 100.0, y + 50.0))
    pos, _ = corrections.current_positions(project)
    assert query_height(project, pos, x + 5.0, y) is None
    hit = query_height(project, pos, x + 105.0, y + 50.0)
    assert hit is not None and abs(hit["height"] - 0.25) < 1e-6
