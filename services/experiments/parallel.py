"""Where the tuning trials run: in process, on a local process pool, or on a Dask distributed
cluster. Each gives :data:`tdacm.experiments.tune.MapFn`: the costs of a batch in the batch's
order, so the study (which asks and tells in that order) is the same on every engine."""

from __future__ import annotations

import logging
import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any

from tdacm.experiments.tune import Candidate, MapFn, serial_map

log = logging.getLogger(__name__)


@contextmanager
def process_pool(workers: int) -> Iterator[MapFn]:
    """A local pool of ``workers`` processes (spawned: a clean interpreter each, no forked
    threads or locks of the parent); 1: in process."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1:
        yield serial_map
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:

        def pool_map(fn: Callable[[Candidate], float], items: Sequence[Candidate]) -> list[float]:
            return list(ex.map(fn, items))

        yield pool_map


@contextmanager
def dask_cluster(address: str) -> Iterator[MapFn]:
    """The Dask distributed scheduler at ``address`` (e.g. tcp://127.0.0.1:8786); its workers
    need tdacm installed. Needs the ``dask`` extra."""
    try:
        from distributed import Client
    except ImportError as e:  # pragma: no cover - the extra is in dev
        raise RuntimeError("--dask needs dask distributed: pip install 'tdacm[dask]'") from e
    client = Client(address, set_as_default=False)
    log.info("dask: %s, %d workers", address, len(client.scheduler_info()["workers"]))
    try:

        def dask_map(fn: Callable[[Candidate], float], items: Sequence[Candidate]) -> list[float]:
            # pure=False: two equal candidates are two trials, never one cached result
            futures = client.map(fn, list(items), pure=False)
            out: list[Any] = client.gather(futures)
            return [float(x) for x in out]

        yield dask_map
    finally:
        client.close()


@contextmanager
def engine(workers: int = 1, dask: str | None = None) -> Iterator[MapFn]:
    """Dask at ``dask`` if given, else a pool of ``workers``."""
    if dask:
        with dask_cluster(dask) as m:
            yield m
    else:
        with process_pool(workers) as m:
            yield m
