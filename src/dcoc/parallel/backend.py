"""The ``"dask"`` kernel backend: the numba kernels here, except the base-trajectory level pass, whose start states
are sharded over the workers of a Dask cluster.

Each worker keeps a replica of the value array. Before a level's shards run, the entries that changed since the
last call (the level just finished: a level reads only the lower ones) are sent to every worker, not the whole
array; a pass starts from zeros, which the workers make themselves. Per level that is workers x (changed
entries) values out and the level's values back, against the level's successors x 2^d interpolation reads done
on the workers (the count printed by ``benchmarks/bench_dask.py``). The start states of a level are cut into one
contiguous shard per worker; each shard is the local kernel's call on its states, so the values are bit-identical
to the local pass.

Sweeps, backups, interpolation and the closed loops stay local (a sweep of a grid too large for one machine is the
job of :class:`dcoc.parallel.ShardedOperator`); a level with fewer than ``min_states`` start states too.
"""

from __future__ import annotations

import uuid

import numpy as np

from . import _worker

__all__ = ["DaskBackend"]


class DaskBackend:
    """A kernel backend (:data:`dcoc.kernels.BACKEND_METHODS`) over the workers of ``executor``."""

    name = "dask"

    def __init__(self, executor, local=None, min_states: int = 2000):
        from ..kernels import get_backend

        self.executor = executor
        self.local = get_backend("numba") if local is None else local
        self.min_states = int(min_states)
        self._replicas: dict = {}  # id(V) -> (token, the copy last sent)
        self._sent: dict = {}  # id(object) -> (object, future on every worker)
        self.values_sent = 0  # value entries sent to workers (all workers counted), for the benchmarks
        if callable(getattr(self.local, "cell_maxima", None)):
            # the per-level pass then hands staged_level the level below's bound, which the shards use as the local
            # pass does (the same skips, so the same values)
            self.cell_maxima = self.local.cell_maxima

    # ---- delegated to the local kernels ---------------------------------------------------------------------
    def sweep(self, *args, **kwargs):
        return self.local.sweep(*args, **kwargs)

    def stochastic_sweep(self, *args, **kwargs):
        return self.local.stochastic_sweep(*args, **kwargs)

    def backup(self, *args, **kwargs):
        return self.local.backup(*args, **kwargs)

    def interpolate(self, *args, **kwargs):
        return self.local.interpolate(*args, **kwargs)

    def interpolate_rows(self, *args, **kwargs):
        return self.local.interpolate_rows(*args, **kwargs)

    def simulate_greedy(self, *args, **kwargs):
        return self.local.simulate_greedy(*args, **kwargs)

    def base_trajectory_sweep(self, *args, **kwargs):
        return self.local.base_trajectory_sweep(*args, **kwargs)

    def can_compile_set(self, G) -> bool:
        test = getattr(self.local, "can_compile_set", None)
        return bool(test is not None and test(G))

    def set_threads(self, n: int) -> None:
        self.local.set_threads(n)

    def threads(self) -> int:
        return self.local.threads()

    # ---- sharded ----------------------------------------------------------------------------------------------
    def _broadcast(self, obj, slot=None):
        """A future of ``obj`` held by every worker, sent once per object; with ``slot``, one object a slot (a new
        one replaces the last, which the workers then drop)."""
        key = id(obj) if slot is None else slot
        if key not in self._sent or self._sent[key][0] is not obj:
            self._sent[key] = (obj, self.executor.client.scatter([obj], broadcast=True, hash=False)[0])
        return self._sent[key][1]

    def _sync(self, V: np.ndarray) -> str:
        """Bring every worker's replica of V up to date; returns its token."""
        client, workers = self.executor.client, len(self.executor.workers)
        entry = self._replicas.get(id(V))
        if entry is None or entry[1].shape != V.shape:
            token = f"values-{uuid.uuid4().hex}"
            if V.any():
                client.run(_worker.replica_set, token, V)
                self.values_sent += V.size * workers
            else:  # a pass starts from zeros: the workers make them
                client.run(_worker.replica_zeros, token, V.size, V.dtype.str)
            self._replicas[id(V)] = (token, V.copy())
            return token
        token, sent = entry
        idx = np.flatnonzero(V != sent)
        if idx.size:
            client.run(_worker.replica_update, token, idx, V[idx])
            sent[idx] = V[idx]
            self.values_sent += idx.size * workers
        return token

    def staged_level(self, problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps, bound=None,
                     stage=None, block=1):
        """:meth:`dcoc.kernels.compiled.NumbaBackend.staged_level` with the start states sharded over the workers
        (``bound``, ``stage``, ``block`` sent to every worker once a level): (best value per start state, longest
        base trajectory)."""
        keywords = {} if bound is None else {"bound": bound, "stage": stage, "block": block}
        workers = self.executor.workers
        if len(pts) < self.min_states:
            return self.local.staged_level(problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps,
                                           **keywords)
        client = self.executor.client
        token = self._sync(V)
        shared = [self._broadcast(problem), self._broadcast(grid)]
        if keywords:
            keywords["bound"] = self._broadcast(bound, slot="bound")
        parts = np.array_split(np.arange(len(pts)), len(workers))
        futures = [client.submit(_worker.staged_shard, token, shared[0], np.ascontiguousarray(pts[idx]), U_switch,
                                 base_control, shared[1], beyond_grid, max_steps, workers=[w],
                                 allow_other_workers=False, pure=False, **keywords)
                   for idx, w in zip(parts, workers)]
        try:
            out = client.gather(futures)
        finally:
            client.cancel([f for f in futures if not f.done()])
        return np.concatenate([b for b, _ in out]), max(int(n) for _, n in out)

    def release(self) -> None:
        """Free the replicas on the workers."""
        tokens = [tok for tok, _ in self._replicas.values()]
        self._replicas.clear()
        self._sent.clear()
        _worker.release(self.executor.client, tokens)
