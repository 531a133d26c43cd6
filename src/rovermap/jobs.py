"""Batches of independent per-location jobs, here or on Dask (``navcam add``, ``localize``).

One mechanism for both: with ``workers <= 0`` and no ``scheduler`` the jobs run one after the
other in this process; otherwise on a Dask cluster, a local one of ``workers`` processes (one
thread each) or the one at ``scheduler``. Results are handed back as each job finishes, so an
interrupted batch keeps what it made (the callers store each result at once: resumable).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Hashable, Sequence
from functools import partial
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

__all__ = ["Progress", "run_jobs"]

T = TypeVar("T", bound=Hashable)


class Progress(Protocol):
    """What :func:`run_jobs` needs of a progress bar (a ``tqdm``)."""

    def update(self, n: float | None = 1) -> bool | None: ...


def _client(scheduler: str | None, workers: int) -> tuple[Client, LocalCluster | None]:
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_jobs(fn: Callable[..., Any], jobs: Sequence[tuple[T, tuple[Any, ...], dict[str, Any]]],
             collect: Callable[[T, Callable[[], Any]], None], *, name: Callable[[T], str],
             scheduler: str | None, workers: int, bar: Progress) -> None:
    """Run ``fn(*args, **kwargs)`` for each ``(tag, args, kwargs)`` of ``jobs``.

    ``collect(tag, get)`` is called as each job finishes (in completion order on Dask), where
    ``get()`` returns the job's result or raises its error; ``bar`` advances by one per job.
    ``name(tag)`` names the Dask task (made unique by the job's index).
    """
    if workers <= 0 and not scheduler:
        for tag, args, kwargs in jobs:
            collect(tag, partial(fn, *args, **kwargs))
            bar.update(1)
        return
    from distributed import as_completed

    client, cluster = _client(scheduler, max(1, workers))
    try:
        futs = {client.submit(fn, *args, **kwargs, pure=False, key=f"{name(tag)}-{i}"): tag
                for i, (tag, args, kwargs) in enumerate(jobs)}
        for fut in as_completed(futs):
            collect(futs[fut], fut.result)
            fut.release()
            bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
