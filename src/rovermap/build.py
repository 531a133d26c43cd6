"""Atomic publication of files and folders: the one place temp names, fsync and renames live.

Everything rovermap publishes (tile pyramids, mosaic folders, exports, caches) is written into
a temporary sibling of its destination and renamed into place at the end (git's object store,
SQLite's journal), so a reader sees the old thing or the new thing, never half of one:

* :func:`atomic_file` / :func:`atomic_dir` yield a temporary path in the destination's folder;
  on success the data is fsynced, ``os.replace``d onto the destination and the folder fsynced;
  on an exception, Ctrl-C or SIGTERM the temporary is removed and the destination untouched.
* Temporary names are ``.<name>.rmtmp-<pid>-<random>`` (and ``.<name>.rmold-<pid>-<random>``
  for a folder being replaced), so a later process can tell a live build from a dead one
  (:func:`pid_alive`) and :func:`sweep` / :func:`recover` remove what kill -9 left.

Layer builds (``DATA/tiles/<layer>/<build>/``, :mod:`rovermap.layers`) are published in two
steps, rename then register, with a *pending marker* bridging them: the builder writes
``pending.json`` (its pid and how to register the build) into the temporary folder, the rename
publishes folder and marker together, the registration (a database row naming the build)
follows, and :func:`settle` then deletes the marker and the layer's older builds.  When a
project is opened :func:`recover` finishes or undoes what a killed build left:

* temporaries of dead processes (``.*.rmtmp-<pid>-*``, ``.*.rmold-<pid>-*`` and the older
  ``.*.tmp-<pid>-*`` / ``.*.build-<pid>-*`` names) are removed;
* a build folder with a marker whose process is gone is **adopted** (registered as the marker
  says, then settled) when its ``pyramid.json`` is complete and names the marker's build (and,
  for a Navcam mosaic, its ``product.json`` names that build too); otherwise it is removed;
* a build folder of a registered layer that is not the registered build and has no live
  marker is a superseded build: removed;
* a layer folder the database does not know that holds no live build is removed (the
  registration never happened; the tiles are not reachable from any listed layer).

:func:`recover` with ``repair=False`` only reports (``rovermap check``).
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import re
import shutil
import signal
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .project import Project

__all__ = [
    "PENDING",
    "Finding",
    "InterruptGuard",
    "Leftover",
    "atomic_dir",
    "atomic_file",
    "early_writeback",
    "is_temp_name",
    "leftovers",
    "parse_temp_name",
    "pause_at",
    "pending_marker",
    "pid_alive",
    "recover",
    "remove_aside",
    "settle",
    "swap_into_place",
    "sweep",
    "temp_sibling",
]

TEMP_TAG = "rmtmp"
"""Tag of a temporary being built."""
OLD_TAG = "rmold"
"""Tag of a replaced folder on its way to deletion."""
_TEMP_RE = re.compile(
    rf"^\.(?P<name>.+)\.(?P<tag>{TEMP_TAG}|{OLD_TAG})-(?P<pid>\d+)-[0-9a-f]{{8}}(?:\.[^.]*)?$")
_LEGACY_RE = re.compile(r"^\.(?P<name>.+)\.(?P<tag>tmp|old|build)-(?P<pid>\d+)-[0-9a-f]+$")
"""Temporaries named by rovermap before this module (pyramid ``tmp``/``old``, mosaic ``build``)."""


def temp_sibling(dest: Path, tag: str = TEMP_TAG) -> Path:
    """A fresh temporary name next to ``dest`` carrying this process's pid (and ``dest``'s
    suffix, so drivers that choose a format by extension still do).

    Examples
    --------
    >>> p = temp_sibling(Path("/data/tiles/gale.tif"))
    >>> p.parent.as_posix(), p.name.startswith(f".gale.tif.rmtmp-{os.getpid()}-"), p.suffix
    ('/data/tiles', True, '.tif')
    >>> parse_temp_name(p.name)[0], parse_temp_name("gale") is None
    ('gale.tif', True)
    """
    return dest.parent / f".{dest.name}.{tag}-{os.getpid()}-{os.urandom(4).hex()}{dest.suffix}"


def parse_temp_name(name: str) -> tuple[str, str, int] | None:
    """``(destination name, tag, pid)`` of a temporary name, or None if it is not one.

    Examples
    --------
    >>> parse_temp_name(".gale.rmold-42-0123abcd"), parse_temp_name(".img.tmp-7-ab")
    (('gale', 'rmold', 42), ('img', 'tmp', 7))
    """
    m = _TEMP_RE.match(name) or _LEGACY_RE.match(name)
    if m is None:
        return None
    return m.group("name"), m.group("tag"), int(m.group("pid"))


def is_temp_name(name: str) -> bool:
    """True for a name made by :func:`temp_sibling` (any pid, any tag)."""
    return parse_temp_name(name) is not None


def pid_alive(pid: int) -> bool:
    """True when a process with this pid exists (signal 0 succeeds or is merely refused)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


