"""Tests for `rovermap basemap add|list|remove` (exit codes, messages, Ctrl-C)."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rovermap.build import is_temp_name
from rovermap.cli import main

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parents[1] / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)


def run(data: Path, *args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, ["--data", str(data), "basemap", *args])
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.stdout, res.stderr


def test_add_list_remove(tmp_path: Path) -> None:
    data = tmp_path / "data"
    src = R.write_geotiff(tmp_path / "ESP_1.tif", R.texture(300, 400, 3), res=0.5)
    code, out, _ = run(data, "add", str(src), "--format", "png", "--no-progress")
    assert code == 0, out
    assert "added image layer 'esp_1' (400 x 300 px, 0.5 m/px, zoom 0..1, png tiles)" in out
    (build,) = (p.name for p in (data / "tiles" / "esp_1").iterdir())
    info = json.loads((data / "tiles" / "esp_1" / build / "pyramid.json").read_text())
    assert info["format"] == "png" and info["width"] == 400 and info["build"] == build
    dem = R.write_dem(tmp_path / "dtm.tif", h=300, w=400, res=0.5)
    code, out, _ = run(data, "add", str(dem), "--dem", "--style", "colour", "--name", "Gale DTM",
                       "--tile-size", "128", "--no-progress")
    assert code == 0 and "added dem layer 'gale-dtm'" in out
    code, out, _ = run(data, "list")
    assert code == 0
    lines = out.splitlines()
    assert lines[1].startswith("gale-dtm") and lines[2].startswith("esp_1")  # top first
    assert "400 x 300" in lines[1] and "Gale DTM" in lines[1]
    code, out, _ = run(data, "remove", "gale-dtm")
    assert code == 0 and "removed layer 'gale-dtm'" in out
    assert not (data / "tiles" / "gale-dtm").exists()
    code, _, err = run(data, "remove", "gale-dtm")
    assert code == 1 and "no layer 'gale-dtm'" in err


def test_add_errors(tmp_path: Path) -> None:
    data = tmp_path / "data"
    code, _, err = run(data, "add", str(tmp_path / "missing.jp2"))
    assert code == 1 and "missing.jp2: no such file" in err
    txt = tmp_path / "notes.tif"
    txt.write_text("hello")
    code, _, err = run(data, "add", str(txt))
    assert code == 1 and "notes.tif" in err and "not an image" in err
    plain = R.write_geotiff(tmp_path / "plain.tif", R.texture(50, 60, 1), crs=None)
    code, _, err = run(data, "add", str(plain), "--no-progress")
    assert code == 1 and "plain.tif: has no georeferencing" in err and "--pixel-size" in err
    code, _, err = run(data, "add", str(plain), "--origin", "1;2")
    assert code == 2 and "X,Y" in err
    code, _, err = run(data, "add", str(plain), "--format", "gif")
    assert code == 2
    code, out, _ = run(data, "add", str(plain), "--pixel-size", "1", "--origin", "0,50",
                       "--no-progress")
    assert code == 0, out
    assert sorted(p.name for p in (data / "tiles").iterdir()) == ["plain"]


def test_list_without_project(tmp_path: Path) -> None:
    code, _, err = run(tmp_path / "nothing", "list")
    assert code == 1 and "no rovermap project" in err


@pytest.mark.slow
def test_ctrl_c_leaves_nothing(tmp_path: Path) -> None:
    """SIGINT in the middle of a real build: exit 130, no pyramid.json, no temporaries."""
    noise = np.random.default_rng(0).integers(0, 255, (1, 4096, 4096), dtype=np.uint8)
    src = R.write_geotiff(tmp_path / "noise.tif", noise)
    data = tmp_path / "data"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from rovermap.cli import main; main()", "--data", str(data),
         "basemap", "add", str(src), "--quality", "95"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tiles = data / "tiles"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if tiles.exists() and any(is_temp_name(p.name) for p in tiles.glob("*/*")):
            break
        time.sleep(0.02)
    time.sleep(0.3)
    assert proc.poll() is None, "the build finished before it could be interrupted"
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert list(tiles.iterdir()) == []
    assert not (tiles / "noise" / "pyramid.json").exists()


def test_replace_rebuilds_under_the_same_id(tmp_path: Path) -> None:
    data = tmp_path / "data"
    src = R.write_geotiff(tmp_path / "ESP_1.tif", R.texture(100, 80, 1), res=0.5)
    assert run(data, "add", str(src), "--no-progress")[0] == 0
    (before,) = (p.name for p in (data / "tiles" / "esp_1").iterdir())
    code, out, _ = run(data, "add", str(src), "--replace", "--format", "png", "--no-progress")
    assert code == 0 and "rebuilt image layer 'esp_1'" in out and "png tiles" in out
    (after,) = (p.name for p in (data / "tiles" / "esp_1").iterdir())
    assert after != before and f"esp_1/{after}" in out
    code, out, _ = run(data, "list")
    assert len(out.splitlines()) == 2  # header + one layer, no esp_1-2
