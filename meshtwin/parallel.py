"""Per-sample tasks on Dask distributed: a LocalCluster by default, or an existing cluster.

The one parallel path of meshtwin (synthetic generation, the benchmark's twin stage). A task is a
module-level function of picklable arguments whose result depends on nothing but them (a sample
is a pure function of its scenario and index), so any worker may run it, a task lost with a
killed worker is simply run again elsewhere, and the results equal the serial ones bit for bit.

Three ways to run, chosen by :class:`ClusterConfig`:

* ``workers=1`` (and no scheduler): in this process, without a cluster (no Dask at all);
* ``workers=N``: a ``LocalCluster`` of ``N`` single-threaded worker processes, started and closed
  by :func:`open_cluster` (its dashboard address is logged); the workers watch their parent and
  exit with it, even when it is killed;
* ``scheduler="tcp://host:8786"``: the cluster someone started with ``dask scheduler`` and
  ``dask worker tcp://host:8786`` (on any number of machines); nothing is started or stopped.

This module is the thin adapter around ``distributed``: no other meshtwin module imports Dask.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

__all__ = [
    "CONNECT_TIMEOUT_S",
    "Cluster",
    "ClusterConfig",
    "ClusterError",
    "default_workers",
    "open_cluster",
    "run_tasks",
    "single_threaded",
]

#: How long connecting to a ``--scheduler`` may take before the run fails [s].
CONNECT_TIMEOUT_S = 10.0

#: Times a task is re-run after the worker running it died (Dask's ``allowed-failures``).
ALLOWED_WORKER_DEATHS = 3


#: Peak resident memory of one worker process [GiB]: 0.69-0.71 GiB measured while generating
#: samples (docs/scaling.md), rounded up for the twin stage's meshes.
WORKER_MEMORY_GIB = 1.0

#: A LocalCluster runs at most this many worker processes per CPU core: each worker is a
#: single-threaded process, and more than a few per core only add start-up and memory.
MAX_WORKERS_PER_CORE = 4


def max_local_workers() -> int:
    """The most worker processes a LocalCluster may start on this machine: at most
    :data:`MAX_WORKERS_PER_CORE` per core, and no more than the available memory holds at
    :data:`WORKER_MEMORY_GIB` each (at least 1)."""
    cores = default_workers()
    limit = MAX_WORKERS_PER_CORE * cores
    try:
        import psutil

        fit = int(psutil.virtual_memory().available / 2**30 / WORKER_MEMORY_GIB)
        limit = min(limit, fit)
    except (ImportError, OSError):
        pass
    return max(1, limit)


#: Address schemes of a Dask scheduler (distributed's comm backends).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")


class ClusterError(ValueError):
    """The cluster could not be reached or started (a bad ``--scheduler``, no workers)."""


def default_workers() -> int:
    """Worker processes of a LocalCluster when none are asked for: the number of CPU cores."""
    return max(1, os.cpu_count() or 1)


@dataclasses.dataclass(frozen=True)
class ClusterConfig:
    """Where the tasks run.

    Attributes
    ----------
    workers : int or None
        Worker processes of the LocalCluster (default :func:`default_workers`); 1 runs every task
        in this process without a cluster. Ignored with ``scheduler``.
    scheduler : str or None
        Address of an existing Dask scheduler (``tcp://host:8786`` or ``host:8786``).
    gather : bool
        The workers return their output files' bytes and this process writes them (for workers
        that do not share the output folder's filesystem); otherwise the workers write.
    connect_timeout_s : float
        Limit on connecting to ``scheduler`` [s].
    """

    workers: int | None = None
    scheduler: str | None = None
    gather: bool = False
    connect_timeout_s: float = CONNECT_TIMEOUT_S

    def __post_init__(self) -> None:
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise ValueError(f"workers: expected an integer >= 1, got {w!r}")
        if w is not None and self.scheduler is None and w > max_local_workers():
            raise ValueError(
                f"workers: {w} worker processes do not fit this machine (at most "
                f"{max_local_workers()}: {MAX_WORKERS_PER_CORE} per core of {default_workers()}, "
                f"{WORKER_MEMORY_GIB:g} GiB each of the available memory); for more, start a "
                "cluster of machines and pass --scheduler"
            )
        if self.scheduler is not None:
            s = self.scheduler
            if not isinstance(s, str) or not s.strip() or any(c.isspace() for c in s):
                raise ValueError(
                    f"scheduler: expected an address such as tcp://host:8786, got {s!r}"
                )
            scheme, _, rest = _scheduler_address(s).partition("://")
            if scheme not in SCHEDULER_SCHEMES or not rest:
                raise ValueError(
                    f"scheduler: expected an address such as tcp://host:8786 (schemes "
                    f"{', '.join(SCHEDULER_SCHEMES)}), got {s!r}"
                )
        if not self.connect_timeout_s > 0:
            raise ValueError(
                f"connect_timeout_s: expected a positive number, got {self.connect_timeout_s!r}"
            )

    @property
    def num_workers(self) -> int:
        """Worker processes of the LocalCluster this config starts."""
        return self.workers if self.workers is not None else default_workers()

    @property
    def in_process(self) -> bool:
        """True when the tasks run in this process (one worker, no scheduler)."""
        return self.scheduler is None and self.num_workers == 1

    def describe(self) -> str:
        """One line for logs: where the tasks run."""
        if self.scheduler is not None:
            return f"the Dask cluster at {self.scheduler}"
        if self.in_process:
            return "in this process"
        return f"LocalCluster of {self.num_workers} worker processes"


def _scheduler_address(address: str) -> str:
    return address if "://" in address else f"tcp://{address}"


def _connect(address: str, timeout_s: float):
    from distributed import Client

    t0 = time.monotonic()
    try:
        client = Client(_scheduler_address(address), timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        waited = time.monotonic() - t0
        raise ClusterError(
            f"--scheduler {address}: could not reach a Dask scheduler there within "
            f"{waited:.0f} s ({type(err).__name__}: {str(err).splitlines()[0][:200]}); start one "
            f"with `dask scheduler` and workers with `dask worker {_scheduler_address(address)}`"
        ) from None
    if not client.scheduler_info().get("workers"):
        client.close()
        raise ClusterError(
            f"--scheduler {address}: the scheduler has no workers; start them with "
            f"`dask worker {_scheduler_address(address)}`"
        )
    return client


@dataclasses.dataclass(frozen=True, eq=False)
class Cluster:
    """An open cluster (from :func:`open_cluster`): where :func:`run_tasks` sends its tasks.

    Attributes
    ----------
    config : ClusterConfig
    client : distributed.Client or None
        None when the tasks run in this process.
    jit_threads : int or None
        Dr.Jit threads of each worker: the machine's cores shared among a LocalCluster's
        workers (one each with one worker per core), so they do not oversubscribe the cores;
        None (an existing cluster, or this process) leaves Dr.Jit's default, all cores.
    """

    config: ClusterConfig
    client: Any = None
    jit_threads: int | None = None

    @property
    def in_process(self) -> bool:
        """True when the tasks run in this process."""
        return self.client is None


@contextlib.contextmanager
def open_cluster(
    config: ClusterConfig | Cluster | None = None, log: Callable[[str], None] = print
) -> Iterator[Cluster]:
    """Open the cluster of a run; on leaving the block, close what was opened here.

    Leaving the block, normally or by an exception (Ctrl-C included), closes the client and,
    for a LocalCluster, stops its workers.

    Parameters
    ----------
    config : ClusterConfig or Cluster, optional
        What to open (default ``ClusterConfig()``: a LocalCluster of one worker per core); an
        already open :class:`Cluster` is passed through and left open.
    log : callable
        Receives the cluster's description and, for a LocalCluster, its dashboard address.

    Yields
    ------
    Cluster
    """
    if isinstance(config, Cluster):
        yield config
        return
    config = ClusterConfig() if config is None else config
    if not isinstance(config, ClusterConfig):
        raise ValueError(f"cluster: expected a ClusterConfig, got {type(config).__name__}")
    if config.in_process:
        yield Cluster(config)
        return
    import dask
    import distributed  # noqa: F401 (loads its config defaults before the set() below)

    # a task is pure: if its worker dies, it is run again on another one (never resumed half-done)
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_WORKER_DEATHS}):
        if config.scheduler is not None:
            client = _connect(config.scheduler, config.connect_timeout_s)
            log(f"dask: {config.describe()} ({_worker_count(client)} workers)")
            try:
                yield Cluster(config, client)
            finally:
                client.close()
            return
        from distributed import Client, LocalCluster

        cluster = LocalCluster(
            n_workers=config.num_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            # task errors reach the client as exceptions; the workers need not print them too
            silence_logs=logging.CRITICAL,
        )
        try:
            client = Client(cluster, set_as_default=False)
            try:
                client.register_plugin(_sigint_ignored())
                log(f"dask: {config.describe()}; dashboard {client.dashboard_link}")
                yield Cluster(config, client, max(1, default_workers() // config.num_workers))
            finally:
                client.close()
        finally:
            cluster.close()


def _ignore_sigint() -> None:
    """In a LocalCluster's worker process: ignore SIGINT. A Ctrl-C in a terminal reaches the
    whole process group; the main process alone handles it (it stops the cluster, and with
    it every worker), where each worker would otherwise print its own KeyboardInterrupt
    traceback. Only the main thread may set a handler; elsewhere nothing changes."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _sigint_ignored():
    """A worker plugin that runs :func:`_ignore_sigint` in every worker, those that a nanny
    restarts included (a plugin's ``setup`` runs on the worker's event loop, its main
    thread)."""
    from distributed import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        name = "meshtwin-ignore-sigint"

        def setup(self, worker) -> None:
            _ignore_sigint()

    return IgnoreSigint()


def _worker_count(client) -> int:
    return len(client.scheduler_info().get("workers", {}))


def single_threaded(func: Callable[..., Any], *args: Any, jit_threads: int | None = None) -> Any:
    """``func(*args)`` with the BLAS and OpenMP thread pools limited to one thread.

    Every task runs this way, in this process and on the workers alike (Dask's nanny starts its
    workers with one BLAS thread): a multi-threaded BLAS splits a matrix product differently and
    gives other last bits, so a sample would depend on where it ran. ``jit_threads`` also sets
    the threads of Dr.Jit (the ray tracer) in this process (None: leave them).
    """
    from threadpoolctl import threadpool_limits

    if jit_threads is not None:
        from meshtwin._sionna import set_jit_threads

        set_jit_threads(jit_threads)
    with threadpool_limits(limits=1):
        return func(*args)


def run_tasks(
    func: Callable[..., Any],
    items: Sequence[Any] | Iterable[Any],
    cluster: Cluster | None = None,
    *,
    args: tuple = (),
    progress: Callable[[int], None] | None = None,
    key: str = "task",
) -> Iterator[tuple[int, Any]]:
    """Run ``func(item, *args)`` for every item; yield ``(position, result)`` as each finishes.

    Parameters
    ----------
    func : callable
        A module-level function (workers import it by name).
    items : sequence
        One task per item.
    cluster : Cluster, optional
        From :func:`open_cluster`; None (or an in-process one) runs the tasks here, in order.
    args : tuple
        Further arguments of every task; sent to the cluster once (``client.scatter``), not per
        task.
    progress : callable, optional
        Called with 1 after each finished task.
    key : str
        Name of the tasks on the dashboard.

    Raises
    ------
    Exception
        The first task's exception, re-raised here with its own type and message; the tasks not
        yet finished are cancelled.
    """
    items = list(items)
    client = None if cluster is None else cluster.client
    if client is None:
        for pos, item in enumerate(items):
            result = single_threaded(func, item, *args)
            if progress:
                progress(1)
            yield pos, result
        return
    from distributed import as_completed

    # hash=False: a unique key per call (a key shared with a finished run may be being released);
    # each argument inside a list of one, or scatter would send a dict's or list's items apart
    shared = [client.scatter([a], broadcast=True, hash=False)[0] for a in args]
    run_id = uuid.uuid4().hex[:8]  # keys must be unique on a scheduler shared by several runs
    futures = client.map(
        single_threaded,
        [func] * len(items),
        items,
        *[[s] * len(items) for s in shared],
        pure=False,
        key=[f"{key}-{run_id}-{i}" for i in range(len(items))],
        jit_threads=cluster.jit_threads,
    )
    position = {f.key: i for i, f in enumerate(futures)}
    with client.as_current():
        done = as_completed(futures)
    try:
        for fut in done:
            result = fut.result()
            if progress:
                progress(1)
            yield position[fut.key], result
            fut.release()
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
