"""The successor operator held by the workers of a Dask cluster, for a grid whose stencil does not fit one machine.

The grid's states are cut into slabs of the slowest (first) axis, one per worker. Each worker builds and keeps the
stencil of its slab (:func:`dcoc.operator.stencil_range`, the code of the in-memory operator) and reports its halo:
the range of value entries its successors read, its own slab plus the neighbouring levels they reach. A Jacobi
sweep of (2.24) sends each worker its halo of V_n (and of the per-state gains), runs the local numba sweep there and
gathers the slabs of V_{n+1}: per sweep sum_k |halo_k| + |V| values move, against |V| (1 + 1) for one worker.

The engine, the gain rules and the stopping rules are those of every other operator (``value_iteration(...,
operator=ShardedOperator(...))``); the values are bit-identical to the local operator's, since each state's update
is the same arithmetic on the same numbers. In-place (Gauss-Seidel) sweeps are refused: their order spans slabs.
"""

from __future__ import annotations

import uuid
import weakref

import numpy as np

from ..grid import Grid
from ..operator import _Operator
from ..problem import Problem
from . import _worker
from .executor import DaskExecutor, current_executor

__all__ = ["ShardedOperator"]

SCATTER_BYTES = 1 << 20  # halos above this are scattered before the task, smaller ones travel with it


class ShardedOperator(_Operator):
    """The stencil of ``grid`` built and kept by the workers of ``executor`` (default: the current
    :func:`dcoc.parallel.use_cluster` block), ``shards`` slabs of the first axis (default one per worker).

    ``ranges`` are the slabs' flat state ranges, ``halos`` the value ranges their sweeps read, ``nbytes`` the bytes
    of stencil the workers hold in all, :attr:`values_moved` the values sent and gathered per sweep."""

    kind = "sharded"

    def __init__(self, problem: Problem, grid: Grid, t=None, chunk: int = 200_000, beyond_grid: str = "clamp", *,
                 executor=None, shards: int | None = None):
        super().__init__(problem, grid, t, chunk, beyond_grid)
        executor = current_executor() if executor is None else executor
        if not isinstance(executor, DaskExecutor):
            raise TypeError("a ShardedOperator needs a Dask cluster: build it inside dcoc.parallel.use_cluster(...) "
                            "or pass executor=DaskExecutor(client)")
        self.client = executor.client
        workers = executor.workers
        n = len(workers) if shards is None else int(shards)
        if not 1 <= n <= grid.shape[0]:
            raise ValueError(f"shards must be in 1 .. {grid.shape[0]} (the first axis's levels), got {shards!r}")
        cuts = np.linspace(0, grid.shape[0], n + 1).round().astype(np.int64) * int(grid.strides[0])
        self.ranges = [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:])]
        self.placement = [workers[k % len(workers)] for k in range(n)]
        self.tokens = [f"shard-{uuid.uuid4().hex}" for _ in range(n)]
        futures = [self.client.submit(_worker.build_shard, tok, problem, grid, a, b, t, self.offsets, chunk,
                                      beyond_grid, workers=[w], allow_other_workers=False, pure=False)
                   for tok, (a, b), w in zip(self.tokens, self.ranges, self.placement)]
        self._k0 = np.zeros(grid.size, dtype=np.bool_)
        self.halos, self.nbytes = [], 0
        for (a, b), (in_g, k0, lo, hi, nbytes) in zip(self.ranges, self.client.gather(futures)):
            self.in_G[a:b], self._k0[a:b] = in_g, k0
            self.halos.append((lo, hi))
            self.nbytes += nbytes
        self._finalizer = weakref.finalize(self, _worker.release, self.client, list(self.tokens))

    @property
    def exits_all(self) -> np.ndarray:
        return self._k0

    @property
    def values_moved(self) -> int:
        """Value entries sent and gathered per sweep (halos out, slabs back)."""
        return sum(hi - lo for lo, hi in self.halos) + self.grid.size

    def sweep(self, backend, V_read, V_write, active, gain, nchunks: int = 8):
        """One Jacobi sweep over the shards (``backend`` is not used here: the workers run their numba kernels)."""
        if V_write is V_read:
            raise ValueError("a ShardedOperator sweeps by Jacobi only (sweep='jacobi'): an in-place sweep's order "
                             "spans the shards")
        size = self.grid.size
        rule = (gain.mode, gain.delta, gain.zeta, gain.kmin, gain.kmax)
        per_state = (lambda arr, lo, hi: arr[lo:hi] if arr.size == size else arr)
        futures, held, chunks = [], [], max(1, nchunks // len(self.tokens))
        for tok, (lo, hi), w in zip(self.tokens, self.halos, self.placement):
            args = [V_read[lo:hi], active[lo:hi], per_state(gain.K, lo, hi), per_state(gain.e_prev, lo, hi)]
            if args[0].nbytes > SCATTER_BYTES:  # large halos go by scatter (no warning of a large task graph)
                args = self.client.scatter(args, workers=[w], direct=True, hash=False)
                held.append(args)  # the data lives while a future of it does
            futures.append(self.client.submit(_worker.sweep_shard, tok, *args, rule, chunks, workers=[w],
                                              allow_other_workers=False, pure=False))
        emax, dv, dv_abs = 0.0, 0.0, -1.0
        for (a, b), (vals, K, e_prev, e, d) in zip(self.ranges, self.client.gather(futures)):
            V_write[a:b] = vals
            if K is not None:
                gain.K[a:b] = K
            if e_prev is not None:
                gain.e_prev[a:b] = e_prev
            if not e <= emax:  # NaN propagates
                emax = e
            if abs(d) > dv_abs:
                dv_abs, dv = abs(d), d
        return emax, dv

    def close(self) -> None:
        """Free the shards on the workers (also done when the operator is garbage-collected)."""
        self._finalizer()
