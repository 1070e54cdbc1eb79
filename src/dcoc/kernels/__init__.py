"""Heavy kernels behind a small interface.

The algorithms (value iteration, backward induction, closed-loop simulation) call only these functions:

- ``sweep(V_read, V_write, s0, block, active, gains, ...) -> (max|e|, signed Delta V)``: one sweep of
  (2.24)-(2.25) or (2.37) over a block of states, Jacobi when ``V_read is not V_write`` and in place otherwise;
- ``backup(V_next, V_out, s0, block, active)``: one Bellman backup V_out = max_u g + F_next(f(x, u));
- ``interpolate(values, grid_arrays, points, method)``: batch evaluation of the interpolant;
- ``simulate_greedy(...)``: the compiled closed-loop step loop.

The NumPy/Numba CPU implementation lives in :mod:`dcoc.kernels.cpu`. A distributed or GPU backend provides the
same functions on its own arrays; the algorithms need not change.
"""

from .cpu import (  # noqa: F401
    METHOD_CUBIC,
    METHOD_LINEAR,
    METHOD_NEAREST,
    backup,
    corner_offsets,
    interpolate,
    simulate_greedy,
    sweep,
)
