"""Where a sweep's cells run: in this process, a local process pool (the default), or Dask.

Each engine maps a module-level function over tasks and yields (position, answer) as answers come,
in any order; the sweep orders its rows itself, so every engine gives the same results. An answer
that never came (a worker lost more often than Dask retries it, a pool whose process died) is yielded
as `Lost`, and the sweep records that cell as failed (a resumed sweep runs it again).

Dask: `local` starts a LocalCluster on loopback (one single-threaded worker process per core, or
--workers); `tcp://HOST:PORT` submits to a running scheduler (`dask scheduler`, `dask worker ...` on
each machine, every worker with this project installed at the same version). Dask reruns a task whose
worker died on another worker, so a killed worker costs time, not cells.
"""
from __future__ import annotations

import logging
import multiprocessing
import os
import secrets
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass


@dataclass(frozen=True)
class Lost:
    why: str


class EngineError(RuntimeError):
    """The engine could not start (no scheduler at the address, ...): one line, naming it."""


def cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class SerialEngine:
    name = "serial"
    workers = 1

    def map(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, object]]:
        for i, item in enumerate(items):
            yield i, fn(item)

    def close(self) -> None:
        pass


class PoolEngine:
    """A process pool of `workers` processes (forked: they start with this process's imports)."""

    name = "pool"

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))

    def map(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, object]]:
        futures = {self.pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for f in as_completed(futures):
                exc = f.exception()
                yield futures[f], (Lost(f"{type(exc).__name__}: {exc}") if exc else f.result())
        finally:
            for f in futures:
                f.cancel()

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine:
    name = "dask"

    def __init__(self, address: str | None, workers: int):
        from distributed import Client, LocalCluster

        self.cluster = None
        try:
            if address is None:  # its scheduler's HTTP server too on a free loopback port: no fixed port, no other address
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
                self.client = Client(self.cluster, timeout="30s")
            else:
                self.client = Client(address, timeout="30s")
        except (OSError, TimeoutError) as exc:
            if self.cluster is not None:
                self.cluster.close()
            raise EngineError(f"no Dask scheduler at {address or 'the local cluster'}: {exc}") from None
        self.address = self.client.scheduler.address
        self.workers = len(self.client.scheduler_info(n_workers=-1)["workers"]) if address else workers
        self.name = "dask local" if address is None else f"dask {address}"

    def map(self, fn: Callable, items: Sequence) -> Iterator[tuple[int, object]]:
        from distributed import as_completed as dask_completed

        token = secrets.token_hex(4)  # keys unique to this submission: another client may share the scheduler
        keys = [f"hil-{fn.__name__}-{token}-{i}" for i in range(len(items))]
        futures = self.client.map(fn, list(items), key=keys, pure=False)
        position = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in dask_completed(futures):
                if f.status == "finished":
                    yield position[f.key], f.result()
                else:
                    exc = f.exception()
                    yield position[f.key], Lost(f"{type(exc).__name__}: {exc}")
                f.release()
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_engine(cluster: str | None, workers: int | None) -> SerialEngine | PoolEngine | DaskEngine:
    """None: the local pool over every core (serial for one worker); 'local'; or a scheduler's tcp:// address."""
    if workers is not None and workers < 1:
        raise EngineError(f"--workers {workers}: expected >= 1")
    if cluster is None:
        n = workers or cores()
        return SerialEngine() if n == 1 else PoolEngine(n)
    if cluster == "local":
        return DaskEngine(None, workers or cores())
    if not cluster.startswith(("tcp://", "tls://")):
        raise EngineError(f"--cluster {cluster!r}: expected 'local' or a scheduler address tcp://HOST:PORT")
    if workers is not None:
        raise EngineError("--workers applies to the local pool and --cluster local; a scheduler has its own workers")
    return DaskEngine(cluster, 0)
