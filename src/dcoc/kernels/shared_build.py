"""The compiled construction of the successors that the per-level pass shares between levels
(:class:`dcoc.dp.base_trajectory.SharedSuccessors`; ``shared_successors``): the same arrays as its NumPy
construction, with the problem's compiled dynamics, in two parallel walks over the start states' base
trajectories (count, then fill). The dynamics are an argument compiled into the kernel (as ``staged_pass`` does),
so it is compiled for each model and process, which only the large grids that use it pay for."""

import numpy as np
from numba import njit, prange

from dcoc.kernels.base_trajectory import _base_step
from dcoc.kernels.cpu import _locate


@njit(parallel=True, error_model="numpy")
def walk(step, in_g, in_v, X, U_switch, u_base, max_steps, fill, counts, length, ptr, axes, starts, lens, uni,
         spacing, axis, top, sstr, size, base, q0, frac, bad, threads):
    """Without ``fill``: counts[s], the switching successors in G (in_v) along start s's base trajectory, and
    length[s], its exit time (-1: still in G after max_steps). With ``fill``: those successors at ptr[s] ..
    ptr[s + 1] - 1: base = (levels lowered - 1) x size + the lower corner's slice index (``sstr``: each axis's slice
    stride, the stage axis's unused), q0 = k + 1 for the k-th base step, the fractions of the other axes;
    bad[0] = 1 where a successor lies between two levels, bad[1] = 1 where it is not lower than the start (the
    NumPy construction's refusals)."""
    S, n = X.shape
    M, nu = U_switch.shape
    for th in prange(threads):
        x = np.empty(n)
        y = np.empty(n)
        uj = np.empty(nu)
        for s in range(th, S, threads):
            for i in range(n):
                x[i] = X[s, i]
            e = ptr[s] if fill else 0
            for k in range(max_steps):
                for j in range(M):
                    for i in range(nu):
                        uj[i] = U_switch[j, i]
                    step(x, uj, 0, y)
                    if not in_v(y):
                        continue
                    if fill:
                        b = 0
                        drop = 1
                        col = 0
                        for i in range(n):
                            c, f = _locate(y[i], axes, starts[i], lens[i], uni[i], spacing[i])
                            if i == axis:
                                up = 1 if f >= 0.5 else 0
                                if abs(f - up) > 1e-6:
                                    bad[0] = 1
                                drop = top - (c + up)
                                if drop < 1:
                                    bad[1] = 1
                                    drop = 1
                            else:
                                b += c * sstr[i]
                                frac[e, col] = f
                                col += 1
                        base[e] = (drop - 1) * size + b
                        q0[e] = k + 1.0
                    e += 1
                if not _base_step(step, in_g, x, y, uj, u_base):
                    if not fill:
                        length[s] = k + 1
                    break
            if not fill:
                counts[s] = e
