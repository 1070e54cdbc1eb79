"""Approximate dynamic programming: proportional-feedback VI (2.25) / (4.35) on a training set instead of a grid,
with any approximator of :mod:`dcoc.approximators` (Algorithm 2.1, Section 2.4; Algorithm 4.1, Section 4.5.3).

One iteration n -> n + 1 (``nit`` counts them):

    e_n(x) = max_u { g(x, u) + V~_n(f(x, u)) } - V_train,x   (or - V~_n(x), ``residual="prediction"``)   (2.25)
    e_n(x, w) = max_u { g + sum_p P_theta sum_q V~_n(f(x, u, w, p), w_q) P_W(w_q | w, p) } - V_train,(x,w)   (4.64)
    V_train <- V_train + k e_n;  V~_{n+1} <- fit (Algorithm 2.1, line 9) or, with ``batch_size`` n_mb, one
    mini-batch update per block of n_mb training points in order (Algorithm 4.1, lines 6-12)

with V~ = 0 outside G (2.38). The maximand is the greedy policy's own (:meth:`ApproximatePolicy.q_values`), so the
training targets and the policy (2.40) / (4.61) cannot drift apart. e_n is evaluated with V~_n for all training
points before the updates of iteration n (the reading of Algorithm 4.1, whose line 9 uses e~_n while line 11
builds V~_{n+1}). ``max_error[i]`` is max |e| of V~_{i+1}; ``info['e0']`` that of V~_0. The iteration stops when
max |e_n| <= eps (or by Algorithm 4.1's modified rule, ``stop="modified"``), diverges, reaches max_iter or is
interrupted (Ctrl-C keeps the last completed fit); checkpoints hold V_train and the approximator's state.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..grid import Grid, lhs
from ..policy import ApproximatePolicy, StochasticApproximatePolicy
from ..problem import Problem, StochasticProblem
from ..result import SolveResult, Status
from ..validation import check_int
from .engine import ModifiedTolerance, Monitor, Tolerance, iterate, read_checkpoint
from .settings import ADPSettings, RunOptions, apply_overrides

__all__ = ["ADPResult", "adp_value_iteration", "training_set", "stochastic_training_set"]


def training_set(a, b, q, n_lhs: int = 0, seed: int = 0) -> np.ndarray:
    """G~ = GD(a, b, q) union lhs(n_lhs) in the box [a, b] (2.69)-(2.70), seeded (Section 2.6.2). An entry q_i = 0
    is read as one level at a_i (the LEO state theta of Section 2.6.2.2 that the problem does not depend on)."""
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    q = np.atleast_1d(np.asarray(q))
    if not (a.shape == b.shape == q.shape) or a.ndim != 1:
        raise ValueError(f"a, b and q must be vectors of one length, got {a.shape}, {b.shape}, {q.shape}")
    q = [check_int(v, "q", low=0) for v in q]
    axes = [np.array([lo]) if k <= 1 else np.linspace(lo, hi, k) for lo, hi, k in zip(a, b, q)]
    X = Grid(axes).points()
    n_lhs = check_int(n_lhs, "n_lhs", low=0)
    if n_lhs:
        X = np.vstack([X, lhs(n_lhs, a, b, seed=seed)])
    return X


def stochastic_training_set(n_train: int, lower, upper, n_disturbances: int, seed: int = 0):
    """X_train of Algorithm 4.1, line 1: n_train states by Latin-hypercube sampling of the box [lower, upper] and
    disturbance indices drawn uniformly from 0 .. |W| - 1, seeded. Returns (X (n_train, n), w (n_train,))."""
    n_train = check_int(n_train, "n_train", low=1)
    n_disturbances = check_int(n_disturbances, "n_disturbances", low=1)
    X = lhs(n_train, lower, upper, seed=seed)
    w = np.random.default_rng([seed, 1]).integers(0, n_disturbances, n_train)
    return X, w


@dataclass(kw_only=True, repr=False)
class ADPResult(SolveResult):
    """An approximate value function: the fitted ``approximator``, the training set ``X`` (and disturbance indices
    ``w`` for a stochastic problem), the last training values ``values``, the history ``max_error``."""

    problem: Problem
    approximator: object
    X: np.ndarray
    values: np.ndarray
    w: np.ndarray | None = None
    max_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    info: dict = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return self.nit

    def policy(self, tie_tol: float = 1e-9):
        """The greedy policy (2.40) (or (4.61)) of V~."""
        return _policy(self.problem, self.approximator, self.X, self.settings["beyond_training"], tie_tol)

    def save(self, path) -> None:
        """Save V~ (loaded back by :func:`dcoc.load_solution` with the problem, as its policy)."""
        self.policy().save(path, meta={"solver": "adp_value_iteration", "status": self.status.value,
                                       "iterations": self.nit, "settings": self.settings})

    def _extra_repr(self) -> str:
        return f"max_error={self.max_error[-1] if self.max_error.size else float('nan'):.3g}"


def _policy(problem, approximator, X, beyond_training: str, tie_tol: float = 1e-9):
    """The greedy policy of ``approximator``, with V~ = 0 beyond the training box of X where asked."""
    box = (X.min(axis=0), X.max(axis=0)) if beyond_training == "zero" else None
    cls = StochasticApproximatePolicy if isinstance(problem, StochasticProblem) else ApproximatePolicy
    return cls(problem, approximator, tie_tol, box=box)


def _check_training(problem, X, w):
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != problem.n:
        raise ValueError(f"the training set must have shape (N, {problem.n}), got {X.shape}")
    if X.shape[0] == 0:
        raise ValueError("the training set is empty")
    if not np.isfinite(X).all():
        raise ValueError("the training set must be finite")
    out = ~problem.in_G(X)
    if out.any():
        i = int(np.argmax(out))
        raise ValueError(f"training point {i} ({X[i].tolist()}) lies outside G; V~ = 0 there by (2.38)")
    stochastic = isinstance(problem, StochasticProblem)
    if stochastic:
        if w is None:
            raise ValueError("a stochastic problem needs the disturbance indices w of the training set")
        w = np.asarray(w)
        if w.shape != (X.shape[0],) or not np.issubdtype(w.dtype, np.integer):
            raise ValueError(f"w must be {X.shape[0]} integer disturbance indices, got {w.dtype} {w.shape}")
        if w.min() < 0 or w.max() >= len(problem.disturbance):
            raise ValueError(f"w must lie in 0 .. {len(problem.disturbance) - 1}")
    elif w is not None:
        raise ValueError("w is only for a stochastic problem")
    if getattr(problem, "time_varying", False):
        raise ValueError("ADP here is for time-invariant problems (put time in the state, as vdp1 does)")
    return X, w


def adp_value_iteration(problem: Problem, X, approximator, settings: ADPSettings | None = None, *, w=None,
                        options: RunOptions | None = None, progress: bool = False, callback=None, checkpoint=None,
                        checkpoint_every: float = 60.0, resume: bool = False, **overrides) -> ADPResult:
    """Approximate VI of ``problem`` on the training set ``X`` (N, n) (with disturbance indices ``w`` (N,) for a
    :class:`dcoc.StochasticProblem`) with ``approximator`` (see :mod:`dcoc.approximators`; it is fitted in
    place). settings : :class:`dcoc.dp.ADPSettings` or its fields as keywords. Returns an :class:`ADPResult`."""
    X, w = _check_training(problem, X, w)
    settings = apply_overrides(ADPSettings, settings, overrides, "adp_value_iteration")
    options = options or RunOptions(progress=progress, callback=callback, checkpoint=checkpoint,
                                    checkpoint_every=checkpoint_every, resume=resume)
    N = X.shape[0]
    nb = settings.batch_size
    if nb is not None and N % nb:
        raise ValueError(f"the training set size {N} must be a multiple of batch_size = {nb} (Algorithm 4.1)")
    stochastic = w is not None
    t0 = time.perf_counter()
    policy = _policy(problem, approximator, X, settings.beyond_training)
    inputs = policy.features(X, w) if stochastic else X

    def fit(V):
        if nb is None:
            approximator.fit(inputs, V)
        else:
            for _ in range(settings.passes):
                for s in range(0, N, nb):
                    approximator.update(inputs[s:s + nb], V[s:s + nb])

    def residual(V):
        Q = policy.q_values(X, w) if stochastic else policy.q_values(X)
        return Q.max(axis=1) - (V if settings.residual == "train" else approximator.predict(inputs))

    V = np.full(N, settings.initial)
    prepare = getattr(approximator, "prepare", None)
    if prepare is not None:
        prepare(inputs)
    fit(V)  # V~_0 (Algorithm 2.1, line 4; for Algorithm 4.1 the zero network is refined by the first updates)
    meta = {"solver": "adp_value_iteration", "problem": problem.name, "grid_shape": [N, problem.n],
            "states": N, "settings": settings.record(), "approximator": approximator.record(),
            "fingerprint": problem.fingerprint() if options.checkpoint is not None else None}
    meta["approximator"].pop("theta", None)  # found by the first fit; the checkpoint's own arrays hold it
    n0, errs = 0, []

    def checkpoint_arrays(V):
        """What a checkpoint holds: V_train and the approximator's state."""
        return {"V": V, **{f"s_{k}": np.asarray(v, float) for k, v in approximator.state().items()}}

    if options.resume and os.path.exists(options.checkpoint):
        arrays, n0, errs, _, _ = read_checkpoint(options.checkpoint, meta, checkpoint_arrays(V),
                                                 resumable=settings.RESUMABLE)
        V = arrays.pop("V")
        approximator.restore({k[2:]: v for k, v in arrays.items()})
    e = residual(V)
    e0 = float(np.abs(e).max())
    it = {"V": V, "e": e, "prev": None}
    modified = settings.stop == "modified"

    def step():
        if modified:
            it["prev"] = (approximator.copy(), it["V"].copy())
        it["V"] = it["V"] + settings.gain * it["e"]
        fit(it["V"])
        it["e"] = residual(it["V"])
        return float(np.abs(it["e"]).max()), float(settings.gain * it["e"].sum())

    base = Tolerance(settings.eps, settings.threshold)
    stop = ModifiedTolerance(base, settings.near, settings.blowup, settings.blowup_after) if modified else base
    monitor = Monitor(options, settings.max_iter, n0, "ADP", lambda: checkpoint_arrays(it["V"]), meta)
    monitor.errs, monitor.dvs = errs, [0.0] * len(errs)
    done0 = base(0, e0) if n0 == 0 else None
    if done0 is not None and done0[0] == Status.CONVERGED:  # V~_0 already passes
        (status, message), n = done0, 0
    else:
        status, message, n = iterate(step, stop, n0=n0, max_iter=settings.max_iter, monitor=monitor)
    approx, V = approximator, it["V"]
    if modified and stop.rollback and it["prev"] is not None:
        approx, V = it["prev"]
    return ADPResult(problem=problem, approximator=approx, X=X, w=w, values=V, status=status, message=message,
                     nit=n, max_error=np.asarray(errs), wall_time=time.perf_counter() - t0,
                     settings=settings.record(),
                     info={"solver": "adp_value_iteration", "e0": e0, "training_points": N,
                           "approximator": approx.record()})
