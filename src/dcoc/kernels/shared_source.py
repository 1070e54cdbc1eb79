"""Source of the per-level pass over shared successors (:func:`dcoc.kernels.base_trajectory.shared_level`).

Where the dynamics of the axes other than the resource are the same at every resource level (rocket-attitude: the
attitude and the time do not depend on the propellant), the base trajectories and their switching successors are
the same at every level: they are computed once and only the values they read change from level to level. A level
is then best[s] = max(L[s], max over the start's stored successors e of q0[e] + F(W, base[e], frac[e])), with W the
values of the lower levels the successors reach (row r - 1 of W: the level r below; zero where that level does not
exist, i.e. outside G), F the multilinear interpolant over the other axes (unrolled by :func:`_stencil_source` for
their number, specialized through :mod:`dcoc.kernels.codecache`) and L the base exit time.

``shared_level_bounded`` gives the same best[s] to within the rounding of an interpolation (never above it;
:func:`dcoc.kernels.base_trajectory._may_raise`), evaluating fewer successors. On each face of a cell
across its last axis, F is a convex combination of the face's corners, so F is at most the interpolation along the
last axis of the faces' largest values, bound[base[e]] and bound[base[e] + offsets[2^(d-1)]] (bound: the largest
corner value over the other axes, :func:`dcoc.kernels.base_trajectory.cell_maxima`; the last axis's two nodes are
neighbours in memory, so the bound costs about one gather). A successor whose q0 + bound is not above the best found
so far cannot raise it beyond that rounding and is skipped. The start's
successor that was best at the previous level (``lead``) is evaluated first, where there is one, else the one of
the largest bound; ``lead`` is updated with this level's.
"""

import numpy as np
from numba import njit, prange

from dcoc.kernels.base_trajectory import _may_raise, _upper
from dcoc.kernels.cpu import _stencil_value

stencil_value = _stencil_value


@njit(parallel=True, cache=True)
def shared_level(W, ptr, base, q0, frac, L, offsets, best):
    """best[s] for every start s (see the module docstring); ``offsets`` the corner offsets of W's cells."""
    S = ptr.shape[0] - 1
    for s in prange(S):
        v = np.float64(L[s])
        for e in range(ptr[s], ptr[s + 1]):
            q = q0[e] + stencil_value(W, base[e], frac[e], offsets)
            if q > v:
                v = q
        best[s] = v


@njit(parallel=True, cache=True)
def shared_level_bounded(W, ptr, base, q0, frac, L, offsets, bound, lead, best):
    """best[s] as :func:`shared_level`, skipping the successors that cannot raise it (see the module docstring);
    ``lead[s]``: the position among the start's successors of the one evaluated first (-1: none yet), in and out."""
    S = ptr.shape[0] - 1
    last = frac.shape[1] - 1
    step = offsets[offsets.shape[0] // 2]  # the corner offset of the last axis alone
    for s in prange(S):
        e0, e1 = ptr[s], ptr[s + 1]
        v = np.float64(L[s])
        if e1 == e0:
            best[s] = v
            continue
        first = lead[s]
        if first < 0 or first >= e1 - e0:
            top = -np.inf
            first = 0
            for e in range(e0, e1):
                b = _upper(q0[e], bound, base[e], np.float64(frac[e, last]), step)
                if b > top:
                    top = b
                    first = e - e0
        e = e0 + first
        q = q0[e] + stencil_value(W, base[e], frac[e], offsets)
        arg = first
        if q > v:
            v = q
        for e in range(e0, e1):
            if e - e0 == first:
                continue
            b = _upper(q0[e], bound, base[e], np.float64(frac[e, last]), step)
            if _may_raise(b, v):
                q = q0[e] + stencil_value(W, base[e], frac[e], offsets)
                if q > v:
                    v = q
                    arg = e - e0
        best[s] = v
        lead[s] = arg