def _fsync_path(p: Path) -> None:
    """fsync a file or a folder (best effort where the platform refuses folders)."""
    flags = os.O_RDONLY | (os.O_DIRECTORY if p.is_dir() and hasattr(os, "O_DIRECTORY") else 0)
    try:
        fd = os.open(p, flags)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def _syncfs(root: Path) -> bool:
    """Flush the whole file system holding ``root`` in one call (Linux ``syncfs``)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.syncfs
    except (OSError, AttributeError):
        return False
    fd = os.open(root, os.O_RDONLY)
    try:
        return bool(fn(fd) == 0)
    finally:
        os.close(fd)


@contextlib.contextmanager
def early_writeback(root: Path, every: float = 1.0) -> Iterator[None]:
    """While the block runs, start writing what is already written to disk: a background
    thread calls ``syncfs`` on ``root``'s file system every ``every`` seconds.

    A build's data are dirty in the page cache until :func:`_fsync_tree` at the end (this
    machine's ``dirty_expire`` is minutes), so the final ``syncfs`` used to write them all,
    and everything other processes had left dirty, after the build: seconds of wall time at a
    gigapixel, many more beside a big writer.  Flushed while the build computes, the final
    ``syncfs`` finds little left; durability is unchanged (that final call still makes the
    build durable before it is published).  The thread costs no CPU to speak of; it is not
    joined (an in-flight ``syncfs`` finishes on its own), and it stops at the first error.
    """
    stop = threading.Event()

    def _run() -> None:
        with contextlib.suppress(OSError):
            while not stop.wait(every) and _syncfs(root):
                pass

    threading.Thread(target=_run, name="rovermap-writeback", daemon=True).start()
    try:
        yield
    finally:
        stop.set()


def _fsync_tree(root: Path) -> None:
    """Make a folder's files durable: one ``syncfs`` where there is one (a pyramid has
    thousands of tiles and per-file fsync costs ~ms each), else fsync every file and folder."""
    if _syncfs(root):
        return
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            _fsync_path(Path(dirpath) / f)
        _fsync_path(Path(dirpath))


class InterruptGuard:
    """Turns SIGINT/SIGTERM into a flag while native code (libvips) runs, re-raised after.

    While libvips evaluates, Python's handlers cannot raise; this handler sets ``interrupted``,
    which a progress callback checks to kill the pipeline, and :meth:`reraise` then raises
    :class:`KeyboardInterrupt`.  SIGTERM is treated like Ctrl-C so ``kill`` cleans up too.
    Only installed in the main thread (signals cannot be handled elsewhere).
    """

    def __init__(self) -> None:
        self.interrupted = False
        self.error: BaseException | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> InterruptGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.interrupted = True

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def reraise(self) -> None:
        """Raise what the callback caught, or KeyboardInterrupt after a signal."""
        if self.error is not None:
            raise self.error
        if self.interrupted:
            raise KeyboardInterrupt


class _TermAsInterrupt:
    """SIGTERM raises KeyboardInterrupt in the main thread while a temporary exists."""

    def __init__(self) -> None:
        self._old: Any = None
        self._installed = False

    def __enter__(self) -> None:
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old = signal.signal(signal.SIGTERM, self._handler)
            self._installed = True

    @staticmethod
    def _handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            signal.signal(signal.SIGTERM, self._old)


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and ``os.replace`` it onto
    ``path`` (then fsync the folder); on any exception (Ctrl-C, SIGTERM) remove it.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> with atomic_file(d / "a.txt") as tmp:
    ...     _ = tmp.write_text("hello")
    >>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('hello', ['a.txt'])
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(path)
    try:
        with _TermAsInterrupt():
            yield tmp
            if not tmp.exists():
                raise FileNotFoundError(f"{path}: nothing was written to its temporary {tmp}")
            _fsync_path(tmp)
            os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise
    _fsync_path(path.parent)


@contextlib.contextmanager
def atomic_dir(dest: Path) -> Iterator[Path]:
    """Yield a new empty temporary folder beside ``dest``; on success fsync its files and
    rename it onto ``dest`` (an existing ``dest`` is first renamed aside and then deleted, so
    ``dest`` is always the old or the new folder); on any exception remove the temporary.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> with atomic_dir(d / "out") as tmp:
    ...     _ = (tmp / "f").write_text("1")
    >>> with atomic_dir(d / "out") as tmp:
    ...     _ = (tmp / "g").write_text("2")
    >>> sorted(p.name for p in (d / "out").iterdir()), sorted(p.name for p in d.iterdir())
    (['g'], ['out'])
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(dest)
    tmp.mkdir()
    try:
        with _TermAsInterrupt():
            yield tmp
            _fsync_tree(tmp)
            swap_into_place(tmp, dest)
    except BaseException:
        _remove(tmp)
        raise
    _fsync_path(dest.parent)


