"""One closed-loop engine for every controller on every plant.

The controller protocol (greedy grid policies, stochastic policies, :class:`dcoc.mpc.LPMPCController`,
:class:`dcoc.smpc.SMPCController`, or a plain function):

- ``u = controller(x, t)`` on a deterministic plant and ``u = controller(x, t, w)`` on a stochastic one, with a
  batch of states x (N, n), their times t (N,) and disturbance indices w (N,); returns controls (N, p);
- ``controller.reset(x0, w0, t0)`` (optional) before each run;
- ``controller.vectorized`` (optional, default True): False for controllers that keep per-run state (an MPC's warm
  start), which then see one run at a time;
- ``controller.merge(copy)`` (optional): fold in what a copy of the controller recorded (step timings) while it ran
  some of the runs elsewhere -- the batches of a Monte Carlo on a Dask cluster, :mod:`dcoc.parallel`;
- ``controller.fast_loop(problem, x0, max_steps, t0, record_every, progress)`` (optional): a compiled closed loop
  the controller declares for a deterministic plant; returns a :class:`Trajectory`, or None where it has none.
- ``controller.checkpoint_state()`` -> JSON data and ``controller.restore_state(data)`` (optional): what a
  checkpoint of the runs (``run_closed_loop(checkpoint=...)``, :mod:`dcoc.closed_loop_checkpoint`) keeps of the
  controller, so that a run resumes inside a run of a controller with per-run state.

Plants: a :class:`dcoc.Problem` (x' = f(x, u[, t])), a :class:`dcoc.StochasticProblem` (the Markov chain of W and
the modes of (4.59) sampled per run), or :class:`FunctionPlant` for any x' = step(x, u, t) with its own G.
Every run ends at its first exit from G (exit time tau of (2.2) / (4.4)) or is censored at ``max_steps``.

Reproducibility of stochastic runs: run i draws its random numbers from its own stream,
``SeedSequence(seed).spawn(runs)[i]``, so its path depends only on (seed, i). Each step uses two uniforms per run:
one for the mode theta_t (unused without modes), one for the next disturbance w_{t+1} ~ P_W(. | w_t, x_t, theta_t).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from .checkpoint_files import check_checkpoint_args
from .disturbances import _sample_rows
from .interpolation import method_code
from .problem import Problem, StochasticProblem
from .progress import bar
from .result import SolveResult, Status
from .sets import polytope_form

__all__ = ["Trajectory", "FunctionPlant", "StatefulController", "run_closed_loop", "compiled_greedy_run"]


@dataclass(kw_only=True, repr=False)
class Trajectory(SolveResult):
    """One closed-loop run: the states x_t recorded at times ``t`` (every ``record_every`` steps, and the last
    state), the controls applied there (NaN at the last state), for stochastic plants the disturbance indices at
    the same times and the mode of each recorded step; the exit time tau, status 'exited' (G was left, tau exact) or
    'censored' (still in G after ``max_steps``: tau is a lower bound); the total yield and, where the engine timed
    them, the wall time of each controller call (``step_times``)."""

    t: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    exit_time: int
    total_yield: float = float("nan")
    disturbances: np.ndarray | None = None
    modes: np.ndarray | None = None
    step_times: np.ndarray | None = None

    @property
    def exited(self) -> bool:
        return self.status == Status.EXITED

    @property
    def censored(self) -> bool:
        return self.status == Status.CENSORED

    @property
    def mean_step_time(self) -> float:
        st = self.step_times
        return float(st.mean()) if st is not None and st.size else float("nan")

    @property
    def max_step_time(self) -> float:
        st = self.step_times
        return float(st.max()) if st is not None and st.size else float("nan")

    def _extra_repr(self) -> str:
        return f"exit_time={self.exit_time}"


class StatefulController:
    """A controller that keeps per-run state and computes one control at a time: subclasses define
    ``control(x, t)`` (and ``reset``); calling it on a batch applies ``control`` to each state."""

    vectorized = False

    def __call__(self, X, t, w=None) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        T = np.broadcast_to(np.asarray(t, dtype=np.int64), X.shape[:1])
        return np.stack([self.control(x, int(tt)) for x, tt in zip(X, T)])

    def control(self, x, t: int) -> np.ndarray:  # pragma: no cover - every subclass defines it
        raise NotImplementedError


@dataclass
class FunctionPlant:
    """A plant x' = step(x, u, t) on single states with its own test ``in_G(x, t)`` (e.g. the nonlinear plant under
    an MPC designed on a linear model)."""

    step: object
    in_G: object
    n: int
    p: int
    yield_fn: object = None


class _Deterministic:
    """x' = f(x, u[, t]) of a :class:`dcoc.Problem`, vectorized over the runs."""

    stochastic = False

    def __init__(self, plant):
        self.plant = plant
        self.n, self.p = plant.n, plant.p
        self.constant_yield = plant.constant_yield

    def in_G(self, X, T):
        return self.plant.in_G(X)

    def advance(self, X, U, T, W, r):
        return self.plant.step(X, U, T), W, None

    def yields(self, X, U):
        return self.plant.yield_value(X, U)


