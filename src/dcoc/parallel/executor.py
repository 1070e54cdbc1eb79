"""Where independent work runs: in this process (:class:`LocalExecutor`, the default) or on a Dask cluster
(:class:`DaskExecutor`), chosen for a block of code by :func:`use_cluster`.

The solvers and the Monte Carlo ask :func:`current_executor` and call only :meth:`map`; a study's gain sweep is
``current_executor().map(solve, gains, operator=op)``. The same function runs in both places, so a cluster changes
where the work runs, never what it computes.
"""

from __future__ import annotations

import contextlib
from typing import Any, Callable, Iterable

__all__ = ["LocalExecutor", "DaskExecutor", "current_executor", "use_cluster", "task_copy"]


def task_copy(controller):
    """The controller a task of :meth:`DaskExecutor.map` should use: its own deep copy where the controller records
    its steps (has ``merge``, as the tree SMPCs), else the controller itself. ``common`` arguments are scattered
    once per worker, so tasks that run on the same worker share one object; each task returns its controller to be
    merged into the caller's, and a shared one would bring the records of every task on that worker back once per
    task (measured: an SMPC Monte Carlo whose two batches ran on one worker counted each step twice)."""
    import copy

    return copy.deepcopy(controller) if callable(getattr(controller, "merge", None)) else controller


class LocalExecutor:
    """Runs each task here, one after the other."""

    name = "local"

    @property
    def workers(self) -> list[str]:
        return ["local"]

    def map(self, fn: Callable, items: Iterable, *, tick=None, **common) -> list:
        """``[fn(item, **common) for item in items]``; ``tick`` (a progress bar) is advanced once per finished
        task."""
        out = []
        for item in items:
            out.append(fn(item, **common))
            if tick is not None:
                tick.update(1)
        return out


class DaskExecutor:
    """Runs each task on a worker of a ``dask.distributed`` cluster. ``common`` arguments (an operator, a problem)
    are sent to every worker once per :meth:`map` (``scatter(broadcast=True)``), not once per task; the results come
    back in the order of ``items``. An exception in a task is raised here; Ctrl-C cancels the tasks not yet done."""

    name = "dask"

    def __init__(self, client):
        self.client = client

    @property
    def workers(self) -> list[str]:
        """The workers' addresses, sorted (the order in which shards are placed)."""
        return sorted(self.client.scheduler_info()["workers"])

    def map(self, fn: Callable, items: Iterable, *, tick=None, **common) -> list:
        from distributed import as_completed

        items = list(items)
        # one future per argument (scatter would split a list or dict into one future per element)
        sent = {k: self.client.scatter([v], broadcast=True, hash=False)[0] for k, v in common.items()}
        futures = [self.client.submit(fn, item, pure=False, **sent) for item in items]
        try:
            if tick is not None:
                for _ in as_completed(futures):
                    tick.update(1)
            return self.client.gather(futures)
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def __repr__(self) -> str:
        return f"DaskExecutor({self.client.scheduler.address!r}, {len(self.workers)} workers)"


_LOCAL = LocalExecutor()
_CURRENT: list = [_LOCAL]


def current_executor():
    """The executor of the innermost :func:`use_cluster` block, else the :class:`LocalExecutor`."""
    return _CURRENT[-1]


def _connect(scheduler: Any, workers: int):
    """A ``distributed.Client`` for ``scheduler`` and what to close at the end (the client and the LocalCluster
    made here; nothing for a client given)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the extra is installed by the test command
        raise ImportError("a Dask cluster needs the optional extra: pip install 'dcoc[cluster]'") from exc
    if isinstance(scheduler, Client):
        return scheduler, []
    if scheduler == "local":
        from ..validation import check_int

        n = check_int(workers, "workers", 1)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster)
        return client, [client, cluster]
    if isinstance(scheduler, str) and scheduler:
        client = Client(scheduler)
        return client, [client]
    raise ValueError(f"scheduler must be a scheduler address (e.g. 'tcp://10.0.0.5:8786'), 'local' (a LocalCluster "
                     f"on this machine) or a distributed.Client, got {scheduler!r}")


@contextlib.contextmanager
def use_cluster(scheduler: Any = "local", *, workers: int = 2):
    """Run the solvers, Monte Carlo and gain sweeps of this block on a Dask cluster.

    scheduler : an address of a running scheduler (its client closed at the end of the block), ``"local"`` (a
        ``LocalCluster`` of ``workers`` processes with one thread each, closed at the end of the block), or a
        ``distributed.Client`` (left open).
    Inside the block :func:`current_executor` is a :class:`DaskExecutor` and the default kernel backend is
    ``"dask"`` (:mod:`dcoc.parallel.backend`): the base-trajectory level pass shards its start states over the
    workers, and ``build_operator`` offers the sharded successor operator. Yields the executor."""
    from .. import kernels
    from .backend import DaskBackend

    client, owned = _connect(scheduler, workers)
    executor = DaskExecutor(client)
    backend = DaskBackend(executor)
    registered = kernels.unregister_backend("dask")
    kernels.register_backend("dask", backend)
    previous = kernels.set_default_backend("dask")
    _CURRENT.append(executor)
    try:
        yield executor
    finally:
        _CURRENT.remove(executor)
        kernels.set_default_backend(previous)
        kernels.unregister_backend("dask")
        if registered is not None:
            kernels.register_backend("dask", registered)
        backend.release()
        for thing in owned:
            thing.close()
