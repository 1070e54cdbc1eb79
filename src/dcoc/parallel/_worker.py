"""What runs on a Dask worker: a store of the shards and replicas the worker keeps between tasks, and the tasks
themselves, each a call of the local (numba) kernels on the worker's part of the data.

Entries are keyed by (worker address, token), so that workers sharing a process (``LocalCluster(processes=False)``)
keep apart. :func:`release` is the one function called from the client: it has every worker drop its entries."""

from __future__ import annotations

import numpy as np

_STORE: dict = {}


def _address(dask_worker=None) -> str:
    if dask_worker is None:
        from distributed import get_worker

        dask_worker = get_worker()
    return dask_worker.address


def _local_kernels():
    """The numba backend, limited to the worker's threads (a worker with one thread runs one numba thread)."""
    from distributed import get_worker

    from ..kernels import get_backend

    backend = get_backend("numba")
    n = int(getattr(get_worker(), "nthreads", 1) or 1)
    if backend.threads() > n:
        backend.set_threads(n)
    return backend


def drop(tokens, dask_worker=None) -> int:
    """Forget the entries of ``tokens`` (run on every worker by ``Client.run``); returns how many were held."""
    addr = _address(dask_worker)
    held = [k for k in list(_STORE) if k[0] == addr and k[1] in set(tokens)]
    for k in held:
        del _STORE[k]
    return len(held)


def release(client, tokens) -> None:
    """Called here, not on a worker: ask every worker to drop the entries of ``tokens`` (nothing when there are
    none or the cluster is already gone)."""
    try:
        if tokens and client.status == "running":
            client.run(drop, list(tokens))
    except Exception:  # pragma: no cover - the cluster is already gone
        pass


# ---- the replica of a value array (the base-trajectory level pass) ------------------------------------------------

def replica_set(token, values, dask_worker=None) -> None:
    _STORE[(_address(dask_worker), token)] = np.array(values)


def replica_zeros(token, size, dtype="float64", dask_worker=None) -> None:
    _STORE[(_address(dask_worker), token)] = np.zeros(int(size), dtype=dtype)


def replica_update(token, idx, vals, dask_worker=None) -> None:
    _STORE[(_address(dask_worker), token)][idx] = vals


def staged_shard(token, problem, pts, U_switch, base_control, grid, beyond_grid, max_steps, **bound):
    """One shard of :meth:`staged_level`: the level pass of the start states ``pts`` against the replica (with
    the level below's ``bound``, ``stage``, ``block`` where given)."""
    V = _STORE[(_address(), token)]
    return _local_kernels().staged_level(problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps,
                                         **bound)


# ---- a shard of the successor operator (the Jacobi sweep) ---------------------------------------------------------

def build_shard(token, problem, grid, start, stop, t, offsets, chunk, beyond_grid):
    """Build and keep the stencil of the grid states start .. stop - 1; returns (in_G, K0 of (2.27) on the shard,
    the halo lo .. hi - 1 of value entries a sweep of the shard reads, its bytes)."""
    from ..operator import stencil_range

    in_g, blk = stencil_range(problem, grid, start, stop, t, offsets, chunk, beyond_grid)
    used = blk.base[blk.base >= 0]
    lo = min(start, int(used.min())) if used.size else start
    hi = max(stop, int(used.max()) + int(offsets.max()) + 1) if used.size else stop
    blk.base = np.where(blk.base >= 0, blk.base - lo, -1).astype(blk.base.dtype)  # indices into the halo
    _STORE[(_address(), token)] = (blk, start - lo)
    nbytes = blk.base.nbytes + blk.frac.nbytes + (0 if blk.gy is None else blk.gy.nbytes)
    return in_g, in_g & np.all(blk.base < 0, axis=1), lo, hi, nbytes


def sweep_shard(token, V_halo, active, K, e_prev, rule, nchunks):
    """One Jacobi sweep of the shard: V_halo, active (and K, e_prev where they are per state) are the halo's
    entries; returns the shard's new values, its K and e_prev where the gain rule changed them (else None), and
    (max |e|, signed Delta V)."""
    from ..kernels import GAIN_CONSTANT, GAIN_DAMPED, GainState

    blk, s0 = _STORE[(_address(), token)]
    S = len(blk)
    V_write = np.empty_like(V_halo)
    gain = GainState(K, e_prev, *rule)
    e, dv = _local_kernels().sweep(V_halo, V_write, s0, blk, active, gain, nchunks)
    part = slice(s0, s0 + S)
    per_state = (lambda arr, written: arr[part] if written and arr.size == V_halo.size else None)
    return (V_write[part], per_state(K, gain.mode != GAIN_CONSTANT), per_state(e_prev, gain.mode == GAIN_DAMPED),
            e, dv)
