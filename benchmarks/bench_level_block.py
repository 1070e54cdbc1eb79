"""The block of the per-level pass's bound (``LEVEL_BOUND_BYTES``, ``LEVEL_BLOCK_MAX`` in
:mod:`dcoc.dp.base_trajectory`) on the geo-ns dense grid 251 x 251 x 11 x 2500, at clock nodes far from the horizon,
where the values no longer saturate and the replays interpolate most (the dense pass's late nodes: about 11 s each
of its 4 hours with blocks of 16 x 16 cells).

The pass reaches those nodes only after hours, so the benchmark makes their inputs: the 25 x 25 x 11 x 2500 grid
(the dense grid's fuel levels and clock) is solved as ``dcoc run geo-ns`` solves it (about 2 minutes), its values
are interpolated bilinearly in r and v onto the dense grid (13.9 GB), and the nodes from ``--from`` on are taken as
final. Then, for each block, the clocked pass goes on for ``--nodes`` nodes from there (its bounds of the final
nodes rebuilt first; the first node is not timed), and the benchmark prints the time a node (the record and the
replays apart), the successors looked at, the peak memory, and how the values differ from those of the first block:
every block gives the same values to within the rounding of an interpolation
(:func:`dcoc.kernels.base_trajectory._may_raise`).

    python benchmarks/bench_level_block.py [--blocks 16 8 4 2] [--from 200] [--nodes 2]

Needs about 16 GB of memory (18 GB with blocks of 2) and 10-15 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_geo_ns import _grid

import dcoc.dp.base_trajectory as bt
import dcoc.dp.clocked as clocked
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.grid import Grid
from dcoc.kernels import get_backend
from dcoc.models.geo_ns import STEPS, GeoNSModel, geo_ns_grid
from dcoc.studies._base import peak_memory_gb


def _coarse_values(model) -> tuple:
    coarse = _grid("25")  # the dense grid's fuel levels and clock, 25 x 25 nodes of r and v
    res = base_trajectory_vi(model.problem(), coarse, **_study_settings(model))
    return np.asarray(res.values).reshape(coarse.shape), res.wall_time


def _study_settings(model) -> dict:
    return dict(stage_axis=2, clock_axis=3, i_th=30, max_steps=2 * model.horizon // STEPS)


def _lerp_matrix(n_from: int, n_to: int) -> np.ndarray:
    """A (n_to, n_from): linear interpolation between equally spaced nodes on the same interval."""
    x_from, x_to = np.linspace(0.0, 1.0, n_from), np.linspace(0.0, 1.0, n_to)
    k = np.minimum(np.searchsorted(x_from, x_to, side="right") - 1, n_from - 2)
    f = (x_to - x_from[k]) / (x_from[k + 1] - x_from[k])
    A = np.zeros((n_to, n_from))
    A[np.arange(n_to), k] += 1.0 - f
    A[np.arange(n_to), k + 1] += f
    return A


def _dense_values(v25: np.ndarray, grid: Grid) -> np.ndarray:
    q = grid.shape[0]
    A = _lerp_matrix(v25.shape[0], q)
    half = np.einsum("ia,abr->ibr", A, v25.reshape(v25.shape[0], v25.shape[1], -1))
    V = np.empty(grid.size)
    rows = V.reshape(q, grid.shape[1], -1)
    for i in range(q):
        rows[i] = A @ half[i]
    return V


class _Timed:
    """The numba backend, timing its clock record and replays and counting what the replays looked at."""

    def __init__(self):
        self._be = get_backend("numba")
        self.reset()

    def reset(self):
        self.record = self.replay = 0.0
        self.entries = self.looked = 0

    def __getattr__(self, name):
        return getattr(self._be, name)

    def clock_record(self, *args, **kw):
        t = time.perf_counter()
        rec = self._be.clock_record(*args, **kw)
        self.record += time.perf_counter() - t
        self.entries += int(rec["ptr"][-1])
        return rec

    def clock_replay(self, rec, V, m, bound=None, line=None):
        t, before = time.perf_counter(), rec.get("replayed", 0)
        out = self._be.clock_replay(rec, V, m, bound, line)
        self.replay += time.perf_counter() - t
        self.looked += rec["replayed"] - before
        return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--blocks", type=int, nargs="+", default=[16, 8, 4, 2])
    ap.add_argument("--from", dest="start", type=int, default=200, help="the first clock node computed")
    ap.add_argument("--nodes", type=int, default=2)
    args = ap.parse_args()
    model = GeoNSModel(coast_steps=60_000)
    grid = geo_ns_grid("dense")
    nt = grid.shape[3]
    if not 0 < args.start < nt - 1:
        raise SystemExit(f"--from must be a clock node in 1 .. {nt - 2}, got {args.start}")
    v25, t25 = _coarse_values(model)
    t = time.perf_counter()
    V = _dense_values(v25, grid)
    print(f"25 x 25 x 11 x 2500 solved in {t25:.0f} s, interpolated onto {grid.shape} in "
          f"{time.perf_counter() - t:.0f} s ({V.nbytes / 1e9:.1f} GB); nodes {args.start + 1} .. {nt - 1} final",
          flush=True)
    n0 = nt - 1 - args.start
    given = clocked.clock_values
    clocked.clock_values = lambda grid_, clock, settings, options, meta, extra: (V, n0, extra, lambda done: None)
    be, results, first = _Timed(), {}, None
    limit, cap = bt.LEVEL_BOUND_BYTES, bt.LEVEL_BLOCK_MAX
    try:
        for block in args.blocks:
            bt.LEVEL_BOUND_BYTES, bt.LEVEL_BLOCK_MAX = 1, block  # the block is then exactly ``block``
            marks = []

            def count(n, _):
                marks.append(time.perf_counter())
                if len(marks) == 1:
                    be.reset()  # the first node's work is timed from here on, the setup before it not
                if len(marks) > args.nodes:
                    raise KeyboardInterrupt

            t = time.perf_counter()
            base_trajectory_vi(model.problem(), grid, backend=be, callback=count, **_study_settings(model))
            nodes = len(marks) - 1
            if nodes < 1:
                raise SystemExit(f"the pass stopped before {args.nodes + 1} nodes")
            node_s = (marks[-1] - marks[0]) / nodes
            done = np.asarray(V).reshape(grid.shape)[..., args.start - nodes:args.start + 1].copy()
            first = done if first is None else first
            slab = grid.size // grid.shape[2] * 8
            bound_mb = -(-grid.shape[0] // block) * -(-grid.shape[1] // block) * nt * 8 / 1e6
            results[block] = node_s
            print(f"blocks of {block} x {block} cells ({bound_mb:.0f} MB a level, {bound_mb * 1e6 / slab:.1%} of it): "
                  f"{node_s:.2f} s a node over {nodes} (record {be.record / nodes:.2f} s, replays "
                  f"{be.replay / nodes:.2f} s), {be.entries / nodes:.3e} successors a node, looked at "
                  f"{be.looked / (be.entries * (grid.shape[2] - 1)):.1%}; setup {marks[0] - t:.0f} s; "
                  f"peak RSS {peak_memory_gb()} GB; values against the first block's: largest difference "
                  f"{np.abs(done - first).max():.2e} steps, {np.count_nonzero(done != first)} of {done.size} differ",
                  flush=True)
    finally:
        clocked.clock_values = given
        bt.LEVEL_BOUND_BYTES, bt.LEVEL_BLOCK_MAX = limit, cap
    chosen = bt.level_block([q for k, q in enumerate(grid.shape) if k != 2], V.itemsize)
    if chosen in results:
        print("a node against the chosen block (" + str(chosen) + "): " +
              ", ".join(f"{b}: {s / results[chosen]:.2f}x" for b, s in results.items()))


if __name__ == "__main__":
    main()