class _Function(_Deterministic):
    """A :class:`FunctionPlant`, one run state at a time."""

    def __init__(self, plant: FunctionPlant):
        self.plant = plant
        self.n, self.p = plant.n, plant.p
        self.constant_yield = 1.0 if plant.yield_fn is None else None

    def in_G(self, X, T):
        return np.array([bool(self.plant.in_G(x, int(t))) for x, t in zip(X, T)], dtype=bool)

    def advance(self, X, U, T, W, r):
        Y = np.array([np.asarray(self.plant.step(x, u, int(t)), dtype=float) for x, u, t in zip(X, U, T)])
        return Y.reshape(X.shape), W, None

    def yields(self, X, U):
        return np.asarray(self.plant.yield_fn(X, U), dtype=float)


class _Markov(_Deterministic):
    """x' = f(x, u, w, theta) with theta ~ P_theta(. | x, u, w) and w' ~ P_W(. | w, x, theta)."""

    stochastic = True

    def __init__(self, problem: StochasticProblem):
        super().__init__(problem)
        self.cum_table = np.cumsum(problem.transition_table, axis=1)

    def advance(self, X, U, T, W, r):
        p = self.plant
        pr = p.mode_probabilities(X, U, W)
        modes = _sample_rows(np.cumsum(pr, axis=1), r[:, 0])
        Y = np.empty_like(X)
        rows = np.empty(X.shape[0], dtype=np.int64)
        for m in np.unique(modes):
            sel = modes == m
            Y[sel] = p.successors(X[sel], U[sel], W[sel], int(m))
            rows[sel] = p.transition_rows(X[sel], W[sel], int(m))
        return Y, _sample_rows(self.cum_table[rows], r[:, 1]), modes


def _plant(plant):
    """The engine's adapter of a plant (made once per run_closed_loop)."""
    if isinstance(plant, StochasticProblem):
        return _Markov(plant)
    if isinstance(plant, FunctionPlant):
        return _Function(plant)
    if isinstance(plant, Problem):
        return _Deterministic(plant)
    raise TypeError(f"plant must be a dcoc.Problem, a dcoc.StochasticProblem or a FunctionPlant, "
                    f"got {type(plant).__name__}")


class _Streams:
    """Per-run uniform streams, drawn in blocks."""

    def __init__(self, seed: int, ids, block: int = 512):
        """The streams of the runs ``ids`` (SeedSequence(seed).spawn(n)[i] is SeedSequence(seed, spawn_key=(i,)))."""
        self.gens = [np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(int(i),))))
                     for i in ids]
        self.block = block
        self.buf = np.empty((len(self.gens), block, 2))

    def draw(self, t: int, alive: np.ndarray) -> np.ndarray:
        k = t % self.block
        if k == 0:
            for i in alive:
                self.buf[i] = self.gens[i].random((self.block, 2))
        return self.buf[alive, k]