def swap_into_place(tmp: Path, dest: Path) -> None:
    """Rename folder ``tmp`` onto ``dest``, moving an existing ``dest`` aside and deleting it."""
    if dest.exists():
        old = temp_sibling(dest, OLD_TAG)
        os.rename(dest, old)
        try:
            os.rename(tmp, dest)
        except BaseException:
            os.rename(old, dest)
            raise
        _remove(old)
    else:
        os.rename(tmp, dest)


def remove_aside(path: Path) -> None:
    """Delete a file or folder by first renaming it to a temporary name (atomic disappearance)."""
    if not path.exists():
        return
    old = temp_sibling(path, OLD_TAG)
    os.rename(path, old)
    _remove(old)


class Leftover:
    """A temporary of a build whose process is gone."""

    __slots__ = ("path", "pid", "tag", "target")

    def __init__(self, path: Path, target: str, tag: str, pid: int) -> None:
        self.path, self.target, self.tag, self.pid = path, target, tag, pid

    def __repr__(self) -> str:
        return f"Leftover({str(self.path)!r}, pid={self.pid})"


def leftovers(folder: Path, *, recursive: bool = False) -> list[Leftover]:
    """Temporaries in ``folder`` (and below with ``recursive``) whose pid no longer runs."""
    out: list[Leftover] = []
    folder = Path(folder)
    if not folder.is_dir():
        return out
    stack = [folder]
    while stack:
        d = stack.pop()
        try:
            entries = list(os.scandir(d))
        except OSError:
            continue
        for e in entries:
            got = parse_temp_name(e.name)
            if got is not None:
                if got[2] != os.getpid() and not pid_alive(got[2]):
                    out.append(Leftover(Path(e.path), *got))
            elif recursive and e.is_dir(follow_symlinks=False):
                stack.append(Path(e.path))
    return sorted(out, key=lambda lo: str(lo.path))


def sweep(folder: Path, *, recursive: bool = False) -> list[Path]:
    """Remove the temporaries of dead builds in ``folder``; return what was removed."""
    gone = []
    for lo in leftovers(folder, recursive=recursive):
        _remove(lo.path)
        gone.append(lo.path)
    return gone


# -- layer builds: pending markers and recovery ------------------------------------------------
PENDING = "pending.json"
"""The marker a layer build carries between its rename into place and its registration."""


