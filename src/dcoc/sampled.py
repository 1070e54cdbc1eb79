"""A continuous-time plant y' = rhs(t, y, u(t)) sampled every ``dt``, as a :class:`dcoc.FunctionPlant` for the
closed-loop engine: between the samples t_k = t0 + k dt the control is held constant (``hold="zero"``, the
controller returns u_k, p = m) or ramps linearly (``hold="linear"``, a first-order hold: the controller returns
[u(t_k), u(t_k+1)], p = 2 m, and u(t) = u(t_k) + (u(t_k+1) - u(t_k)) (t - t_k) / dt as in Section 6.4.3) or is a
pulse of the same impulse (``hold="pulse"``, on/off actuators of level ``pulse_level``, (3.39)-(3.40): u_i(t) =
sgn(u_i) level_i for t - t_k < t_th,i = |u_i| dt / level_i, 0 after; |u_i| <= level_i). The pulse's switch
times split the interval, so each piece is integrated with a constant control.

The closed loop sees the state x; ``encode(t, x) -> y`` and ``decode(t, y) -> x`` map it to and from the ODE's
own coordinates (e.g. Hill-frame relative states and ECI positions); identities by default. Each interval is one
solve_ivp call (``method``, ``rtol``, ``atol``); a failed integration is an error, never a silent state.

Exits between the samples (``G``): with G = {x : C x <= b} given, each row is an event of the integration, so the
first crossing of the boundary is found where it happens, not only at the next sample. The interval ends there:
the step returns the state on the boundary, the plant's ``in_G`` calls it outside, and ``plant.exit_time(x)``
gives the continuous time t_e - t0 of that crossing for the final state x of a run (a crossing found at a sample
only, without an event, counts at that sample).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .closed_loop import FunctionPlant
from .sets import halfspaces, is_time_varying
from .validation import check_choice, check_int, check_number

__all__ = ["sampled_plant", "SampledPlant", "HOLDS"]

HOLDS = ("zero", "linear", "pulse")


class SampledPlant(FunctionPlant):
    """A :class:`FunctionPlant` that remembers the boundary crossings its events found (see the module
    docstring)."""

    def __init__(self, step, in_G, n, p, yield_fn, dt, t0):
        super().__init__(step=step, in_G=in_G, n=n, p=p, yield_fn=yield_fn)
        self.dt, self.t0 = dt, t0
        self.crossings: dict[bytes, float] = {}

    def exit_time(self, x, k: int) -> float:
        """The continuous exit time of a run whose final state x the closed loop reached at step k."""
        key = np.asarray(x, dtype=float).tobytes()
        return self.crossings[key] - self.t0 if key in self.crossings else k * self.dt


def _rows(G, n):
    """(C, b) of a constant G (Box, Polytope or (C, b)), or None."""
    if G is None:
        return None
    if is_time_varying(G):
        raise TypeError(f"G must be a Box, a Polytope or a pair (C, b), got {type(G).__name__}")
    return halfspaces(G, n, "G")(0)


def sampled_plant(rhs, dt, n: int, m: int, *, hold: str = "zero", encode=None, decode=None, in_G=None, G=None,
                  t0: float = 0.0, method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12,
                  yield_fn=None, pulse_level=None) -> SampledPlant:
    """The plant x_{k+1} = decode(t_{k+1}, y(t_{k+1})) with y' = rhs(t, y, u(t)) from y(t_k) = encode(t_k, x_k).
    ``in_G(x, k)``: the set G at the samples (None: no exit, the run ends at max_steps). ``G``: (C, b), a Box or a
    Polytope in the coordinates of x, whose boundary is detected between the samples by events."""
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
    level = None
    if hold == "pulse":
        if pulse_level is None:
            raise ValueError("hold='pulse' needs pulse_level (the on/off actuators' level, scalar or one per control)")
        level = np.broadcast_to(np.asarray(pulse_level, dtype=float), (m,)).copy()
        if not (np.isfinite(level).all() and np.all(level > 0)):
            raise ValueError(f"pulse_level must be finite and > 0, got {pulse_level!r}")
    rows = _rows(G, n)
    events = None
    if rows is not None:
        C, b = rows

        def make(r):
            def event(s, y, *args):
                return float(C[r] @ np.asarray(dec(s, y), dtype=float) - b[r])
            event.terminal, event.direction = True, 1.0
            return event
        events = [make(r) for r in range(len(b))]

    def pieces(u, ta, tb):
        """[(start, end, control function)] over the interval."""
        if hold == "zero":
            return [(ta, tb, lambda s: u)]
        if hold == "linear":
            ua, du = u[:m], (u[m:] - u[:m]) / dt
            return [(ta, tb, lambda s: ua + du * (s - ta))]
        if np.any(np.abs(u) > level * (1 + 1e-9)):
            raise ValueError(f"hold='pulse': |u| = {np.abs(u).tolist()} exceeds pulse_level {level.tolist()}")
        t_on = np.minimum(np.abs(u) / level, 1.0) * dt  # (3.39)
        cuts = np.unique(np.concatenate([[0.0, dt], t_on[(t_on > 0) & (t_on < dt)]]))
        out = []
        for a, b_ in zip(cuts[:-1], cuts[1:]):
            value = np.where(t_on > a, np.sign(u) * level, 0.0)  # (3.40): on while tau < t_th,i
            out.append((ta + a, ta + b_, lambda s, v=value: v))
        return out

    def step(x, u, k):
        ta = t0 + k * dt
        tb = ta + dt
        u = np.asarray(u, dtype=float)
        y = np.asarray(enc(ta, x), dtype=float)
        for a, b_, control in pieces(u, ta, tb):
            sol = solve_ivp(lambda s, yy: rhs(s, yy, control(s)), (a, b_), y, method=method, rtol=rtol, atol=atol,
                            events=events)
            if not sol.success:
                raise RuntimeError(f"the integration over [{a}, {b_}] failed: {sol.message}")
            y = sol.y[:, -1]
            if sol.status == 1:  # a boundary crossing ended the interval
                te = min(float(v[0]) for v in sol.t_events if len(v))
                out = np.asarray(dec(te, y), dtype=float)
                plant.crossings[out.tobytes()] = te
                return out
        return np.asarray(dec(tb, y), dtype=float)

    base_in_G = in_G if in_G is not None else (lambda x, k: True)

    def inside(x, k):
        return np.asarray(x, dtype=float).tobytes() not in plant.crossings and bool(base_in_G(x, k))

    plant = SampledPlant(step, inside if rows is not None else base_in_G, n, 2 * m if hold == "linear" else m,
                         yield_fn, dt, t0)
    return plant
