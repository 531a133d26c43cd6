"""The overlay plan of a map tile: which mosaic tiles to draw, back to front (paper, III.C).

:func:`plan_tile` is the pure pipeline: candidates from the footprint index
(:mod:`.index`), their masks from a mask source (:mod:`.cache`), fed top-most first to a
:class:`~.cull.CoverageCuller`; the tiles it keeps are returned in draw order (bottom first),
and a client draws exactly those.  Once compiled (:func:`warm_kernel`), the same loop runs as
machine code (:mod:`.kernel`: the same plans for a fifth to a tenth of the CPU time).

:class:`Overlay` holds the state of one project (index, masks, cached plans), and
:func:`overlay_plan` is the one function the server calls for ``GET /api/overlay?z=&x=&y=``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import subprocess
import sys
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from ..errors import InputError
from ..layers import Layer
from .cache import MaskStore, MosaicMasks, OverlayCache
from .cull import BoolArray, CoverageCuller, Placement
from .index import (
    _EPS,
    Bounds,
    MapGrid,
    MosaicIndex,
    PlacedMosaic,
    ZChoice,
    candidate_tiles,
)

if TYPE_CHECKING:
    from ..project import Project

T = TypeVar("T")
_log = logging.getLogger(__name__)
PlanEntry = tuple[int, int, int, int]
"""A mosaic tile to draw: (point, mz, mx, my)."""

DEFAULT_GRID = MapGrid()
DEFAULT_EROSION = 3
WITHOUT_CACHE = 4096
"""Plans kept for the location being dragged (:meth:`Overlay.plan` ``without``)."""
PLANS_AT_ONCE = max(1, int(os.environ.get("ROVERMAP_OVERLAY_PLANS_AT_ONCE", "1") or 1))
"""Uncached plans computed at the same time by one :class:`Overlay` (:meth:`Overlay.plan`),
and the threads of :meth:`Overlay.run`.  One: the compiled loop (:mod:`.kernel`) lets the
interpreter lock go, but it is under half of a plan's work; two threads planned
``benchmarks/team.py``'s 137 map tiles in 50-51 ms instead of 54-56 ms (in process, masks
loaded, load 0.6) for 20-25 % more CPU time, taken from a server's event loop, which runs
meanwhile anyway while the one thread is in the compiled loop."""


class MaskSource(Protocol):
    def tile(self, mosaic: PlacedMosaic, z: int, x: int, y: int
             ) -> tuple[BoolArray, BoolArray] | None: ...


@dataclass
class PlanStats:
    """Counters of one :func:`plan_tile` call."""

    candidates: int = 0
    """Mosaic tiles whose footprint meets the map tile."""
    with_data: int = 0
    """Candidates that exist and have any valid pixel (what a client without culling draws)."""
    fed: int = 0
    """Candidates whose masks were compared."""
    drawn: int = 0
    done_early: bool = False
    """The map tile was fully covered before the last candidate."""


def plan_tile(index: MosaicIndex, masks: MaskSource, map_tile_bounds: Bounds,
              map_resolution: float, *, z_choice: ZChoice = "finer",
              erosion: int = DEFAULT_EROSION, cull: bool = True, tile_size: int = 256,
              stats: PlanStats | None = None,
              hits: Sequence[PlacedMosaic] | None = None, hit_ids: np.ndarray | None = None,
              kernel: bool | None = None) -> list[PlanEntry]:
    """The mosaic tiles to draw in one map tile, bottom first (``hits``: what
    ``index.query(map_tile_bounds)`` answers, when the caller has asked it, and ``hit_ids``
    what ``index.query_ids`` does).

    Candidates are the level-``mz`` tiles (``mz`` by :func:`~.index.choose_level`) of every
    mosaic whose placed footprint meets the map tile.  Going top-most first, tile ``T`` with
    mask ``M_T`` (in map pixels) is drawn iff ``E_k(M_T \\ C)`` is non-empty, ``C`` the union of
    the masks drawn so far and ``E_k`` erosion by a ``k x k`` square (``k = erosion``); stop once
    ``C`` covers the map tile.  The drawn list is then reversed into draw order.  With
    ``cull=False``: every candidate with data, bottom first (the reference rendering).

    A source with ``for_mosaic`` (:class:`~.cache.MaskStore`) is culled by the compiled loop
    of :mod:`.kernel` once it is ready in this process (:func:`warm_kernel`; ``kernel=True``:
    compile it now if need be, ``False``: never; erosions up to 64), any other by the loop
    below (the reference of the kernel: both give the same plans,
    tests/overlay/test_kernel.py).

    Examples
    --------
    >>> info = {"extent": [0, 0, 4, 4], "resolution": 1.0, "max_zoom": 0, "tile_size": 4,
    ...         "width": 4, "height": 4}
    >>> full = np.ones((4, 4), bool)
    >>> class Full:
    ...     def tile(self, m, z, x, y): return full, full
    >>> idx = MosaicIndex([PlacedMosaic(p, f"m{p}", info, p, (0.0, 0.0)) for p in (1, 2, 3)])
    >>> plan_tile(idx, Full(), (0.0, 0.0, 4.0, 4.0), 1.0, tile_size=4)   # 3 is on top
    [(3, 0, 0, 0)]
    >>> plan_tile(idx, Full(), (0.0, 0.0, 4.0, 4.0), 1.0, tile_size=4, cull=False)
    [(1, 0, 0, 0), (2, 0, 0, 0), (3, 0, 0, 0)]
    """
    st = stats if stats is not None else PlanStats()
    if not cull:
        cands = list(candidate_tiles(index, map_tile_bounds, map_resolution, z_choice))
        st.candidates += len(cands)
        has = getattr(masks, "has_data", None) or (lambda *a: masks.tile(*a) is not None)
        out = [(m.point, mz, mx, my) for m, mz, mx, my in cands if has(m, mz, mx, my)]
        st.with_data += len(out)
        st.drawn += len(out)
        return out
    bx0, by0, bx1, by1 = map_tile_bounds
    if hits is None:
        hit_ids = index.query_ids(map_tile_bounds)
        hits = [index.mosaics[i] for i in hit_ids.tolist()]
    for_mosaic = getattr(masks, "for_mosaic", None)
    if for_mosaic is not None and erosion <= 64 and (
            _KERNEL_READY.is_set() if kernel is None else kernel and warm_kernel(force=True)):
        ids = hit_ids if hit_ids is not None else _ids_of(index, hits)
        if ids is not None:
            from .kernel import plan_hits
            return plan_hits(index, masks, map_tile_bounds, map_resolution, z_choice,
                             erosion, tile_size, hits, ids, stats)

    def tile_range(m: PlacedMosaic) -> tuple[int, float, float, float, int, int, int, int]:
        """mosaic_tile_range, inlined (the same operations on the same floats)."""
        mz, s, x0, y1, nx, ny = m.level(map_resolution, z_choice)
        return (mz, s, x0, y1, max(0, math.floor((bx0 - x0) / s + _EPS)),
                min(nx - 1, math.ceil((bx1 - x0) / s - _EPS) - 1),
                max(0, math.floor((y1 - by1) / s + _EPS)),
                min(ny - 1, math.ceil((y1 - by0) / s - _EPS) - 1))

    if stats is not None:  # counted over all mosaics; the plan itself may stop early
        for m in hits:
            r = tile_range(m)
            st.candidates += max(0, r[5] - r[4] + 1) * max(0, r[7] - r[6] + 1)
    culler = CoverageCuller((tile_size, tile_size), erosion)
    chosen: list[PlanEntry] = []
    mres = map_resolution
    span, uncovered, feed_masks = culler.span, culler.uncovered, culler.feed_masks_at
    for m in reversed(hits):
        if culler.is_done:
            st.done_early = True
            break
        mz, s, x0, y1, mx0, mx1, my0, my1 = tile_range(m)
        # mosaic_tile_bounds and placement_for, inlined likewise: per column (mx, col, size,
        # its pixel columns) and per row, from the same operations on the same floats
        cols = []
        for mx in range(mx1, mx0 - 1, -1):
            tx0 = round(x0 + mx * s, 9)
            col = (tx0 - bx0) / mres
            size = (round(x0 + (mx + 1) * s, 9) - tx0) / mres
            cols.append((mx, col, size, span(col, size, 1)[2]))
        got: Any = None  # this mosaic's masks, loaded at its first tile that is not hidden
        for my in range(my1, my0 - 1, -1):
            row = (by1 - round(y1 - my * s, 9)) / mres
            for mx, col, size, cs in cols:
                if culler.is_done:
                    st.done_early = True
                    break
                rect = span(row, size, 0)[2] & cs
                if not uncovered(rect):
                    continue  # culler.hidden: outside the map tile, or its window covered
                if for_mosaic is None:
                    t = masks.tile(m, mz, mx, my)
                    if t is None:
                        continue
                    st.fed += 1
                    drawn = culler.feed(t[0], Placement(col, row, size), t[1])
                else:
                    if got is None:
                        got = for_mosaic(m) or False
                    i = got.rows.get((mz, mx, my), -1) if got else -1
                    if i < 0:
                        continue
                    st.fed += 1
                    drawn = feed_masks(got, i, row, col, size, rect)
                if drawn:
                    chosen.append((m.point, mz, mx, my))
    chosen.reverse()
    st.drawn += len(chosen)
    return chosen


def _ids_of(index: MosaicIndex, hits: Sequence[PlacedMosaic]) -> np.ndarray | None:
    """The positions of ``hits`` in ``index.mosaics``; None when one is not there."""
    pos: dict[int, int] | None = index.derived.get("positions")
    if pos is None:
        pos = index.derived["positions"] = {id(m): k for k, m in enumerate(index.mosaics)}
    ids = [pos.get(id(m), -1) for m in hits]
    return None if -1 in ids else np.array(ids, dtype=np.intp)


_KERNEL_READY = threading.Event()
_KERNEL_LOCK = threading.Lock()
_WARMING: threading.Thread | None = None


def kernel_enabled() -> bool:
    """Whether plans may use :mod:`.kernel` (``$ROVERMAP_OVERLAY_KERNEL`` not ``0``)."""
    return os.environ.get("ROVERMAP_OVERLAY_KERNEL", "1") != "0"


def warm_kernel(force: bool = False) -> bool:
    """Make :mod:`.kernel` ready: numba compiles it, or loads it from its cache beside the
    module (``cache=True``), on a tiny plan, once per process; from then on
    :func:`plan_tile` uses it.  Returns whether it is ready; ``force``: even when
    :func:`kernel_enabled` says no.  Numba is imported only here (about 0.3 s), not with
    :mod:`rovermap.overlay`.  A server calls it through :func:`warm_kernel_soon`, so that
    requests never wait for a compilation: until it is done they take the Python loop."""
    if not (force or kernel_enabled()):
        return False
    if not _KERNEL_READY.is_set():
        with _KERNEL_LOCK:
            if not _KERNEL_READY.is_set():
                from .kernel import warm_up

                warm_up()
                _KERNEL_READY.set()
    return True


def warm_kernel_soon() -> threading.Event:
    """Start :func:`warm_kernel` in a background thread, once per process (unless
    ``$ROVERMAP_OVERLAY_KERNEL`` is ``0``); returns the event set once the kernel is ready
    (a server waits a little for it: loading it from numba's cache takes about 0.6 s, a
    first compilation about 7 s, which it does not wait for)."""
    global _WARMING
    with _KERNEL_LOCK:
        if _WARMING is None and kernel_enabled() and not _KERNEL_READY.is_set():
            def run() -> None:
                try:
                    from . import kernel

                    if not kernel.is_cached():
                        # compiling holds the interpreter lock for seconds at a time (LLVM):
                        # in a process of its own, which leaves numba's cache for this one
                        subprocess.run([sys.executable, "-c", "from rovermap.overlay.plan "
                                        "import warm_kernel; warm_kernel(force=True)"],
                                       stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL, timeout=300, check=False)
                    warm_kernel()
                except Exception:  # numba broken: plans keep the Python loop
                    _log.exception("overlay: the plan kernel failed to compile")

            _WARMING = threading.Thread(target=run, daemon=True, name="rovermap-kernel")
            _WARMING.start()
    return _KERNEL_READY


def _prepare_masks() -> Callable[[MosaicMasks], Any]:
    """What a preload makes ahead for each mosaic's masks: the kernel's words when it is on
    (:func:`~.kernel.prepare`), else, or when numba cannot be imported, the Python loop's
    bitsets (:meth:`~.cache.MosaicMasks.prepare_bits`)."""
    if kernel_enabled():
        try:
            from .kernel import prepare
        except Exception:  # numba missing or broken: warm_kernel_soon logs it
            return MosaicMasks.prepare_bits
        return prepare
    return MosaicMasks.prepare_bits


PositionsLike = Mapping[int, Sequence[float]] | np.ndarray | Sequence[Sequence[float]]


def _raw_positions(positions: PositionsLike, points: Sequence[int]) -> tuple[Any, ...]:
    """The positions of ``points`` as given (None where missing), cheap to compare."""
    if isinstance(positions, Mapping):
        get = positions.get
        return tuple(get(p) for p in points)
    a = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    ok = [0 <= p < len(a) for p in points]
    rows = a[[p if k else 0 for p, k in zip(points, ok, strict=True)]].tolist()
    return tuple(r if k else None for r, k in zip(rows, ok, strict=True))


def _position(p: Any) -> tuple[float, float] | None:
    if p is None:
        return None
    try:
        x, y = float(p[0]), float(p[1])
    except (TypeError, ValueError, IndexError) as e:
        raise InputError(f"overlay: a position must be (x, y) in site metres, not {p!r}") from e
    return (x, y) if math.isfinite(x) and math.isfinite(y) else None


class _Flight:
    """A plan being computed: whoever asks for the same one meanwhile waits for it."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.plan: list[PlanEntry] | None = None