def pending_marker(action: Mapping[str, Any]) -> dict[str, Any]:
    """The content of :data:`PENDING` for a build registered by ``action`` (a dict with
    ``type`` ``"layer"`` (``id, name, kind, source, site``) or ``"mosaic"`` (``point,
    layer_id, dem_path, product``)), naming this process.

    Only the writer's pid counts: a Dask worker that built a mosaic may be gone before its
    client registers it, and then :func:`recover` in another process registers it the same
    way (an upsert), which is harmless."""
    return {"pid": os.getpid(), "action": dict(action)}


def settle(layer_folder: Path, build: str) -> None:
    """After ``build`` of a layer is registered: delete its marker and every other build
    (and pre-build pyramid files) in ``layer_folder`` that no live process is writing."""
    from .layers import LEGACY_BUILD

    folder = Path(layer_folder)
    if build != LEGACY_BUILD:
        with contextlib.suppress(FileNotFoundError):
            (folder / build / PENDING).unlink()
    if not folder.is_dir():
        return
    for e in list(os.scandir(folder)):
        if e.name == build or _live_entry(Path(e.path)):
            continue
        if build == LEGACY_BUILD and not _is_build_folder(Path(e.path)):
            continue  # the legacy pyramid's own files
        _remove_aside_quiet(Path(e.path))


def _remove_aside_quiet(p: Path) -> None:
    with contextlib.suppress(OSError):
        remove_aside(p) if p.is_dir() else p.unlink()


def _read_json(p: Path) -> dict[str, Any] | None:
    try:
        got = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    return got if isinstance(got, dict) else None


def _marker_alive(m: Mapping[str, Any]) -> bool:
    pid = m.get("pid")
    return isinstance(pid, int) and pid > 1 and (pid == os.getpid() or pid_alive(pid))


def _live_entry(p: Path) -> bool:
    """A temporary of a live process, or a build folder whose marker's process lives."""
    got = parse_temp_name(p.name)
    if got is not None:
        return got[2] == os.getpid() or pid_alive(got[2])
    m = _read_json(p / PENDING) if p.is_dir() else None
    return m is not None and _marker_alive(m)


def _is_build_folder(p: Path) -> bool:
    from .layers import LEGACY_BUILD, is_build_id

    return p.is_dir() and p.name != LEGACY_BUILD and is_build_id(p.name)


@dataclass(frozen=True)
class Finding:
    """One thing :func:`recover` found: ``what`` it is, ``action`` taken (or to take)."""

    path: Path
    what: str
    action: str  # "remove" | "adopt"
    done: bool

    def __str__(self) -> str:
        verb = {"remove": "removed" if self.done else "would remove",
                "adopt": "adopted" if self.done else "would adopt"}[self.action]
        return f"{verb} {self.path}: {self.what}"


def _busy(folder: Path, swept: bool) -> bool:
    """A layer folder a build may be starting in: it holds a live temporary, or it is empty,
    was made in the last minute and held no dead temporary (a builder creates the folder,
    then its temporary inside)."""
    import time

    names = os.listdir(folder)
    if any(parse_temp_name(n) is not None for n in names):
        return True
    return not names and not swept and time.time() - folder.stat().st_mtime < 60


def _complete(folder: Path, build: str) -> dict[str, Any] | None:
    """pyramid.json of a complete build folder (it names ``build``), else None."""
    info = _read_json(folder / "pyramid.json")
    if info is None or info.get("build") != build:
        return None
    if not all(k in info for k in ("tile_size", "max_zoom", "ext", "extent")):
        return None
    return info


def _adoptable(project: Project, folder: Path, build: str, marker: Mapping[str, Any]
               ) -> tuple[dict[str, Any], dict[str, Any]] | None:
    info = _complete(folder, build)
    action = marker.get("action")
    if info is None or not isinstance(action, dict):
        return None
    if action.get("type") == "mosaic":
        prod = _read_json(project.root / str(action.get("product", "")))
        if prod is None or (prod.get("info") or {}).get("build") != build:
            return None
    elif action.get("type") != "layer":
        return None
    return info, action


def _register(project: Project, info: dict[str, Any], action: Mapping[str, Any]) -> None:
    if action["type"] == "mosaic":
        project.add_mosaic(int(action["point"]), str(action["layer_id"]),
                           str(action["dem_path"]), info)
        return
    if action.get("site") is not None and project.site is None:
        from .body import SiteFrame

        project.set_site(SiteFrame.from_dict(action["site"]))
    project.add_layer(str(action["id"]), str(action["name"]), str(action["kind"]), info=info,
                      source=action.get("source"))


