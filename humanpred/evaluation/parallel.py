"""Where the per-window work of an experiment runs: this process, joblib worker processes, or a Dask cluster.

An :class:`Executor` is opened around a run (``with Executor(jobs, scheduler):``) and is then the one the
experiment runner uses (:func:`current`). ``scheduler`` is None (local: in this process for ``jobs=1``, else
``jobs`` joblib worker processes), ``"local"`` (a Dask LocalCluster of ``jobs`` single-threaded worker
processes bound to 127.0.0.1, its HTTP server and dashboard too, shut down when the run ends), or the address
of a running ``dask scheduler`` (``tcp://host:8786``). Dask is imported only when a scheduler is given.

Every task runs with single-threaded BLAS (threadpoolctl), in whatever process it lands, so that a window's
prediction has the same bits wherever it was computed; the shared object of :meth:`Executor.map` (a fitted
predictor: the GP and its training windows) is scattered to the Dask workers once, not sent with each task;
a task whose worker dies is rerun elsewhere, one that raises is retried ``retries`` times. On Dask the items
go in batches (:func:`batch_size`: about four tasks a worker thread), which changes no result: each item is
computed alone.
"""

from __future__ import annotations

import contextvars
import logging
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from humanpred.errors import InputError, MissingDependencyError

DASK_INSTALL = 'pip install "humanpred[dask]"'
_CURRENT: contextvars.ContextVar[Executor | None] = contextvars.ContextVar("humanpred_executor", default=None)


def check_scheduler(scheduler: str | None) -> str | None:
    """None, ``"local"`` or a scheduler address (``tcp://host:port``, ``host:port``); raises InputError otherwise."""
    if scheduler is None:
        return None
    text = str(scheduler).strip()
    if text == "local" or (":" in text and text.rsplit(":", 1)[1].isdigit()):
        return text
    raise InputError(f"--scheduler must be 'local' or a Dask scheduler address such as tcp://10.0.0.5:8786, "
                     f"got {scheduler!r}")


def _single_threaded(func: Callable[..., Any], shared: Any, *args: Any) -> Any:
    """``func(shared, *args)`` with BLAS (and OpenMP) limited to one thread: the same bits in every worker."""
    with threadpool_limits(limits=1):
        return func(shared, *args)