class Overlay:
    """The dynamic overlay of one project: footprint index, mask store and plan cache.

    :meth:`update` takes the current mosaics (placed at their current positions) and
    invalidates exactly the cached plans they affect; :meth:`plan` answers one map tile.
    Thread-safe: one lock guards the index and the caches; plans are computed outside it.
    A server answers its plan requests in the overlay's own thread (:meth:`run`).
    """

    def __init__(self, tiles_dir: Path | None = None, *, grid: MapGrid = DEFAULT_GRID,
                 erosion: int = DEFAULT_EROSION, z_choice: ZChoice = "finer",
                 mask_factor: int = 1, masks: MaskSource | None = None,
                 cache_size: int = 200_000) -> None:
        self.tiles_dir = tiles_dir
        self.grid = grid
        self.erosion = erosion
        self.z_choice: ZChoice = z_choice
        self.store = MaskStore(factor=mask_factor)
        self.masks: MaskSource = masks if masks is not None else self.store
        self.cache = OverlayCache(grid, cache_size)
        self.index = MosaicIndex([])
        self.version: Any = None
        self._key: Any = None
        self._lock = threading.RLock()
        self._computing: dict[tuple[Any, ...], _Flight] = {}
        # Plans computed at once (the others queue here, first come first served): many at
        # once only share one interpreter lock, and each numpy call that lets it go waits up
        # to a switch interval to get it back, so 64 at once took 2-3x longer than in turn
        # (benchmarks/team.py, cold plans).
        self._compute = threading.Semaphore(PLANS_AT_ONCE)
        self._urls: dict[tuple[str, int], str] = {}
        self._executor: ThreadPoolExecutor | None = None
        self._fast: tuple[Any, Hashable] | None = None
        self._rows: list[dict[str, Any]] | None = None
        # (point, the index it was derived from, the index without it, its plans)
        self._without: tuple[int, MosaicIndex, MosaicIndex,
                             dict[tuple[int, int, int], Any]] | None = None

    def update(self, mosaics: Sequence[PlacedMosaic]) -> int:
        """Make ``mosaics`` the current set; returns the number of cached plans dropped."""
        with self._lock:
            old = self.index.by_point
            new = {m.point: m for m in mosaics}
            dropped = 0
            for p in old.keys() | new.keys():
                a, b = old.get(p), new.get(p)
                if a is not None and b is not None and a.signature == b.signature \
                        and a.bounds == b.bounds:
                    continue
                if a is not None and b is not None and a.pyramid_dir is not None \
                        and dict(a.info) != dict(b.info):
                    self.store.forget(a.pyramid_dir)
                dropped += self.cache.invalidate_mosaic(
                    p, None if a is None else a.bounds, None if b is None else b.bounds)
            self.index = MosaicIndex(mosaics)
            return dropped

    def signature(self, b: Bounds) -> tuple[Any, ...]:
        return tuple(m.signature for m in self.index.query(b))

    def plan(self, z: int, x: int, y: int, *, stats: PlanStats | None = None,
             without: int | None = None) -> tuple[list[PlanEntry], bool]:
        """The plan of map tile ``(z, x, y)`` and whether it came from the cache.

        ``without``: plan as if that location had no mosaic (the client draws a mosaic being
        dragged itself, half transparent on top, so what lay under it must show through).

        Plans are computed outside the lock, several at a time (masks load once each,
        :class:`~.cache.MaskStore`): a cached plan never waits for an uncached one, and the
        same plan asked for again while it is computed is computed once.  A plan is computed
        on the index current when it was asked for, and kept only if that index is still
        current when it is done.
        """
        b = self.grid.tile_bounds(z, x, y)
        key = (z, x, y)
        with self._lock:
            index = self.index
            drag = None
            if without is not None and without in index.by_point:
                drag = self._without_state(int(without))
                index = drag[2]
            ids = index.query_ids(b)
            hits = [index.mosaics[i] for i in ids.tolist()]
            sig = tuple(m.signature for m in hits)
            if drag is not None:
                got = drag[3].get(key)
                if got is not None and got[0] == sig:
                    return got[1], True
            else:
                cached = self.cache.get(key, sig)
                if cached is not None:
                    return cached, True
            # one computation per map tile and mosaics at a time: later askers wait for it
            flight = (key, sig, drag is not None)
            other = self._computing.get(flight)
            if other is None:
                mine = self._computing[flight] = _Flight()
        if other is not None:
            other.done.wait()
            if other.plan is not None:
                return other.plan, False
            return self.plan(z, x, y, stats=stats, without=without)  # it failed: try again
        try:
            with self._compute:
                plan = plan_tile(index, self.masks, b, self.grid.resolution(z),
                                 z_choice=self.z_choice, erosion=self.erosion,
                                 tile_size=self.grid.tile_size, stats=stats, hits=hits,
                                 hit_ids=ids)
            mine.plan = plan
            with self._lock:
                if drag is None:
                    if self.index is index:
                        self.cache.put(key, sig, plan)
                elif self._without is drag:
                    plans = drag[3]
                    if len(plans) >= WITHOUT_CACHE:
                        plans.pop(next(iter(plans)))
                    plans[key] = (sig, plan)
        finally:
            with self._lock:
                self._computing.pop(flight, None)
            mine.done.set()
        return plan, False

    async def run(self, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)`` (a request for a plan: reading the versions, :meth:`sync`,
        :meth:`plan`, the JSON) in this overlay's own thread (:data:`PLANS_AT_ONCE` of them),
        first come first served.

        A server's pool of threads would take up to 40 requests at once, which then share one
        interpreter lock: each thread letting it go (SQLite, numpy) waits up to a switch
        interval to get it back, so every request of a cold pass finished late.  In one
        thread they finish in the order they came, each as soon as its own work is done
        (``benchmarks/team.py``, cold plans: p99 about 2.5x lower over 64 connections)."""
        executor = self._executor
        if executor is None:
            with self._lock:
                executor = self._executor
                if executor is None:
                    executor = self._executor = ThreadPoolExecutor(
                        PLANS_AT_ONCE, thread_name_prefix="rovermap-overlay")
                    weakref.finalize(self, executor.shutdown, wait=False)
        return await asyncio.get_running_loop().run_in_executor(executor, fn, *args)

    def _without_state(self, point: int) -> tuple[int, MosaicIndex, MosaicIndex,
                                                  dict[tuple[int, int, int], Any]]:
        """The index without ``point`` and its plans (call with the lock held)."""
        if self._without is None or self._without[0] != point \
                or self._without[1] is not self.index:
            rest = MosaicIndex([m for m in self.index.mosaics if m.point != point])
            self._without = (point, self.index, rest, {})
        return self._without

    def tile_url(self, m: PlacedMosaic) -> str:
        """The tile URL template of mosaic ``m`` in its current build
        (:attr:`rovermap.layers.Layer.tile_url`), made once per layer and pyramid.json (it
        cost a sixth of a server's time under a cold pass of plans)."""
        key = (m.layer_id, m.signature[-1])
        url = self._urls.get(key)
        if url is None:
            if len(self._urls) > 4 * SERVICES_PER_PROJECT * 4096:
                self._urls.clear()
            url = self._urls[key] = _layer({"layer_id": m.layer_id, "info": m.info}).tile_url
        return url

    def preload(self, project: Project) -> threading.Thread | None:
        """Start the warm-up of a server: in a background thread returned here, the masks of
        ``project``'s mosaics (:meth:`MaskStore.preload`, with the kernel's words when it is
        on), then the plan kernel (:func:`warm_kernel_soon`: its own thread, once per
        process; masks first, as a first compilation holds the interpreter lock for seconds);
        None when ``$ROVERMAP_OVERLAY_PRELOAD`` is ``0`` (no masks: the kernel at once).
        The server answers meanwhile: plans take the Python loop until the kernel is ready,
        and a plan asked for before its masks are in loads them itself.

        ``benchmarks/team.py`` (cold plans) measures a fresh server with and without it."""
        if os.environ.get("ROVERMAP_OVERLAY_PRELOAD", "1") == "0":
            warm_kernel_soon()
            return None
        tiles = Path(project.tiles_dir)
        dirs = [_layer(r).folder(tiles) for r in project.mosaics()]

        def run() -> None:
            try:
                self.store.preload(dirs, _prepare_masks())
            finally:
                warm_kernel_soon()

        t = threading.Thread(target=run, daemon=True, name="rovermap-overlay-preload")
        t.start()
        return t

    def sync(self, project: Project, positions: PositionsLike | None, *,
             positions_key: Hashable | None = None, mosaics_version: int | None = None
             ) -> None:
        """Bring the state in line with ``project.mosaics()`` placed at ``positions``
        (point -> (x, y), or an (n, 2) array indexed by point; default: the reported
        traverse positions).

        ``positions_key``: a value that changes whenever ``positions`` do (a server's
        correction and traverse versions); with the same key and mosaics as last time nothing
        is compared.  ``mosaics_version``: the project's, when the caller has read it.
        """
        with self._lock:
            version = (project.get_meta("mosaics_version", 0) if mosaics_version is None
                       else mosaics_version)
            if positions_key is not None and self._rows is not None \
                    and self._fast == (version, positions_key):
                return
            self._fast = None
            if version != self.version or self._rows is None:
                self._rows = project.mosaics()
                self.version = version
            if positions is None:
                trav = project.traverse()
                positions = trav.xy if trav is not None else {}
            points = [int(r["point"]) for r in self._rows]
            key = (version, _raw_positions(positions, points))
            if key != self._key:
                placed = [
                    PlacedMosaic(p, str(r["layer_id"]), r["info"], int(r["draw_order"]), pos,
                                 _layer(r).folder(Path(project.tiles_dir)))
                    for p, r, pos in zip(points, self._rows, map(_position, key[1]),
                                         strict=True)
                    if pos is not None]
                self.update(placed)
                self._key = key
            if positions_key is not None:
                self._fast = (version, positions_key)


def _layer(row: Mapping[str, Any]) -> Layer:
    """The layer model of a ``mosaics`` row (its build gives the folder and the URLs)."""
    return Layer.from_row({"id": row["layer_id"], "kind": "mosaic", "info": row["info"]})


SERVICES_PER_PROJECT = 4
"""Overlays kept per project for distinct ``settings`` (least recently used dropped)."""


class OverlayServices:
    """The :class:`Overlay` of each open project, for callers that do not own one.

    A server owns its project's overlay (:class:`rovermap.server.app.SiteState` passes it to
    :func:`overlay_plan` as ``service``).  Library callers (tests, benchmarks) get one from
    here: held only as long as the project object lives (a closed and dropped project frees
    its masks and plans) and at most :data:`SERVICES_PER_PROJECT` per project, one per
    ``settings``, least recently used dropped.

    Examples
    --------
    >>> class P:
    ...     tiles_dir = "/nonexistent/tiles"
    >>> reg, p = OverlayServices(capacity=1), P()
    >>> a = reg.get(p)
    >>> reg.get(p) is a, len(reg)
    (True, 1)
    >>> b = reg.get(p, erosion=5); reg.get(p) is a, len(reg)   # a dropped for b
    (False, 1)
    >>> del p, a, b; import gc; _ = gc.collect(); len(reg)
    0
    """

    def __init__(self, capacity: int = SERVICES_PER_PROJECT) -> None:
        self.capacity = capacity
        self._by_project: weakref.WeakKeyDictionary[Project, OrderedDict[str, Overlay]] = \
            weakref.WeakKeyDictionary()
        self._lock = threading.Lock()

    def get(self, project: Project, **settings: Any) -> Overlay:
        """The overlay of ``project`` with ``settings`` (made on first use)."""
        key = json.dumps(settings, sort_keys=True, default=str)
        with self._lock:
            kept = self._by_project.get(project)
            if kept is None:
                kept = self._by_project[project] = OrderedDict()
            ov = kept.get(key)
            if ov is None:
                ov = kept[key] = Overlay(Path(project.tiles_dir), **settings)
                while len(kept) > self.capacity:
                    kept.popitem(last=False)
            kept.move_to_end(key)
            return ov

    def __len__(self) -> int:
        """Overlays kept, over every live project."""
        with self._lock:
            return sum(len(v) for v in self._by_project.values())


_SERVICES = OverlayServices()


def overlay_service(project: Project, **settings: Any) -> Overlay:
    """The :class:`Overlay` of a project for callers that do not own one (kept while the
    project object lives, :class:`OverlayServices`), so that masks and plans stay cached
    across calls."""
    return _SERVICES.get(project, **settings)


def overlay_plan(project: Project, z: int, x: int, y: int,
                 positions: PositionsLike | None = None, *, without: int | None = None,
                 service: Overlay | None = None, positions_key: Hashable | None = None,
                 mosaics_version: int | None = None, **settings: Any) -> dict[str, Any]:
    """``GET /api/overlay?z=&x=&y=``: the mosaic tiles to draw in map tile ``(z, x, y)`` of the
    overlay grid, bottom first.

    ``positions``: the locations' current corrected positions (point -> (x, y), or an (n, 2)
    array indexed by point); default the reported traverse.  ``without``: as if location
    ``without`` had no mosaic (:meth:`Overlay.plan`).  ``settings`` go to
    :class:`Overlay` (``grid``, ``erosion``, ``z_choice``, ``mask_factor``).  ``service``: the
    caller's own :class:`Overlay` of this project (a server's, made with its settings; then
    ``settings`` must be empty); default :func:`overlay_service`.  ``positions_key`` and
    ``mosaics_version``: :meth:`Overlay.sync`.

    Returns ``{z, x, y, bounds, resolution, grid, version, cached, tiles: [{point, layer, z,
    x, y, url}]}`` where ``url`` is the mosaic tile's URL in its current build
    (:func:`rovermap.layers.tile_url`).
    """
    if z < 0 or z > 40:
        raise InputError(f"overlay zoom {z} out of range 0..40")
    if service is not None and settings:
        raise TypeError("overlay_plan: pass settings to the Overlay given as service")
    ov = service if service is not None else overlay_service(project, **settings)
    ov.sync(project, positions, positions_key=positions_key, mosaics_version=mosaics_version)
    plan, cached = ov.plan(int(z), int(x), int(y), without=without)
    tiles = []
    for point, mz, mx, my in plan:
        m = ov.index.by_point[point]
        template = ov.tile_url(m)
        tiles.append({"point": point, "layer": m.layer_id, "z": mz, "x": mx, "y": my,
                      "url": template.format(z=mz, x=mx, y=my)})
    return {"z": z, "x": x, "y": y, "bounds": list(ov.grid.tile_bounds(z, x, y)),
            "resolution": ov.grid.resolution(z), "grid": ov.grid.to_dict(),
            "version": ov.version, "cached": cached, "without": without, "tiles": tiles}


__all__ = ["DEFAULT_GRID", "SERVICES_PER_PROJECT", "Overlay", "OverlayServices", "PlanEntry",
           "PlanStats", "overlay_plan", "overlay_service", "plan_tile"]
