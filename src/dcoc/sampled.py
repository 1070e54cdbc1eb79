"""A continuous-time plant y' = rhs(t, y, u(t)) sampled every ``dt``, as a :class:`dcoc.FunctionPlant` for the
closed-loop engine: between the samples t_k = t0 + k dt the control is held constant (``hold="zero"``, the
controller returns u_k, p = m) or ramps linearly (``hold="linear"``, a first-order hold: the controller returns
[u(t_k), u(t_k+1)], p = 2 m, and u(t) = u(t_k) + (u(t_k+1) - u(t_k)) (t - t_k) / dt as in Section 6.4.3).

The closed loop sees the state x; ``encode(t, x) -> y`` and ``decode(t, y) -> x`` map it to and from the ODE's
own coordinates (e.g. Hill-frame relative states and ECI positions); identities by default. Each interval is one
solve_ivp call (``method``, ``rtol``, ``atol``); a failed integration is an error, never a silent state.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .closed_loop import FunctionPlant
from .validation import check_choice, check_int, check_number

__all__ = ["sampled_plant", "HOLDS"]

HOLDS = ("zero", "linear")


def sampled_plant(rhs, dt, n: int, m: int, *, hold: str = "zero", encode=None, decode=None, in_G=None,
                  t0: float = 0.0, method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12,
                  yield_fn=None) -> FunctionPlant:
    """The plant x_{k+1} = decode(t_{k+1}, y(t_{k+1})) with y' = rhs(t, y, u(t)) from y(t_k) = encode(t_k, x_k).
    ``in_G(x, k)``: the set G at the samples (None: no exit, the run ends at max_steps)."""
    if not callable(rhs):
        raise TypeError("rhs must be a callable rhs(t, y, u) -> dy/dt")
    check_choice(hold, "hold", HOLDS)
    dt = check_number(dt, "dt", low=0.0, low_inclusive=False)
    t0 = check_number(t0, "t0")
    n, m = check_int(n, "n", low=1), check_int(m, "m", low=1)
    check_number(rtol, "rtol", low=0.0, low_inclusive=False)
    check_number(atol, "atol", low=0.0, low_inclusive=False)
    enc = encode if encode is not None else (lambda t, x: np.asarray(x, dtype=float))
    dec = decode if decode is not None else (lambda t, y: y)

    def step(x, u, k):
        ta = t0 + k * dt
        tb = ta + dt
        u = np.asarray(u, dtype=float)
        if hold == "zero":
            f = lambda s, y: rhs(s, y, u)  # noqa: E731
        else:
            ua, du = u[:m], (u[m:] - u[:m]) / dt
            f = lambda s, y: rhs(s, y, ua + du * (s - ta))  # noqa: E731
        sol = solve_ivp(f, (ta, tb), np.asarray(enc(ta, x), dtype=float), method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"the integration over [{ta}, {tb}] failed: {sol.message}")
        return np.asarray(dec(tb, sol.y[:, -1]), dtype=float)

    return FunctionPlant(step=step, in_G=in_G if in_G is not None else (lambda x, k: True), n=n,
                         p=m if hold == "zero" else 2 * m, yield_fn=yield_fn)