class Executor:
    """Runs tasks ``func(shared, *item)`` in order: in this process, in joblib processes, or on Dask.

    Args:
        jobs: worker processes (local), or the LocalCluster's workers with ``scheduler="local"``.
        scheduler: None, ``"local"`` or a Dask scheduler address (see the module docstring).
        retries: Dask retries of a task that raised (a task whose worker died is rerun anyway).
        connect_timeout_s: how long to try to reach a scheduler address (seconds).
    """

    def __init__(self, jobs: int = 1, scheduler: str | None = None, retries: int = 2,
                 connect_timeout_s: float = 30.0) -> None:
        if int(jobs) != jobs or jobs < 1:
            raise InputError(f"jobs must be a positive integer, got {jobs!r}")
        self.jobs, self.scheduler, self.retries = int(jobs), check_scheduler(scheduler), int(retries)
        self.connect_timeout_s = float(connect_timeout_s)
        self.client: Any = None
        self.cluster: Any = None
        self._token: contextvars.Token[Executor | None] | None = None

    def describe(self) -> dict[str, Any]:
        """What ran the work, for the results' ``config["scheduler"]`` entry."""
        if self.scheduler is None:
            return {"backend": "local", "jobs": self.jobs}
        workers = len(self.client.scheduler_info().get("workers", {})) if self.client is not None else None
        return {"backend": "dask", "scheduler": self.scheduler, "workers": workers}

    # ---- lifetime -------------------------------------------------------------------------------------
    def __enter__(self) -> Executor:
        if self.scheduler is not None:
            self._connect()
        self._token = _CURRENT.set(self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._token is not None:
            _CURRENT.reset(self._token)
            self._token = None
        self.close()

    def close(self) -> None:
        """Disconnect from the scheduler and shut down a cluster this executor started (idempotent)."""
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def _connect(self) -> None:
        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise MissingDependencyError(f"--scheduler needs Dask's distributed scheduler: {DASK_INSTALL}") from None
        if self.scheduler == "local":
            # every socket on 127.0.0.1 (Dask's default dashboard binds every interface); one thread a worker.
            # MALLOC_TRIM_THRESHOLD_ unset: the nanny's 65536 also fixes glibc's mmap threshold at 128 KiB, so
            # every larger array of a solve would be a fresh mmap (slower SQP, benchmarks/scheduler_workers.py).
            # The workers' statistical profiler (a thread taking the GIL every 10 ms, for the dashboard) is off.
            with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                                  "distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                            silence_logs=logging.WARNING)
            self.client = Client(self.cluster, set_as_default=False)
            return
        try:
            self.client = Client(self.scheduler, set_as_default=False, timeout=self.connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {self.scheduler} ({exc}); start one with "
                             "`dask scheduler` and workers with `dask worker ADDRESS`, or use --scheduler local") \
                from None

    # ---- work ----------------------------------------------------------------------------------------
    def map(self, func: Callable[..., Any], shared: Any, items: Sequence[tuple[Any, ...]], desc: str = "",
            progress: bool = False) -> list[Any]:
        """``[func(shared, *item) for item in items]``, computed where this executor runs work.

        ``func`` must be a module-level function (it is pickled); ``shared`` is sent once per worker.
        """
        return list(self.imap(func, shared, items, desc, progress))

    def imap(self, func: Callable[..., Any], shared: Any, items: Sequence[tuple[Any, ...]], desc: str = "",
             progress: bool = False) -> Iterator[Any]:
        """:meth:`map` as a generator: each result in the order of ``items`` as soon as it and those before it
        are done (e.g. to save a sweep's results after every fold)."""
        with tqdm(total=len(items), desc=desc, leave=False, disable=not progress) as bar:
            for result in self._run(func, shared, items):
                yield result
                bar.update()

    def _run(self, func: Callable[..., Any], shared: Any, items: Sequence[tuple[Any, ...]]) -> Iterator[Any]:
        if self.scheduler is None and (self.jobs == 1 or len(items) < 2):
            yield from (_single_threaded(func, shared, *item) for item in items)
            return
        if self.scheduler is None:
            from joblib import Parallel, delayed

            tasks = (delayed(_single_threaded)(func, shared, *item) for item in items)
            yield from Parallel(n_jobs=self.jobs, return_as="generator")(tasks)
            return
        yield from self._run_dask(func, shared, items)

    def _run_dask(self, func: Callable[..., Any], shared: Any, items: Sequence[tuple[Any, ...]]) -> Iterator[Any]:
        """The items in batches of :func:`batch_size`, one Dask task a batch, ``shared`` broadcast once.

        Submitted with the Dask client itself, not joblib's Dask backend: joblib runs everything in the calling
        process when the cluster has one thread in all (its ``n_jobs == 1`` shortcut), and its batching
        depends on timings. A batch's results do not depend on the batch: each item is computed alone.
        """
        if self.client is None:
            raise InputError("the Dask executor is closed; use it inside `with Executor(...)`")
        if not items:
            return
        size = batch_size(len(items), max(1, sum(self.client.ncores().values())))
        [data] = self.client.scatter([shared], broadcast=True, hash=False)
        futures = [self.client.submit(_run_batch, func, data, list(items[i:i + size]), pure=False,
                                      retries=self.retries) for i in range(0, len(items), size)]
        try:
            for future in futures:
                yield from future.result()
        finally:  # done, failed or interrupted (Ctrl-C): nothing of this call is left running on the cluster
            self.client.cancel([*futures, data])


def batch_size(n_items: int, n_threads: int, tasks_per_thread: int = 4) -> int:
    """Items per Dask task: about ``tasks_per_thread`` tasks for each worker thread (load balance) and no more
    (each task costs the scheduler a few milliseconds; a window of SQP: benchmarks/results/trajopt_speed.json)."""
    return max(1, -(-n_items // (tasks_per_thread * max(1, n_threads))))


def _run_batch(func: Callable[..., Any], shared: Any, items: Sequence[tuple[Any, ...]]) -> list[Any]:
    """``[func(shared, *item) for item in items]`` with single-threaded BLAS (one Dask task)."""
    with threadpool_limits(limits=1):
        return [func(shared, *item) for item in items]


def active() -> Executor | None:
    """The executor of the run in progress (``with Executor(...)``), if any."""
    return _CURRENT.get()


def current() -> Executor:
    """The executor of the run in progress, or one that computes in this process."""
    return _CURRENT.get() or Executor()
