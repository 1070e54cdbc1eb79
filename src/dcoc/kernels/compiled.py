"""The ``numba`` backend, the default: the compiled kernels of :mod:`dcoc.kernels.cpu`,
:mod:`dcoc.kernels.stochastic` and :mod:`dcoc.kernels.base_trajectory` behind the interface of
:mod:`dcoc.kernels`. Parallel over the machine's cores where a kernel allows it."""

from __future__ import annotations

import numba
import numpy as np

from . import base_trajectory as _bt
from . import cpu as _cpu
from . import stochastic as _st
from .common import GridArrays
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

    def staged_level(self, problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps):
        """The compiled form of :meth:`dcoc.kernels.reference.ReferenceBackend.staged_level` (one compiled loop
        per base trajectory, successors interpolated on the fly) when the problem has ``jit_dynamics`` and G a
        compiled membership test; the NumPy form otherwise."""
        from ..sets import Predicate, polytope_form

        G = problem.G
        if problem.jit_dynamics is None or not self.can_compile_set(G):
            return lockstep_level(problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps,
                                  self.interpolate)
        if isinstance(G, Predicate):
            if beyond_grid == "zero":
                raise ValueError("beyond_grid='zero' with a Predicate G is not compiled; use 'clamp'")
            g_inside = v_inside = G.jit_fn
        else:
            C, b = polytope_form(G)
            g_inside = v_inside = _membership(C, b)
            if beyond_grid == "zero":
                eye = np.eye(problem.n)
                v_inside = _membership(np.vstack([C, eye, -eye]), np.concatenate([b, grid.upper, -grid.lower]))
        ga = GridArrays.from_grid(grid)
        best = np.zeros(pts.shape[0])
        length = np.zeros(pts.shape[0], dtype=np.int64)
        _bt.staged_pass(problem.jit_dynamics, g_inside, v_inside, np.ascontiguousarray(pts, dtype=np.float64),
                        np.ascontiguousarray(U_switch, dtype=np.float64),
                        np.ascontiguousarray(base_control, dtype=np.float64), V, ga.axes, ga.starts, ga.lens,
                        ga.strides, ga.uniform, ga.spacing, ga.offsets, int(max_steps), best, length)
        if np.any(length < 0):
            raise ValueError(f"{int(np.sum(length < 0))} base trajectories are still in G after max_steps = "
                             f"{max_steps} (Assumption 2.4 needs a finite exit time)")
        return best, int(length.max()) if length.size else 0

    @staticmethod
    def shared_level(W, ptr, base, q0, frac, L, offsets):
        """The compiled form of :meth:`dcoc.kernels.reference.ReferenceBackend.shared_level`."""
        best = np.empty(ptr.size - 1)
        _bt.shared_level(W, ptr, base, q0, frac, L, offsets, best)
        return best

    @staticmethod
    def set_threads(n: int) -> None:
        numba.set_num_threads(int(n))

    @staticmethod
    def threads() -> int:
        return numba.get_num_threads()


BACKEND = NumbaBackend()