class _Recorder:
    """The recorded part of the runs ``ids`` (every ``every`` steps, and the final state)."""

    def __init__(self, ids, every: int, stochastic: bool, N: int):
        self.ids, self.every, self.stochastic = sorted(set(int(i) for i in ids)), every, stochastic
        self.mask = np.zeros(N, dtype=bool)
        self.mask[self.ids] = True
        self.rec = {i: {"t": [], "x": [], "u": [], "w": [], "m": []} for i in self.ids}

    def step(self, t, runs, X, U, W, modes):
        if not self.ids or t % self.every:
            return
        for k in np.nonzero(self.mask[runs])[0]:
            r = self.rec[int(runs[k])]
            r["t"].append(t)
            r["x"].append(X[k].copy())
            r["u"].append(U[k].copy())
            if self.stochastic:
                r["w"].append(int(W[k]))
                r["m"].append(int(modes[k]))

    def trajectory(self, i, t_end, x_end, w_end, tau, status, total, p, step_times):
        r = self.rec[i]
        return Trajectory(t=np.array(r["t"] + [int(t_end)], dtype=np.int64), states=np.array(r["x"] + [x_end]),
                          controls=np.array(r["u"] + [np.full(p, np.nan)]).reshape(-1, p), exit_time=int(tau),
                          status=status, total_yield=float(total),
                          disturbances=np.array(r["w"] + [int(w_end)], dtype=np.int64) if self.stochastic else None,
                          modes=np.array(r["m"], dtype=np.int64) if self.stochastic else None,
                          step_times=None if step_times is None else np.asarray(step_times), nit=int(tau),
                          message=_run_message(status, tau))


@dataclass
class _LoopState:
    """The arrays of a :func:`run_closed_loop` call that its steps update in place (and a checkpoint holds)."""

    X: np.ndarray
    W: np.ndarray
    exit_times: np.ndarray
    censored: np.ndarray
    totals: np.ndarray
    rec: _Recorder
    step_times: dict | None
    streams: _Streams | None
    p: int


def run_closed_loop(plant, controller, X0, W0=None, *, max_steps: int, t0: int = 0, record=None,
                    record_every: int = 1, seed: int = 0, progress: bool = False, desc: str = "closed loop",
                    time_steps: bool = False, initial_check: bool = True, run_ids=None, checkpoint=None,
                    checkpoint_every: float = 60.0, resume: bool = False):
    """Run ``controller`` on ``plant`` from the states X0 (N, n) (and disturbance indices W0 (N,) on a
    stochastic plant) until each run leaves G or ``max_steps`` steps are done.

    record : the runs (indices) to keep as :class:`Trajectory` (None: all). ``time_steps`` times every
    controller call (a run's ``step_times``). With ``initial_check`` a run that starts outside G ends at once
    (tau = 0); without, the first step is taken regardless (an MPC that recovers from outside G). ``run_ids``
    (default 0 .. N - 1) number the runs' random streams: a batch of a larger Monte Carlo passes its runs' numbers
    and draws exactly what those runs draw in the whole. ``checkpoint`` : a path (.npz) where the runs' state is
    written every ``checkpoint_every`` seconds and at the end; with ``resume`` the runs continue from it where it
    exists (:mod:`dcoc.closed_loop_checkpoint`). Returns
    (exit times (N,), censored (N,), total yields (N,), {run: Trajectory}, wall time)."""
    P = _plant(plant)
    X = np.array(X0, dtype=float).reshape(-1, P.n)
    N = X.shape[0]
    W = np.zeros(N, dtype=np.int64) if W0 is None else np.array(W0, dtype=np.int64).reshape(N)
    record = range(N) if record is None else record
    rec = _Recorder(record, record_every, P.stochastic, N)
    ids = range(N) if run_ids is None else np.asarray(run_ids, dtype=np.int64).reshape(N)
    vectorized = getattr(controller, "vectorized", True)
    state = _LoopState(X, W, np.full(N, max_steps, dtype=np.int64), np.ones(N, dtype=bool), np.zeros(N), rec,
                       {i: [] for i in rec.ids} if time_steps else None,
                       _Streams(seed, ids) if P.stochastic else None, P.p)
    groups = [np.arange(N)] if vectorized else [np.array([i]) for i in range(N)]
    ck = None
    check_checkpoint_args(checkpoint, resume, checkpoint_every)
    if checkpoint is not None:
        from .closed_loop_checkpoint import LoopCheckpoint, run_signature

        sig = run_signature(plant, controller, X, W, list(ids), max_steps=int(max_steps), t0=int(t0),
                            record=rec.ids, record_every=int(record_every), seed=int(seed),
                            time_steps=bool(time_steps), initial_check=bool(initial_check))
        ck = LoopCheckpoint(checkpoint, checkpoint_every, sig, controller,
                            mid_run=vectorized or hasattr(controller, "checkpoint_state"))
    first, start = 0, None
    if ck is not None and resume and os.path.exists(checkpoint):
        first, step, alive = ck.restore(state)
        start = (step, alive) if step > 0 else None
    t_start = time.perf_counter()
    # one run (an MPC over a year) counts its steps; a batch counts the runs that ended
    pb = (bar(max_steps, enabled=progress, desc=desc, unit="step") if N == 1
          else bar(N, enabled=progress, desc=f"{desc} (runs ended)"))
    if N == 1 and start is not None:
        pb.update(start[0])  # the steps done before the checkpoint
    elif N > 1:  # the runs that had ended
        pb.update(sum(r.size for r in groups[:first]) + (groups[first].size - start[1].size if start else 0))
    try:
        for g in range(first, len(groups)):
            runs = groups[g]
            resumed = start if g == first else None
            reset = getattr(controller, "reset", None)
            if reset is not None and resumed is None:
                reset(X[runs], W[runs] if P.stochastic else None, t0)
            save = None if ck is None or not ck.mid_run else (lambda t, alive, g=g: ck.save_due(state, g, t, alive))
            _run_group(P, controller, state, runs, max_steps, t0, pb, initial_check, resumed, save)
            if ck is not None and (ck.due() or g == len(groups) - 1):
                ck.save(state, g + 1, 0, [])
    finally:
        pb.close()
    wall = time.perf_counter() - t_start
    exit_times, censored, totals = state.exit_times, state.censored, state.totals
    const = P.constant_yield
    if const is not None:
        totals = const * exit_times.astype(float)
    trajs = {}
    for i in rec.ids:
        status = Status.CENSORED if censored[i] else Status.EXITED
        trajs[i] = rec.trajectory(i, exit_times[i], X[i].copy(), W[i], exit_times[i], status, totals[i], P.p,
                                  None if state.step_times is None else state.step_times[i])
        trajs[i].wall_time = wall
    return exit_times, censored, totals, trajs, wall


