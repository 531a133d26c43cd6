"""Tests for rovermap.build: atomic files and folders, and recovery after kill -9.

The kill tests run the real ``rovermap basemap add`` in a subprocess and kill it with SIGKILL
at several points: while tiling, after the rename but before the registration
(``ROVERMAP_TEST_PAUSE_AT=renamed``) and after the registration but before the clean-up
(``registered``).  Whatever the point, no half-built pyramid is visible, and after the next
command nothing is left over.
"""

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

from rovermap.build import (
    PENDING,
    atomic_dir,
    atomic_file,
    is_temp_name,
    leftovers,
    parse_temp_name,
    pid_alive,
    recover,
    sweep,
    temp_sibling,
)
from rovermap.cli import main
from rovermap.project import Project

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parent / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)


def dead_pid() -> int:
    """A pid that is not running (a finished child's)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    assert not pid_alive(p.pid)
    return p.pid


# -- atomic files and folders ------------------------------------------------------------------
def test_atomic_file_replaces_or_leaves_nothing(tmp_path: Path) -> None:
    f = tmp_path / "sub" / "out.npz"
    with atomic_file(f) as tmp:
        assert tmp.parent == f.parent and tmp.suffix == ".npz" and is_temp_name(tmp.name)
        np.savez(tmp, a=np.arange(3))
    assert np.load(f)["a"].tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="boom"), atomic_file(f) as tmp:
        tmp.write_text("half")
        raise ValueError("boom")
    assert np.load(f)["a"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in f.parent.iterdir()) == ["out.npz"]
    with pytest.raises(FileNotFoundError, match="nothing was written"), atomic_file(f):
        pass
    assert sorted(p.name for p in f.parent.iterdir()) == ["out.npz"]


def test_atomic_dir_swaps_whole_folders(tmp_path: Path) -> None:
    d = tmp_path / "tiles" / "a"
    with atomic_dir(d) as tmp:
        (tmp / "0").mkdir()
        (tmp / "0" / "x").write_text("1")
    with pytest.raises(KeyboardInterrupt), atomic_dir(d) as tmp:
        (tmp / "y").write_text("2")
        raise KeyboardInterrupt
    assert [p.name for p in d.iterdir()] == ["0"]
    with atomic_dir(d) as tmp:
        (tmp / "y").write_text("2")
    assert [p.name for p in d.iterdir()] == ["y"]
    assert [p.name for p in d.parent.iterdir()] == ["a"]


def test_sigterm_inside_atomic_dir_cleans_up(tmp_path: Path) -> None:
    flag = tmp_path / "started"
    code = (
        "import sys, time\nfrom pathlib import Path\nfrom rovermap.build import atomic_dir\n"
        f"with atomic_dir(Path({str(tmp_path / 'out')!r})) as tmp:\n"
        "    (tmp / 'part').write_text('x')\n"
        f"    Path({str(flag)!r}).write_text('1')\n"
        "    time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 30
    while not flag.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGTERM)
    proc.communicate(timeout=30)
    assert proc.returncode != 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["started"]


def test_temp_names_and_sweep(tmp_path: Path) -> None:
    live = temp_sibling(tmp_path / "a")
    live.mkdir()
    gone = tmp_path / f".a.rmtmp-{dead_pid()}-0123abcd"
    gone.mkdir()
    legacy = tmp_path / f".kswap.tmp-{dead_pid()}-beef"  # made by the code before this module
    legacy.mkdir()
    nested = tmp_path / f"..mosaic-1.build-{dead_pid()}-ab12cd.tmp-{dead_pid()}-0011aabb"
    nested.mkdir()
    (tmp_path / "keep").mkdir()
    assert parse_temp_name(gone.name) == ("a", "rmtmp", int(gone.name.split("-")[1]))
    assert {lo.path for lo in leftovers(tmp_path)} == {gone, legacy, nested}
    assert set(sweep(tmp_path)) == {gone, legacy, nested}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "keep"])


# -- kill -9 of a real `rovermap basemap add` -----------------------------------------------------
def _start(data: Path, src: Path, *extra: str, pause: str | None = None,
           flag: Path | None = None) -> subprocess.Popen[str]:
    env = dict(os.environ)
    if pause is not None:
        env["ROVERMAP_TEST_PAUSE_AT"] = pause
        env["ROVERMAP_TEST_PAUSE_FILE"] = str(flag)
    return subprocess.Popen(
        [sys.executable, "-m", "rovermap", "--data", str(data), "basemap", "add", str(src),
         "--no-progress", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env)


def _wait_for(cond: object, proc: subprocess.Popen[str], what: str) -> None:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if callable(cond) and cond():
            return
        if proc.poll() is not None:
            _, err = proc.communicate()
            raise AssertionError(f"the build ended before {what}: {err}")
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def _kill9(proc: subprocess.Popen[str]) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL


def _cli(data: Path, *args: str) -> tuple[int, str]:
    res = CliRunner().invoke(main, ["--data", str(data), *args])
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.output


def _visible_pyramids(data: Path) -> list[Path]:
    """pyramid.json files a tile URL could reach (not in a temporary folder)."""
    return [p for p in (data / "tiles").glob("*/*/pyramid.json")
            if not any(is_temp_name(part) for part in p.relative_to(data).parts)]


def _everything(data: Path) -> list[str]:
    """Every entry in the tiles folder two and three levels down, but the tile levels."""
    tiles = data / "tiles"
    return sorted(p.relative_to(data).as_posix()
                  for p in [*tiles.glob("*"), *tiles.glob("*/*"), *tiles.glob("*/*/*")]
                  if not p.name.isdigit() and len(p.relative_to(tiles).parts) >= 2)


def _only(layer: str, build: str) -> list[str]:
    return [f"tiles/{layer}/{build}", f"tiles/{layer}/{build}/pyramid.json"]


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    d = tmp_path_factory.mktemp("images")
    small = R.write_geotiff(d / "small.tif", R.texture(300, 200, 1), res=0.5)
    other = R.write_geotiff(d / "other.tif", R.texture(300, 200, 3), res=0.5)
    noise = np.random.default_rng(0).integers(0, 255, (1, 3072, 3072), dtype=np.uint8)
    big = R.write_geotiff(d / "big.tif", noise, res=0.5)
    return small, other, big


def test_kill9_while_tiling_leaves_nothing(tmp_path: Path,
                                           images: tuple[Path, Path, Path]) -> None:
    data = tmp_path / "data"
    proc = _start(data, images[2], "--quality", "95")
    tiles = data / "tiles"
    _wait_for(lambda: any(is_temp_name(p.name) for p in tiles.glob("*/*")), proc,
              "its temporary folder appeared")
    time.sleep(0.2)
    _kill9(proc)
    assert _visible_pyramids(data) == []
    assert [p.name for p in tiles.glob("*/*")] != []          # the leak the next command fixes
    code, out = _cli(data, "check")
    assert code == 1 and "would remove" in out and "killed build" in out
    code, out = _cli(data, "basemap", "list")
    assert code == 0 and "no basemap layers" in out
    assert list(tiles.iterdir()) == []
    assert _cli(data, "check")[0] == 0


@pytest.mark.slow
@pytest.mark.parametrize("point", ["renamed", "registered"])
def test_kill9_between_rename_and_register_is_adopted(
        tmp_path: Path, images: tuple[Path, Path, Path], point: str) -> None:
    data = tmp_path / "data"
    flag = tmp_path / "paused"
    proc = _start(data, images[0], "--name", "kswap", pause=point, flag=flag)
    _wait_for(flag.exists, proc, f"it paused at {point!r}")
    _kill9(proc)
    (folder,) = (data / "tiles" / "kswap").iterdir()
    assert (folder / "pyramid.json").exists() and (folder / PENDING).exists()
    listed = [lay["id"] for lay in Project(data, recover=False).layers()]
    assert listed == ([] if point == "renamed" else ["kswap"])
    code, out = _cli(data, "check")
    if point == "renamed":
        assert code == 1 and "would adopt" in out and "never registered" in out
    code, out = _cli(data, "basemap", "list")        # opening the project recovers
    assert code == 0 and out.splitlines()[1].startswith("kswap ")
    p = Project(data)
    lay = p.layer("kswap")
    assert lay["info"]["build"] == folder.name and lay["source"] == str(images[0])
    assert p.site is not None
    assert _everything(data) == _only("kswap", folder.name)
    assert _cli(data, "check")[0] == 0
    # a re-run makes no kswap-2, and the layer can be removed
    code, out = _cli(data, "basemap", "remove", "kswap")
    assert code == 0 and list((data / "tiles").iterdir()) == []


@pytest.mark.slow
def test_kill9_during_replace_keeps_the_old_build(tmp_path: Path,
                                                  images: tuple[Path, Path, Path]) -> None:
    data = tmp_path / "data"
    small, other, big = images
    assert _cli(data, "basemap", "add", str(small), "--name", "base", "--no-progress")[0] == 0
    old = Project(data).layer("base")["info"]["build"]
    # killed while tiling the replacement: the old build stays registered and served
    proc = _start(data, big, "--name", "base", "--replace")
    _wait_for(lambda: any(is_temp_name(p.name) for p in (data / "tiles" / "base").iterdir()),
              proc, "its temporary folder appeared")
    _kill9(proc)
    assert Project(data).layer("base")["info"]["build"] == old
    assert _everything(data) == _only("base", old)
    # killed after the rename: the next command adopts the new build, drops the old one
    flag = tmp_path / "paused"
    proc = _start(data, other, "--name", "base", "--replace", pause="renamed", flag=flag)
    _wait_for(flag.exists, proc, "it paused after the rename")
    _kill9(proc)
    assert Project(data, recover=False).layer("base")["info"]["build"] == old
    found = recover(Project(data, recover=False))
    assert [f.action for f in found] == ["adopt"]
    lay = Project(data).layer("base")
    new = lay["info"]["build"]
    assert new != old and lay["info"]["bands"] == 4 and len(Project(data).layers()) == 1
    assert _everything(data) == _only("base", new)


def test_unregistered_and_superseded_builds_are_removed(tmp_path: Path,
                                                        images: tuple[Path, Path, Path]) -> None:
    data = tmp_path / "data"
    assert _cli(data, "basemap", "add", str(images[0]), "--name", "base", "--no-progress")[0] == 0
    build = Project(data).layer("base")["info"]["build"]
    tiles = data / "tiles"
    # a superseded build (no marker), a build whose marker names a dead process but whose
    # pyramid.json is missing (incomplete), and an unlisted layer folder of old code
    (tiles / "base" / "b000000000000").mkdir()
    inc = tiles / "base" / "bzzzzzzzzzzzz"
    inc.mkdir()
    (inc / PENDING).write_text(json.dumps({"pid": dead_pid(),
                                           "action": {"type": "layer", "id": "base"}}))
    (tiles / "kswap" / "0").mkdir(parents=True)
    (tiles / "kswap" / "pyramid.json").write_text("{}")
    code, out = _cli(data, "check", "--json")
    assert code == 1
    got = {Path(f["path"]).relative_to(data).as_posix(): f["action"] for f in json.loads(out)}
    assert got == {"tiles/base/b000000000000": "remove", "tiles/base/bzzzzzzzzzzzz": "remove",
                   "tiles/kswap": "remove"}
    code, out = _cli(data, "check", "--repair")
    assert code == 0 and "removed" in out
    assert _everything(data) == _only("base", build)


# -- kill -9 of a real `rovermap navcam add` ------------------------------------------------------
def _cloud(path: Path, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-14.0, 14.0, (100_000, 2))
    pts = np.column_stack([xy, rng.normal(0.0, 0.01, len(xy))]).astype(np.float32)
    np.savez(path, points=pts, intensity=rng.integers(0, 255, len(xy)).astype(np.uint8))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("point", ["tiling", "registered"])
def test_kill9_of_navcam_add_leaks_nothing(tmp_path: Path, point: str) -> None:
    from tests.conftest import make_project

    data = tmp_path / "site"
    make_project(data).close()
    cloud = _cloud(tmp_path / "c.npz", 0)
    flag = tmp_path / "paused"
    env = dict(os.environ)
    if point == "registered":
        env |= {"ROVERMAP_TEST_PAUSE_AT": point, "ROVERMAP_TEST_PAUSE_FILE": str(flag)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rovermap", "--data", str(data), "navcam", "add", str(cloud),
         "--location", "1:9", "--workers", "0", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    tiles = data / "tiles"
    if point == "registered":
        _wait_for(flag.exists, proc, "it paused after registering")
    else:
        _wait_for(lambda: any(is_temp_name(p.name) for p in tiles.glob("*/*")), proc,
                  "its temporary folder appeared")
    _kill9(proc)
    assert _visible_pyramids(data) == ([] if point == "tiling" else
                                       list(tiles.glob("mosaic-9/*/pyramid.json")))
    p = Project(data)                                   # the next command opens the project
    ms = p.mosaics()
    if point == "tiling":
        assert ms == [] and list(tiles.iterdir()) == []
    else:
        (m,) = ms
        assert _everything(data) == _only("mosaic-9", m["info"]["build"])
    assert not [q for q in data.rglob("*") if is_temp_name(q.name)]
    assert recover(Project(data, recover=False), repair=False) == []


def test_early_writeback_syncs_while_the_block_runs(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import rovermap.build as build

    calls: list[Path] = []

    def fake(root: Path) -> bool:
        calls.append(root)
        return True

    monkeypatch.setattr(build, "_syncfs", fake)
    with build.early_writeback(tmp_path, every=0.01):
        deadline = time.monotonic() + 5.0
        while len(calls) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert len(calls) >= 2 and set(calls) == {tmp_path}
    time.sleep(0.05)
    n = len(calls)
    time.sleep(0.05)
    assert len(calls) == n  # stopped with the block
    (tmp_path / "gone").mkdir()
    monkeypatch.setattr(build, "_syncfs", lambda root: False)  # no syncfs: the thread ends
    with build.early_writeback(tmp_path / "gone", every=0.01):
        time.sleep(0.03)