def recover(project: Project, *, repair: bool = True) -> list[Finding]:
    """Finish or undo what killed builds left in ``project`` (see the module docstring);
    return what was found (and, with ``repair``, done).  Safe while other processes build:
    anything a live process owns is left alone."""
    from .errors import RovermapError
    from .layers import Layer

    out: list[Finding] = []

    def note(path: Path, what: str, action: str = "remove") -> bool:
        out.append(Finding(path, what, action, repair))
        return repair

    for folder in (project.root, project.imports_dir, project.navcam_dir):
        for lo in leftovers(folder):
            if note(lo.path, f"temporary of a killed process ({lo.pid})"):
                _remove(lo.path)
    if project.navcam_dir.is_dir():
        for e in os.scandir(project.navcam_dir):
            if e.is_dir(follow_symlinks=False):
                for lo in leftovers(Path(e.path)):
                    if note(lo.path, f"temporary of a killed process ({lo.pid})"):
                        _remove(lo.path)
    tiles = project.tiles_dir
    if not tiles.is_dir():
        return out
    for lo in leftovers(tiles):
        if note(lo.path, f"temporary of a killed build ({lo.pid})"):
            _remove(lo.path)
    registered: dict[str, Layer] = {}
    odd: set[str] = set()  # layers whose info names no valid build: left alone
    rows = [*project.layers(),
            *({"id": m["layer_id"], "info": m["info"], "kind": "mosaic"}
              for m in project.mosaics())]
    for row in rows:
        try:
            registered.setdefault(str(row["id"]), Layer.from_row(row))
        except RovermapError:
            odd.add(str(row["id"]))
    for e in sorted(os.scandir(tiles), key=lambda e: e.name):
        if not e.is_dir() or parse_temp_name(e.name) is not None or e.name in odd:
            continue
        folder = Path(e.path)
        lay = registered.get(e.name)
        swept = False
        for lo in leftovers(folder):
            swept = True
            if note(lo.path, f"temporary of a killed build ({lo.pid})"):
                _remove(lo.path)
        adopted: str | None = None
        live = False
        for b in sorted((p for p in folder.iterdir() if _is_build_folder(p)),
                        key=lambda p: p.name, reverse=True):  # newest build first
            if lay is not None and b.name == lay.build:
                continue
            marker = _read_json(b / PENDING)
            if marker is not None and _marker_alive(marker):
                live = True
                continue
            got = _adoptable(project, b, b.name, marker) if marker is not None else None
            if got is not None and adopted is None:
                if note(b, "complete build that was never registered", "adopt"):
                    _register(project, *got)
                    adopted = b.name
                continue
            what = ("superseded build" if lay is not None and marker is None
                    else "incomplete or unregistered build")
            if note(b, what):
                remove_aside(b)
        if adopted is not None:
            settle(folder, adopted)
        elif lay is not None and (folder / lay.build / PENDING).exists() and repair:
            settle(folder, lay.build)  # registered, killed before its marker was removed
        elif lay is None and not live and not _busy(folder, swept):
            if not any(folder.iterdir()):
                if repair:
                    with contextlib.suppress(OSError):
                        folder.rmdir()
            elif note(folder, "tiles of a layer the project does not list"):
                remove_aside(folder)
    return out


def pause_at(point: str) -> None:
    """Test hook: with ``ROVERMAP_TEST_PAUSE_AT=<point>``, create the file named by
    ``ROVERMAP_TEST_PAUSE_FILE`` (if set) and sleep until the process is killed.

    Points: ``renamed`` (a build is in place, not yet registered), ``registered`` (registered,
    its marker and older builds not yet removed).  Does nothing when the variable is unset.
    """
    if os.environ.get("ROVERMAP_TEST_PAUSE_AT") != point:
        return
    import time

    flag = os.environ.get("ROVERMAP_TEST_PAUSE_FILE")
    if flag:
        Path(flag).write_text(str(os.getpid()))
    while True:
        time.sleep(0.05)
