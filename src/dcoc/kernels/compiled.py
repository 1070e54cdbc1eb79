"""The ``numba`` backend, the default: the compiled kernels of :mod:`dcoc.kernels.cpu`,
:mod:`dcoc.kernels.stochastic` and :mod:`dcoc.kernels.base_trajectory` behind the interface of
:mod:`dcoc.kernels`. Parallel over the machine's cores where a kernel allows it."""

from __future__ import annotations

import numba
import numpy as np

from . import base_trajectory as _bt
from . import cpu as _cpu
from . import stochastic as _st
from .common import GridArrays, block_shape, block_strides, line_axis, slice_strides
from .reference import lockstep_level

__all__ = ["NumbaBackend", "BACKEND", "jit"]


def jit(fn, **options):
    """Compile ``fn`` in nopython mode (numba's options, e.g. ``cache=True``)."""
    return numba.njit(**options)(fn)


_MEMBERSHIP: dict = {}


def _membership(C, b):
    """The compiled test C x <= b, one per (C, b): a new closure each call would make numba compile the per-level
    pass again for every level."""
    C = np.ascontiguousarray(C, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    key = (C.shape, C.tobytes(), b.tobytes())
    fn = _MEMBERSHIP.get(key)
    if fn is None:
        if len(_MEMBERSHIP) > 64:
            _MEMBERSHIP.clear()
        fn = _MEMBERSHIP[key] = _bt.polytope_membership(C, b)
    return fn


def is_compiled(fn) -> bool:
    from numba.core.registry import CPUDispatcher

    return isinstance(fn, CPUDispatcher)


def _clock_table(tct, tft, agree) -> dict:
    """The record's table of the clock (node ``tct``, fraction ``tft`` of each step's successors on the last
    axis) merged from the threads' tables, and ``same_clock``: whether every successor of a step had it."""
    have = tct >= 0
    K = int(np.flatnonzero(have.any(axis=0)).max()) + 1 if have.any() else 0
    first = np.argmax(have[:, :K], axis=0)
    node, frac = tct[first, np.arange(K)], tft[first, np.arange(K)]
    same = bool(agree.all()) and bool(np.all(~have[:, :K] | ((tct[:, :K] == node) & (tft[:, :K] == frac))))
    return {"tct": node, "tft": frac, "same_clock": same}


class NumbaBackend:
    name = "numba"
    sweep = staticmethod(_cpu.sweep)
    backup = staticmethod(_cpu.backup)
    stochastic_sweep = staticmethod(_st.stochastic_sweep)
    interpolate = staticmethod(_cpu.interpolate)
    interpolate_rows = staticmethod(_cpu.interpolate_rows)
    simulate_greedy = staticmethod(_cpu.simulate_greedy)

    @staticmethod
    def base_trajectory_sweep(V_read, V_write, ptr, tsteps, base, frac, offsets, active, best, frozen, order=None):
        """A Jacobi sweep, or in place (V_write is V_read) over the states in ``order`` (default grid order)."""
        if V_write is V_read:
            order = np.arange(ptr.size - 1, dtype=np.int64) if order is None else order
            return float(_bt.base_trajectory_sweep_inplace(V_read, ptr, tsteps, base, frac, offsets, active, best,
                                                           frozen, np.asarray(order, dtype=np.int64)))
        return float(_bt.base_trajectory_sweep(V_read, V_write, ptr, tsteps, base, frac, offsets, active, best,
                                               frozen))

    @staticmethod
    def can_compile_set(G) -> bool:
        """Whether the staged pass can test membership of G in compiled code."""
        from ..sets import Box, Polytope, Predicate

        return isinstance(G, (Box, Polytope)) or (isinstance(G, Predicate) and G.jit_fn is not None)

    def _memberships(self, problem, grid, beyond_grid):
        """The compiled tests (x in G, successor counted) of the staged pass, or None where the problem has no
        compiled dynamics or G no compiled test."""
        from ..sets import Predicate, polytope_form

        G = problem.G
        if problem.jit_dynamics is None or not self.can_compile_set(G):
            return None
        if isinstance(G, Predicate):
            if beyond_grid == "zero":
                raise ValueError("beyond_grid='zero' with a Predicate G is not compiled; use 'clamp'")
            return G.jit_fn, G.jit_fn
        C, b = polytope_form(G)
        g_inside = v_inside = _membership(C, b)
        if beyond_grid == "zero":
            eye = np.eye(problem.n)
            v_inside = _membership(np.vstack([C, eye, -eye]), np.concatenate([b, grid.upper, -grid.lower]))
        return g_inside, v_inside

    def shared_successors(self, problem, X, U_switch, base_control, grid, beyond_grid, max_steps, axis):
        """The compiled form of the NumPy construction of :class:`dcoc.dp.base_trajectory.SharedSuccessors` for
        the start states X (at the top level of state ``axis``): (successors per start, window index, q0,
        fractions of the other axes, base exit time), or None where the problem has no compiled dynamics."""
        from . import shared_build

        tests = self._memberships(problem, grid, beyond_grid)
        if tests is None:
            return None
        X = np.ascontiguousarray(X, dtype=np.float64)
        U_switch = np.ascontiguousarray(U_switch, dtype=np.float64)
        u_base = np.ascontiguousarray(base_control, dtype=np.float64)
        S, threads = X.shape[0], numba.get_num_threads()
        counts, length = np.zeros(S, dtype=np.int64), np.full(S, -1, dtype=np.int64)
        ga = GridArrays.from_grid(grid)
        others = [i for i in range(grid.ndim) if i != axis]
        sshape = [grid.shape[i] for i in others]
        sstr = slice_strides(grid.shape, axis)
        bad = np.zeros(2, dtype=np.int64)

        def walk(fill, ptr, base, q0, frac):
            shared_build.walk(problem.jit_dynamics, tests[0], tests[1], X, U_switch, u_base, int(max_steps), fill,
                              counts, length, ptr, ga.axes, ga.starts, ga.lens, ga.uniform, ga.spacing, int(axis),
                              grid.shape[axis] - 1, sstr, int(np.prod(sshape)), base, q0, frac, bad, threads)

        walk(False, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float32),
             np.zeros((0, len(others)), dtype=np.float32))
        if np.any(length < 0):
            raise ValueError(f"{int(np.sum(length < 0))} base trajectories are still in G after max_steps = "
                             f"{max_steps} (Assumption 2.4 needs a finite exit time)")
        ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        E = int(ptr[-1])
        base, q0 = np.empty(E, dtype=np.int64), np.empty(E, dtype=np.float32)
        frac = np.empty((E, len(others)), dtype=np.float32)
        walk(True, ptr, base, q0, frac)
        if bad[0]:
            raise ValueError(f"a switching control lands between the levels of state {axis}: stage_axis does not "
                             "apply")
        if bad[1]:
            raise ValueError(f"a switching control does not lower state {axis} by a whole level: stage_axis does "
                             "not apply")
        return counts, base, q0, frac, length.astype(np.float64)

    def staged_level(self, problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps, bound=None,
                     stage=None, block=1):
        """The compiled form of :meth:`dcoc.kernels.reference.ReferenceBackend.staged_level` (one compiled loop
        per base trajectory, successors interpolated on the fly) when the problem has ``jit_dynamics`` and G a
        compiled membership test; the NumPy form otherwise. With ``stage`` = (axis, level) and ``bound`` (that
        level's slice of V: its :meth:`cell_maxima` along every axis of the slice but the last, reduced over
        blocks of ``block`` cells, a power of 2, by :func:`dcoc.kernels.common.block_maxima`) it skips
        the successors on that level that cannot raise a start's maximum beyond the rounding of their
        interpolation (:mod:`dcoc.kernels.staged_source`; the plain pass's numbers to within that rounding)."""
        tests = self._memberships(problem, grid, beyond_grid)
        if tests is None:
            return lockstep_level(problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps,
                                  self.interpolate)
        g_inside, v_inside = tests
        ga = GridArrays.from_grid(grid)
        best = np.zeros(pts.shape[0])
        length = np.zeros(pts.shape[0], dtype=np.int64)
        axis, level, bstr, shift = 0, -1, None, 0
        if bound is not None:
            if stage is None:
                raise ValueError("bound needs stage = (axis, level): the level whose cell maxima it holds")
            axis, level = int(stage[0]), int(stage[1])
            block = int(block)
            if block < 1 or block & (block - 1):
                raise ValueError(f"block must be a power of 2, got {block}")
            shift = block.bit_length() - 1
            blocks = block_shape([q for i, q in enumerate(grid.shape) if i != axis], block)
            if np.size(bound) != int(np.prod(blocks)):
                raise ValueError(f"bound must hold one value per block of {block} cells of a level of state {axis} "
                                 f"({int(np.prod(blocks))}), got {np.size(bound)}")
            bstr = block_strides(grid.shape, axis, block)
        _bt.staged_pass(problem.jit_dynamics, g_inside, v_inside, np.ascontiguousarray(pts, dtype=np.float64),
                        np.ascontiguousarray(U_switch, dtype=np.float64),
                        np.ascontiguousarray(base_control, dtype=np.float64), V, ga.axes, ga.starts, ga.lens,
                        ga.strides, ga.uniform, ga.spacing, ga.offsets, int(max_steps), best, length,
                        bound=None if bound is None else np.ravel(bound), bstr=bstr, shift=shift, axis=axis,
                        level=level)
        if np.any(length < 0):
            raise ValueError(f"{int(np.sum(length < 0))} base trajectories are still in G after max_steps = "
                             f"{max_steps} (Assumption 2.4 needs a finite exit time)")
        return best, int(length.max()) if length.size else 0

    def clock_record(self, problem, pts, U_switch, base_control, grid, beyond_grid, max_steps, stage, clock,
                     block):
        """The successors of the start states ``pts`` (all on level ``stage`` = (axis, level)) recorded for
        :meth:`clock_replay` (:mod:`dcoc.kernels.clock_source`), with the lowest position (node + fraction) on
        state ``clock`` that each start's successors reach: a dict of arrays, or None where the problem has no
        compiled dynamics or G no compiled test. ``block``: the cells of a block of the bound (a power of 2, as
        ``staged_level`` takes it)."""
        from . import clock_source as _clk

        tests = self._memberships(problem, grid, beyond_grid)
        if tests is None:
            return None
        g_inside, v_inside = tests
        ga = GridArrays.from_grid(grid)
        axis, level = int(stage[0]), int(stage[1])
        last = line_axis(grid.ndim, axis)
        X = np.ascontiguousarray(pts, dtype=np.float64)
        U_switch = np.ascontiguousarray(U_switch, dtype=np.float64)
        u_base = np.ascontiguousarray(base_control, dtype=np.float64)
        per = np.zeros(X.shape[0], dtype=np.int64)
        _clk.count_successors(problem.jit_dynamics, g_inside, X, U_switch, u_base, int(max_steps), per)
        ptr = np.zeros(X.shape[0] + 1, dtype=np.int64)
        np.cumsum(per, out=ptr[1:])
        E = int(ptr[-1])
        rec = {"ptr": ptr, "length": np.zeros(X.shape[0], dtype=np.int64), "kk": np.empty(E, dtype=np.int32),
               "ct": np.empty(E, dtype=np.int64), "ft": np.empty(E), "dr": np.empty(E, dtype=np.int64),
               "inv": np.empty(E, dtype=np.bool_), "bb": np.zeros(E, dtype=np.int64),
               "sbk": np.zeros(E, dtype=np.int64), "fr": np.zeros((E, grid.ndim)), "clock_min": np.empty(X.shape[0]),
               "bstr": block_strides(grid.shape, axis, block), "level": level, "last": last,
               "strides": ga.strides, "offsets": ga.offsets, "stage_stride": int(grid.strides[axis]),
               "switches": int(U_switch.shape[0])}
        threads = numba.get_num_threads()
        tct, tft = np.full((threads, int(max_steps)), -1, dtype=np.int64), np.zeros((threads, int(max_steps)))
        agree = np.ones(threads, dtype=np.bool_)
        drange = np.tile(np.array([np.iinfo(np.int64).max, np.iinfo(np.int64).min]), (threads, 1))
        _clk.record(problem.jit_dynamics, g_inside, v_inside, X, U_switch, u_base, ga.axes, ga.starts, ga.lens,
                    ga.strides, ga.uniform, ga.spacing, int(max_steps), ptr, rec["length"], rec["kk"], rec["ct"],
                    rec["ft"], rec["dr"], rec["inv"], rec["bb"], rec["sbk"], rec["fr"], rec["bstr"],
                    int(block).bit_length() - 1, axis, last, int(clock), level, rec["clock_min"], threads,
                    tct, tft, agree, drange)
        if np.any(rec["length"] < 0):
            raise ValueError(f"{int(np.sum(rec['length'] < 0))} base trajectories are still in G after max_steps = "
                             f"{max_steps} (Assumption 2.4 needs a finite exit time)")
        rec.update(_clock_table(tct, tft, agree), dr_range=(int(drange[:, 0].min()), int(drange[:, 1].max())))
        return rec

    @staticmethod
    def clock_replay(rec, V, m, bound=None, line=None, jump=True):
        """The values of a record's starts at level m of its stage axis (:meth:`clock_record`), as ``staged_level``
        gives them (bit for bit) with ``bound`` (level m - 1's, as ``staged_level`` takes it, over the record's
        blocks) and ``line`` (its largest value per node of the last axis); without them nothing is skipped.
        ``jump``: pass over the steps whose line bounds cannot raise a start's maximum in one query where the
        record allows it (:func:`dcoc.kernels.clock_source.line_table`); False checks every successor in turn,
        the same values (the reference of ``benchmarks/bench_geo_ns.py --clock-jump``)."""
        from . import clock_source as _clk

        best = np.empty(rec["length"].size)
        bound = np.zeros(0, dtype=V.dtype) if bound is None else np.ascontiguousarray(bound, dtype=V.dtype)
        line = np.zeros(0, dtype=V.dtype) if line is None else np.ascontiguousarray(line, dtype=V.dtype)
        shift_to = (int(m) - rec["level"]) * rec["stage_stride"]
        lo, hi = rec["dr_range"]
        checked = lo >= 1 if m == 1 else lo == hi == 1  # every successor passes through the line check
        table = np.zeros((0, 0))
        if jump and bound.size and rec["same_clock"] and checked:
            table = _clk.line_table(line.reshape(-1), rec["tct"], rec["tft"], rec["last"], rec["fr"].shape[1])
        threads = numba.get_num_threads()
        seen = np.zeros(threads, dtype=np.int64)
        _clk.replay(V, rec["ptr"], rec["length"], rec["kk"], rec["ct"], rec["ft"], rec["dr"], rec["inv"], rec["bb"],
                    rec["sbk"], rec["fr"], rec["strides"], rec["offsets"], shift_to, int(m), bound.reshape(-1),
                    line.reshape(-1), rec["bstr"], rec["last"], threads, best, table, rec["switches"], seen)
        rec["replayed"] = rec.get("replayed", 0) + int(seen.sum())
        return best

    @staticmethod
    def shared_level(W, ptr, base, q0, frac, L, offsets, bound=None, lead=None):
        """The compiled form of :meth:`dcoc.kernels.reference.ReferenceBackend.shared_level`; with ``bound``
        (:meth:`cell_maxima` of W along every axis but the last) and ``lead`` (int32 per start, -1 at first;
        updated) it skips the successors whose q0 + bound cannot raise a start's maximum beyond rounding (the
        plain pass's numbers to within the rounding of an interpolation; :mod:`dcoc.kernels.shared_source`)."""
        best = np.empty(ptr.size - 1)
        _bt.shared_level(W, ptr, base, q0, frac, L, offsets, best, bound, lead)
        return best

    @staticmethod
    def cell_maxima(values, shape, axes=None):
        """Each cell's largest corner value along ``axes`` (default all;
        :func:`dcoc.kernels.base_trajectory.cell_maxima`), with every axis but the last the ``bound`` of
        :meth:`shared_level`."""
        return _bt.cell_maxima(values, shape, axes)

    @staticmethod
    def set_threads(n: int) -> None:
        numba.set_num_threads(int(n))

    @staticmethod
    def threads() -> int:
        return numba.get_num_threads()


BACKEND = NumbaBackend()