def _controls(U, N: int, p: int, t: int) -> np.ndarray:
    """A controller's output as (N, p) controls, or a ValueError: the shape must be (N, p) (or (N,) for p = 1) and
    every control finite (a NaN control is an error, not an exit)."""
    U = np.asarray(U, dtype=float)
    if U.shape == (N,) and p == 1:
        U = U[:, None]
    if U.shape != (N, p):
        raise ValueError(f"the controller returned shape {U.shape} for {N} state(s) at t = {t}; expected ({N}, {p})")
    if not np.isfinite(U).all():
        bad = int(np.argmax(~np.isfinite(U).all(axis=1)))
        raise ValueError(f"the controller returned NaN or inf at t = {t} (state {bad} of the batch)")
    return U


def _run_group(P, controller, s: _LoopState, runs, max_steps, t0, pb, initial_check=True, resumed=None,
               save=None):
    """Advance the runs ``runs`` together (the ones still in G) until each exits or max_steps is reached; from
    ``resumed`` = (step, runs still in G) of a checkpoint, or from the start. ``save(t, alive)``: the checkpoint's
    writer, called after each step while one is due."""
    X, W, rec = s.X, s.W, s.rec
    if resumed is None:
        t_begin = 0
        alive = runs[P.in_G(X[runs], np.full(runs.size, t0))] if initial_check else runs
        ended0 = np.setdiff1d(runs, alive)
        s.exit_times[ended0] = 0
        s.censored[ended0] = False
    else:
        t_begin, alive = resumed
    const = P.constant_yield
    for t in range(t_begin, max_steps):
        if alive.size == 0:
            break
        XA, WA = X[alive], W[alive]
        TA = np.full(alive.size, t0 + t, dtype=np.int64)
        tic = time.perf_counter()
        UA = _controls(controller(XA, TA, WA) if P.stochastic else controller(XA, TA), alive.size, P.p, t0 + t)
        if s.step_times is not None:
            dt = time.perf_counter() - tic
            for i in alive[rec.mask[alive]]:
                s.step_times[int(i)].append(dt)
        r = s.streams.draw(t, alive) if s.streams is not None else None
        if const is None:
            s.totals[alive] += P.yields(XA, UA)
        Y, Wn, modes = P.advance(XA, UA, TA, WA, r)
        rec.step(t, alive, XA, UA, WA, modes)
        X[alive], W[alive] = Y, Wn
        out = ~P.in_G(Y, TA + 1)
        ended = alive[out]
        s.exit_times[ended] = t + 1
        s.censored[ended] = False
        alive = alive[~out]
        if X.shape[0] == 1:
            pb.update(1)
        elif ended.size:
            pb.update(ended.size)
        if save is not None and alive.size and t + 1 < max_steps:
            save(t + 1, alive)


