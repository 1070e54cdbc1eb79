"""Closed-loop simulation of deterministic plants and the first exit time tau of (2.2).

``simulate`` runs any controller (see :mod:`dcoc.closed_loop` for the protocol) from one or many initial states
through the one closed-loop engine. A controller that declares a compiled loop (a greedy policy of a problem with
compiled dynamics, a Box or Polytope G and a constant yield: millions of steps per second) runs it; everything else
runs the engine's loop over time, vectorized over the initial states.
"""

from __future__ import annotations

import numpy as np

from .closed_loop import Trajectory, run_closed_loop
from .problem import Problem
from .validation import check_int

__all__ = ["Trajectory", "simulate", "exit_time", "delta_v_dis"]


def _check_x0(problem: Problem, x0) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim not in (1, 2) or x0.shape[-1] != problem.n:
        raise ValueError(f"x0 must have shape ({problem.n},) or (N, {problem.n}), got {x0.shape}")
    if not np.isfinite(x0).all():
        raise ValueError("x0 contains NaN or inf")
    return x0


def simulate(problem: Problem, controller, x0, max_steps: int, *, t0: int = 0, record_every: int = 1,
             compiled: bool | None = None, progress: bool = False):
    """Run ``controller`` (a policy, an MPC controller or any callable ``u = c(x, t)`` on arrays (N, n)) on
    ``problem`` from ``x0``.

    For one initial state (shape (n,)) returns a :class:`Trajectory`; for N states (shape (N, n)) a list of them.
    ``compiled``: None uses the controller's compiled loop where it declares one, True requires it, False never.
    ``progress`` shows a bar (over the steps of the compiled loop, else over the runs).
    """
    x0 = _check_x0(problem, x0)
    outside = ~np.atleast_1d(problem.in_G(np.atleast_2d(x0)))
    if outside.any():
        import warnings

        warnings.warn(f"{int(outside.sum())} initial state(s) lie outside G (the first: "
                      f"{np.atleast_2d(x0)[np.argmax(outside)].tolist()}); their exit time is 0", UserWarning,
                      stacklevel=2)
    max_steps = check_int(max_steps, "max_steps", 0)
    record_every = check_int(record_every, "record_every", 1)
    t0 = check_int(t0, "t0")
    if not callable(controller):
        hint = "; pass its policy: simulate(problem, res.policy(), ...)" if hasattr(controller, "policy") else ""
        raise TypeError(f"controller must be callable as u = controller(x, t), got {type(controller).__name__}"
                        f"{hint}")
    runs = None
    if compiled is not False and getattr(controller, "fast_loop", None) is not None:
        runs = [controller.fast_loop(problem, x, max_steps, int(t0), record_every, progress)
                for x in np.atleast_2d(x0)]
        if any(r is None for r in runs):
            runs = None
    if runs is None:
        if compiled:
            raise ValueError("compiled simulation needs a controller with a compiled loop: a GreedyPolicy of a "
                             "problem with jit_dynamics, a Box or Polytope G and a constant yield")
        *_, trajs, _ = run_closed_loop(problem, controller, np.atleast_2d(x0), max_steps=max_steps, t0=int(t0),
                                       record_every=record_every, progress=progress, desc="simulation")
        runs = [trajs[i] for i in range(len(trajs))]
    return runs[0] if x0.ndim == 1 else runs


def exit_time(problem: Problem, controls, x0, t0: int = 0) -> int:
    """Exit time (2.2) of an open-loop control sequence (its length if G is never left)."""
    x = _check_x0(problem, x0)
    U = np.asarray(controls, dtype=float).reshape(-1, problem.p)
    for t, u in enumerate(U):
        if not problem.in_G(x):
            return t
        x = np.asarray(problem.step(x[None], u[None], np.array([t0 + t])))[0]
    return len(U)  # G left at step len(U), or not within the sequence (then a lower bound)


def delta_v_dis(value_at_x0: float, tau: int) -> float:
    """Delta V_dis(x) = F_dis(x) / tau(x, pi_dis), (2.74); close to 1 for a near-optimal solution."""
    if tau <= 0:
        return float("nan")
    return float(value_at_x0) / float(tau)
