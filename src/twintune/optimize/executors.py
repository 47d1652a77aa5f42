"""Where batches of candidates are evaluated; never what they evaluate to.

Every executor takes a batch cost function ``f(X) -> (n,)`` and an (n, d) batch and returns the
n costs in order. Work leaves the process in chunks of candidates (default: one chunk per
worker), and the cost function itself is shipped once per worker, not once per task, so a
cluster pays little overhead per simulation. A deterministic cost function gives the same
costs on every executor, so the result of a run for a given seed does not depend on where it ran.

- ``LocalExecutor``: in this process (the twin's batch kernel already uses all cores);
- ``ProcessExecutor``: a local process pool;
- ``DaskExecutor``: a ``dask.distributed`` cluster by scheduler address, or a ``LocalCluster``
  started for you;
- ``RayExecutor``: a Ray cluster (optional extra ``ray``).
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "Executor",
    "LocalExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "RayExecutor",
    "make_executor",
    "EXECUTORS",
]

BatchFun = Callable[[np.ndarray], np.ndarray]


def _chunks(X: np.ndarray, n_chunks: int, chunk_size: int | None) -> list[np.ndarray]:
    n = X.shape[0]
    size = chunk_size if chunk_size else max(1, math.ceil(n / max(1, n_chunks)))
    return [X[i : i + size] for i in range(0, n, size)]


def _join(parts: list) -> np.ndarray:
    """The chunks' results in order: costs (n,) or rows of several values (n, k)."""
    arrays = [np.asarray(p, dtype=float) for p in parts]
    return np.concatenate([a.reshape(-1) if a.ndim <= 1 else a for a in arrays], axis=0)


def _limit_threads(threads: int | None) -> None:
    """Keep one worker from using every core when several share a machine."""
    if threads is None:
        return
    try:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    except ImportError:  # pragma: no cover - numba is a dependency
        pass


class Executor(ABC):
    """Evaluates batches. Use as a context manager, or call ``close()``."""

    name = ""

    @abstractmethod
    def evaluate(self, fun: BatchFun, X: np.ndarray) -> np.ndarray:
        """The costs of the rows of X, in order."""

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release workers, pools or cluster connections."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LocalExecutor(Executor):
    """Evaluate in this process, the whole batch in one call."""

    name = "local"

    def evaluate(self, fun: BatchFun, X: np.ndarray) -> np.ndarray:
        return np.asarray(fun(X))


# --- worker-side state for the process pool: the function is sent once per worker ----------
_WORKER_FUN: BatchFun | None = None


def _init_worker(fun: BatchFun, threads: int | None) -> None:
    global _WORKER_FUN
    _WORKER_FUN = fun
    _limit_threads(threads)


def _eval_in_worker(X: np.ndarray) -> np.ndarray:
    assert _WORKER_FUN is not None
    return np.asarray(_WORKER_FUN(X))


class ProcessExecutor(Executor):
    """A local process pool (``concurrent.futures``), one chunk of candidates per task.

    Parameters: ``workers`` (default: the number of cores), ``chunk_size`` (default: the
    batch split evenly over the workers), ``threads_per_worker`` (numba threads per worker,
    default 1 so that the workers do not oversubscribe the cores).
    """

    name = "processes"

    def __init__(
        self,
        workers: int | None = None,
        *,
        chunk_size: int | None = None,
        threads_per_worker: int | None = 1,
    ) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.chunk_size = chunk_size
        self.threads_per_worker = threads_per_worker
        self._pool = None
        self._fun: BatchFun | None = None

    def _pool_for(self, fun: BatchFun):
        if self._pool is None or self._fun is not fun:
            self.close()
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            # spawn: a fresh interpreter per worker, safe with the threads numba and dask use
            ctx = mp.get_context("spawn")
            self._pool = ProcessPoolExecutor(
                self.workers,
                mp_context=ctx,
                initializer=_init_worker,
                initargs=(fun, self.threads_per_worker),
            )
            self._fun = fun
        return self._pool

    def evaluate(self, fun: BatchFun, X: np.ndarray) -> np.ndarray:
        pool = self._pool_for(fun)
        parts = list(pool.map(_eval_in_worker, _chunks(X, self.workers, self.chunk_size)))
        return _join(parts)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            self._fun = None