def _blocked_run(problem, x0, max_steps: int, record_every: int, progress: bool, kernel) -> Trajectory:
    """A compiled closed loop run in blocks of about a million steps: ``kernel(x, t_done, n)`` runs at most n
    steps from x and returns (tau, exited, recorded states, their times, recorded control indices)."""
    t_start = time.perf_counter()
    block = max(record_every, (1 << 20) // record_every * record_every)
    parts_t, parts_x, parts_j = [], [], []
    x, done, exited = np.asarray(x0, dtype=np.float64), 0, False
    with bar(max_steps, enabled=progress, desc="simulation", unit="step") as pb:
        while True:
            n = min(block, max_steps - done)
            tau, exited, X, T, J = kernel(x, done, n)
            pb.update(int(tau))
            last = exited or done + tau >= max_steps
            keep = len(T) if last else len(T) - 1  # the block's final state opens the next block
            parts_t.append(T[:keep] + done)
            parts_x.append(X[:keep])
            parts_j.append(J[:keep])
            done += int(tau)
            x = X[-1].copy()
            if last:
                break
    T, X, J = np.concatenate(parts_t), np.concatenate(parts_x), np.concatenate(parts_j)
    U = np.full((len(J), problem.p), np.nan)
    U[J >= 0] = problem.U.points[J[J >= 0]]
    status = Status.EXITED if exited else Status.CENSORED
    return Trajectory(t=T, states=X, controls=U, exit_time=done, status=status, message=_run_message(status, done),
                      total_yield=float(problem.constant_yield * done), wall_time=time.perf_counter() - t_start,
                      nit=done)


def _value_domain(problem, box):
    """(C, b) of G and (Cv, bv) of where the value is used: G, and the box (lower, upper) where one is given."""
    C, b = polytope_form(problem.G)
    if box is None:
        return C, b, C, b
    eye = np.eye(problem.n)
    return C, b, np.vstack([C, eye, -eye]), np.concatenate([b, box[1], -box[0]])


def compiled_greedy_run(policy, x0, max_steps: int, t0: int, record_every: int, progress: bool) -> Trajectory:
    """The compiled closed loop of a greedy policy (2.7) on its own problem (jit_dynamics, Box or Polytope G,
    constant yield), run in blocks of about a million steps through the policy's kernel backend."""
    problem = policy.problem
    vf = policy.value_function
    # the interpolant's domain: G, and the grid box where it is 0 beyond the grid
    box = (vf.grid.lower, vf.grid.upper) if vf.beyond_grid == "zero" else None
    C, b, Cv, bv = _value_domain(problem, box)

    def kernel(x, done, n):
        return vf.backend.simulate_greedy(
            problem.jit_dynamics, x, t0 + done, problem.U.points, policy.order, problem.constant_yield, vf.values,
            vf.arrays, method_code(vf.method), C, b, Cv, bv, n, record_every, policy.tie_tol)

    return _blocked_run(problem, x0, max_steps, record_every, progress, kernel)


def compiled_kriging_run(policy, x0, max_steps: int, t0: int, record_every: int, progress: bool) -> Trajectory:
    """The compiled closed loop of the greedy policy (2.40) of a Kriging V~ (:class:`dcoc.policy.ApproximatePolicy` with
    an approximator that has a ``compiled_form``), V~ = 0 outside G and the policy's box, as the NumPy loop."""
    from .kernels.cpu import simulate_kriging_greedy

    problem = policy.problem
    gamma, P = policy.approximator.compiled_form()
    C, b, Cv, bv = _value_domain(problem, policy.box)

    def kernel(x, done, n):
        return simulate_kriging_greedy(problem.jit_dynamics, x, t0 + done, problem.U.points, policy.order,
                                       problem.constant_yield, gamma, P, C, b, Cv, bv, n, record_every,
                                       policy.tie_tol)

    return _blocked_run(problem, x0, max_steps, record_every, progress, kernel)


def _run_message(status, tau) -> str:
    if status == Status.EXITED:
        return f"left G after {int(tau)} steps"
    return f"still in G after {int(tau)} steps (censored: the exit time is a lower bound)"

