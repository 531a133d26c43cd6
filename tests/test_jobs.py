"""rovermap.jobs.run_jobs: the one batch runner of navcam add and localize, here and on Dask."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest

from rovermap.jobs import run_jobs


class Bar:
    def __init__(self) -> None:
        self.n = 0

    def update(self, n: float | None = 1) -> None:
        self.n += int(n or 0)


@pytest.mark.parametrize("workers", [0, 1])
def test_every_job_is_collected_once_with_its_result_or_error(workers: int) -> None:
    got: dict[int, Any] = {}

    def collect(tag: int, get: Callable[[], Any]) -> None:
        try:
            got[tag] = get()
        except ValueError as exc:  # math.sqrt(-1): the job's own error reaches the collector
            got[tag] = type(exc).__name__

    bar = Bar()
    jobs = [(i, (float(v),), {}) for i, v in enumerate([4, 9, -1, 16])]
    run_jobs(math.sqrt, jobs, collect, name=lambda t: f"sqrt-{t}", scheduler=None,
             workers=workers, bar=bar)
    assert got == {0: 2.0, 1: 3.0, 2: "ValueError", 3: 4.0}
    assert bar.n == 4