def _eval_chunk(fun: BatchFun, X: np.ndarray) -> np.ndarray:
    return np.asarray(fun(X), dtype=float)


class DaskExecutor(Executor):
    """A ``dask.distributed`` cluster.

    Parameters: ``address`` of a running scheduler (``tcp://host:8786``), or None to start a
    ``LocalCluster`` with ``workers`` single-threaded worker processes; or an existing
    ``client``. The cost function is scattered to every worker once; each task carries one
    chunk of candidates.
    """

    name = "dask"

    def __init__(
        self,
        address: str | None = None,
        *,
        workers: int | None = None,
        chunk_size: int | None = None,
        client: Any = None,
        threads_per_worker: int | None = 1,
    ) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ValueError(
                "the dask executor needs dask.distributed: pip install 'twintune[dask]'"
            ) from None
        self.chunk_size = chunk_size
        self.threads_per_worker = threads_per_worker
        self._cluster = None
        self._own_client = client is None
        if client is not None:
            self.client = client
        elif address:
            try:
                self.client = Client(address, timeout="10s")
            except OSError as exc:
                raise ValueError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        else:
            self._cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            self.client = Client(self._cluster)
        self._fun: BatchFun | None = None
        self._fun_future = None
        if threads_per_worker is not None:
            self.client.run(_limit_threads, threads_per_worker)

    @property
    def n_workers(self) -> int:
        return max(1, len(self.client.scheduler_info()["workers"]))

    def evaluate(self, fun: BatchFun, X: np.ndarray) -> np.ndarray:
        if self._fun is not fun:
            self._fun_future = self.client.scatter(fun, broadcast=True, hash=False)
            self._fun = fun
        chunks = _chunks(X, self.n_workers, self.chunk_size)
        futures = self.client.map(_eval_chunk, [self._fun_future] * len(chunks), chunks, pure=False)
        parts = self.client.gather(futures)
        return _join(parts)

    def close(self) -> None:
        if self._own_client and getattr(self, "client", None) is not None:
            self.client.close()
            self.client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


class RayExecutor(Executor):
    """A Ray cluster (``pip install 'twintune[ray]'``); ``address`` None starts a local one."""

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        *,
        chunk_size: int | None = None,
        workers: int | None = None,
    ) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError("the ray executor needs ray: pip install 'twintune[ray]'") from None
        self._ray = ray
        self._started = not ray.is_initialized()  # shut down on close only what we started
        if self._started:
            ray.init(
                address=address,
                num_cpus=None if address else workers,
                include_dashboard=False,
                log_to_driver=False,
            )
        self.chunk_size = chunk_size
        self._remote = ray.remote(_eval_chunk)
        self._fun: BatchFun | None = None
        self._fun_ref = None

    def evaluate(self, fun: BatchFun, X: np.ndarray) -> np.ndarray:
        ray = self._ray
        if self._fun is not fun:
            self._fun_ref = ray.put(fun)
            self._fun = fun
        n = max(1, int(ray.cluster_resources().get("CPU", 1)))
        refs = [self._remote.remote(self._fun_ref, c) for c in _chunks(X, n, self.chunk_size)]
        return _join(ray.get(refs))

    def close(self) -> None:
        self._fun_ref = None
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


EXECUTORS: dict[str, type[Executor]] = {
    "local": LocalExecutor,
    "processes": ProcessExecutor,
    "dask": DaskExecutor,
    "ray": RayExecutor,
}


def make_executor(spec: str | Executor | None = None, **kwargs: Any) -> Executor:
    """An executor by name ('local', 'processes', 'dask', 'ray'), or the one given."""
    if spec is None:
        spec = "local"
    if isinstance(spec, Executor):
        return spec
    if spec not in EXECUTORS:
        raise ValueError(
            f"executor must be one of {', '.join(repr(e) for e in EXECUTORS)}, got {spec!r}"
        )
    return EXECUTORS[spec](**kwargs)
