"""Numba kernel of one base-trajectory VI sweep (2.57) over all grid states, in parallel (Remark 2.9).

For grid state s, its base trajectory holds the points k = ptr[s] .. ptr[s + 1] - 1, point k being t_k steps
from x_s; for every point and every switching control j the successor f(x_k, u_j) is stored as a lower-corner
index (-1 outside G) and d fractions. V_new[s] = max over (k, j) of F(f(x_k, u_j)) + t_k + 1, the t_{x*}(x) of
(2.45) being t_k + 1. With ``frozen`` (Remark 2.8) only the stored maximizer best[s] is evaluated.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .cpu import _stencil_value as _interp


@njit(parallel=True, cache=True)
def base_trajectory_sweep(V_read, V_write, ptr, tsteps, base, frac, offsets, active, best, frozen):
    """One sweep; returns max |V_new - V_read| over active states. ``best`` (S,) holds the flat (k, j) maximizer
    k * M + j of each state, written when not ``frozen`` and read when ``frozen``."""
    S = ptr.shape[0] - 1
    M = base.shape[1]
    err = np.zeros(S)
    for s in prange(S):
        if not active[s]:
            V_write[s] = V_read[s]
            continue
        if frozen:
            kj = best[s]
            k, j = kj // M, kj % M
            b = base[k, j]
            v = tsteps[k] + 1.0 + (_interp(V_read, b, frac[k, j], offsets) if b >= 0 else 0.0)
        else:
            v = -1.0
            arg = -1
            for k in range(ptr[s], ptr[s + 1]):
                for j in range(M):
                    b = base[k, j]
                    q = tsteps[k] + 1.0 + (_interp(V_read, b, frac[k, j], offsets) if b >= 0 else 0.0)
                    if q > v:
                        v = q
                        arg = k * M + j
            best[s] = arg
        err[s] = abs(v - V_read[s])
        V_write[s] = v
    return err.max() if S > 0 else 0.0
