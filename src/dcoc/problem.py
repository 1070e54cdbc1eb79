"""The deterministic DCOC problem (2.1)-(2.3): dynamics f, constraint set G, controls U, yield g.

Maximize J(x0, pi) = sum_{t < tau} g(x_t, u_t), tau the first exit time from G (2.2).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .disturbances import MarkovChain, ModeModel, StateDependentChain
from .sets import ConstraintSet, as_constraint_set, as_controls

__all__ = ["Problem", "StochasticProblem", "fingerprint_differences"]


def _probe_fractions(count: int, n: int) -> np.ndarray:
    """A fixed Halton sequence in [0, 1)^n (bases: the first n primes), the same on every machine."""
    primes, k = [], 2
    while len(primes) < n:
        if all(k % q for q in primes):
            primes.append(k)
        k += 1
    out = np.zeros((count, n))
    for j, base in enumerate(primes):
        for i in range(count):
            f, r, m = 1.0, 0.0, i + 1
            while m:
                f /= base
                r += f * (m % base)
                m //= base
            out[i, j] = r
    return out


def _digest(values) -> str:
    """A SHA-256 digest of numbers rounded to 10 significant digits (NaN and inf kept as such)."""
    import hashlib

    text = ",".join(f"{v:.10g}" for v in np.asarray(values, dtype=float).ravel())
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def fingerprint_differences(mine: dict, theirs: dict) -> list[str]:
    """The keys in which two problem fingerprints differ (what a refusal names)."""
    return [k for k in sorted(set(mine) | set(theirs)) if mine.get(k) != theirs.get(k)]


class Problem:
    """A DCOC problem with vectorized callables.

    Parameters
    ----------
    dynamics : callable
        ``f(x, u)`` (or ``f(x, u, t)`` if ``time_varying``) with x of shape (..., n), u of shape (..., p)
        and t an integer array broadcastable to x.shape[:-1]; returns the successor states, shape (..., n).
    G : Box, Polytope or Predicate
        The set to stay in; the value is 0 outside it, (2.25).
    U : FiniteControls or array (m, p)
        The finite set of admissible controls.
    yield_fn : callable, number or None
        The yield ``g(x, u) >= 0`` (vectorized, returns shape x.shape[:-1]); None or 1 means g = 1
        (maximize the exit time).
    jit_dynamics : numba function, optional
        ``step(x, u, t, out)`` on 1-D float64 arrays writing f(x, u[, t]) into ``out``; enables the compiled
        closed-loop simulation. It must agree with ``dynamics`` (checked on probe points).
    """

    def __init__(self, dynamics: Callable, G: ConstraintSet, U, yield_fn=None, *, time_varying: bool = False,
                 jit_dynamics=None, name: str = "problem", state_names=None, dt: float | None = None):
        if not callable(dynamics):
            raise TypeError(f"dynamics must be a callable f(x, u), got {type(dynamics).__name__}")
        self.G = as_constraint_set(G)
        self.U = as_controls(U)
        self.n, self.p = self.G.ndim, self.U.ndim
        self.dynamics = dynamics
        self.time_varying = bool(time_varying)
        self.name = str(name)
        self.dt = dt
        if state_names is not None:
            state_names = [str(s) for s in state_names]
            if len(state_names) != self.n:
                raise ValueError(f"state_names must have {self.n} entries, got {len(state_names)}")
        self.state_names = state_names or [f"x{i + 1}" for i in range(self.n)]

        self.unit_yield = False
        self.constant_yield: float | None = None
        if yield_fn is None:
            self.constant_yield, self.unit_yield = 1.0, True
            self._yield = None
        elif np.isscalar(yield_fn) and not callable(yield_fn):
            c = float(yield_fn)
            if not (np.isfinite(c) and c >= 0):
                raise ValueError(f"yield_fn must be >= 0 and finite, got {yield_fn}")
            self.constant_yield, self.unit_yield, self._yield = c, c == 1.0, None
        elif callable(yield_fn):
            self._yield = yield_fn
        else:
            raise TypeError(f"yield_fn must be a callable g(x, u), a number or None, got {type(yield_fn).__name__}")

        self._probe = self._probe_points()
        self._check_dynamics()
        self.jit_dynamics = jit_dynamics
        if jit_dynamics is not None:
            from .kernels import is_compiled

            if not is_compiled(jit_dynamics):
                raise TypeError("jit_dynamics must be compiled: decorate step(x, u, t, out) with @dcoc.kernels.jit, "
                                f"got {type(jit_dynamics).__name__}")
            self._check_jit_dynamics()

    # -- evaluation -------------------------------------------------------------------------------
    def step(self, x, u, t=None) -> np.ndarray:
        """f(x, u[, t]) for arrays of states and controls with matching leading shapes."""
        if self.time_varying:
            if t is None:
                raise ValueError(f"problem {self.name!r} is time-varying: step needs t")
            return self.dynamics(x, u, t)
        return self.dynamics(x, u)

    def in_G(self, x) -> np.ndarray:
        return self.G.contains(x)

    def yield_value(self, x, u) -> np.ndarray:
        """g(x, u), shape x.shape[:-1]."""
        x = np.asarray(x, dtype=float)
        if self._yield is None:
            return np.full(x.shape[:-1], self.constant_yield)
        return np.asarray(self._yield(x, u), dtype=float)

    # -- validation -------------------------------------------------------------------------------
    def _probe_points(self) -> np.ndarray:
        """States at which the callables are checked: as many as can never be mistaken for the state dimension
        (2, or 3 when n = 2: with two probe states ``x[0]`` has the shape of ``x[..., 0]``)."""
        lo, hi = self._probe_box()
        fractions = [0.25, 0.5, 0.75] if self.n == 2 else [0.25, 0.75]
        return np.stack([lo + f * (hi - lo) for f in fractions])

    def _probe_controls(self) -> np.ndarray:
        pts = self.U.points
        return pts[np.linspace(0, len(pts) - 1, len(self._probe)).round().astype(int)]

    def _probe_step(self, x, u):
        """f at the probe points (the base problem: t = 0)."""
        return self.step(x, u, np.zeros(len(x), dtype=np.int64))

    def _check_dynamics(self) -> None:
        x, u = self._probe, self._probe_controls()
        try:
            out = self._probe_step(x, u)
        except Exception as exc:  # report where the bad input comes from
            raise TypeError(f"dynamics failed on probe states of shape {x.shape} and controls of shape {u.shape}"
                            f" ({'f(x, u, t)' if self.time_varying else 'f(x, u)'}): {exc!r}") from exc
        out = np.asarray(out)
        if out.shape != x.shape:
            raise ValueError(f"dynamics must return an array of shape (..., {self.n}) like x: for x of shape "
                             f"{x.shape} and u of shape {u.shape} it returned shape {out.shape}")
        if not np.issubdtype(out.dtype, np.number):
            raise TypeError(f"dynamics must return numbers, got dtype {out.dtype}")
        if self._yield is not None:
            try:
                gv = np.asarray(self._yield(x, u), dtype=float)
            except Exception as exc:
                raise TypeError(f"yield_fn failed on probe states: {exc!r}") from exc
            if gv.shape != (len(x),):
                raise ValueError(f"yield_fn must return shape x.shape[:-1] = ({len(x)},), got {gv.shape}")
            if not np.all(np.isfinite(gv)) or np.any(gv < 0):
                raise ValueError(f"yield_fn must be finite and >= 0, got {gv}")

    def _check_jit_dynamics(self) -> None:
        x, u = self._probe, self._probe_controls()
        ref = np.asarray(self.step(x, u, np.zeros(len(x), dtype=np.int64)), dtype=float)
        out = np.empty(self.n)
        for i in range(len(x)):
            self.jit_dynamics(np.ascontiguousarray(x[i]), np.ascontiguousarray(u[i]), 0, out)
            if not np.allclose(out, ref[i], rtol=1e-9, atol=1e-12):
                raise ValueError(f"jit_dynamics disagrees with dynamics at probe state {x[i]}: {out} vs {ref[i]}")

    def fingerprint(self) -> dict:
        """What identifies this problem in a saved solution or a checkpoint: its sets and controls, and digests of
        f, g and the membership of G at 64 fixed quasi-random states in G's bounding box for (up to 32 of) the
        controls, to 10 significant digits. Two problems with the same name but other dynamics, yield or G
        differ here; :func:`fingerprint_differences` says where."""
        lo, hi = self._probe_box()
        X = lo + (hi - lo) * _probe_fractions(64, self.n)
        U = self.U.points[np.unique(np.linspace(0, len(self.U) - 1, min(32, len(self.U))).round().astype(int))]
        XX, UU = np.repeat(X, len(U), axis=0), np.tile(U, (len(X), 1))
        fx = np.asarray(self._probe_step(XX, UU), dtype=float)
        gx = self.yield_value(XX, UU)
        return {
            "name": self.name,
            "n": self.n,
            "p": self.p,
            "time_varying": self.time_varying,
            "G": self.G.describe(),
            "U": self.U.points.tolist(),
            "dynamics": _digest(fx),
            "yield": _digest(gx),
            "G_membership": _digest(self.G.contains(X).astype(float)),
        }

    def _probe_box(self):
        lo, hi = self.G.bounds()
        lo = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 1.0, 0.0))
        hi = np.where(np.isfinite(hi), hi, lo + 1.0)
        return lo, hi

    def __repr__(self) -> str:
        return f"Problem({self.name!r}, n={self.n}, p={self.p}, |U|={len(self.U)}, G={self.G!r})"


class StochasticProblem(Problem):
    """A stochastic DCOC problem (4.1): x_{t+1} = f(x_t, u_t, w_t) with w_t from a finite chain (4.2)-(4.3),
    or the hybrid problem (4.58): x_{t+1} = f(x_t, u_t, w_t, theta_t) with modes from a :class:`ModeModel`.

    ``dynamics(x, u, w)`` (or ``dynamics(x, u, w, theta)`` with ``modes``) takes disturbance values w of shape
    (..., q) (rows of the chain's values) and integer modes theta of shape (...). ``disturbance`` is a
    :class:`MarkovChain` or a :class:`StateDependentChain` (P_W(w' | w, x), Section 4.6.2)."""

    def __init__(self, dynamics, G, U, disturbance, yield_fn=None, *, modes: ModeModel | None = None,
                 name: str = "stochastic problem", state_names=None, dt: float | None = None):
        if not isinstance(disturbance, (MarkovChain, StateDependentChain)):
            raise TypeError(f"disturbance must be a dcoc.MarkovChain or dcoc.StateDependentChain, got "
                            f"{type(disturbance).__name__}")
        if modes is not None:
            if not isinstance(modes, ModeModel):
                raise TypeError(f"modes must be a dcoc.ModeModel or None, got {type(modes).__name__}")
            modes.validate(len(disturbance))
            if modes.transitions is not None and disturbance.state_dependent:
                raise ValueError("mode-dependent transitions and a state-dependent chain cannot be combined: "
                                 "give the modes no transitions, or a MarkovChain")
        self.disturbance, self.modes = disturbance, modes
        super().__init__(dynamics, G, U, yield_fn, name=name, state_names=state_names, dt=dt)

    @property
    def n_modes(self) -> int:
        """Number of branches of the expectation (4.60): the modes, or 1 without a mode model."""
        return 1 if self.modes is None else self.modes.n_modes

    def step(self, x, u, w=None, theta=None) -> np.ndarray:
        if w is None:
            raise ValueError(f"problem {self.name!r} is stochastic: step needs the disturbance values w")
        if self.modes is None:
            return self.dynamics(x, u, w)
        if theta is None:
            raise ValueError(f"problem {self.name!r} is hybrid: step needs the modes theta")
        return self.dynamics(x, u, w, theta)

    def successors(self, x, u, w_index, mode: int | np.ndarray = 0) -> np.ndarray:
        """f(x, u, w, theta) for disturbance indices ``w_index`` (N,) (and modes)."""
        wv = self.disturbance.values[np.asarray(w_index, dtype=np.int64)]
        wv = np.broadcast_to(wv, x.shape[:-1] + wv.shape[-1:])
        th = np.broadcast_to(np.asarray(mode, dtype=np.int64), x.shape[:-1])
        return np.asarray(self.step(x, u, wv, th), dtype=float)

    @property
    def transition_table(self) -> np.ndarray:
        """All transition rows P_W(. | w, x, p) stacked, shape (R, |W|); see :meth:`transition_rows`."""
        if self.modes is not None and self.modes.transitions is not None:
            return self.modes.transitions.reshape(-1, len(self.disturbance))
        return self.disturbance.table

    def transition_rows(self, x, w_index, mode: int | np.ndarray = 0) -> np.ndarray:
        """Row of :attr:`transition_table` for each current (x, w, theta)."""
        w_index = np.asarray(w_index, dtype=np.int64)
        if self.modes is not None and self.modes.transitions is not None:
            return np.asarray(mode, dtype=np.int64) * len(self.disturbance) + w_index
        return np.broadcast_to(self.disturbance.rows(x, w_index), np.shape(x)[:-1])

    def mode_probabilities(self, x, u, w_index) -> np.ndarray:
        """P_theta(p | nn(x), nn(u), w) of (4.59), shape (N, n_modes); ones without a mode model."""
        x = np.atleast_2d(x)
        if self.modes is None:
            return np.ones((x.shape[0], 1))
        wv = self.disturbance.values[np.broadcast_to(np.asarray(w_index, dtype=np.int64), x.shape[:-1])]
        return self.modes.probs(x, u, wv)

    def _probe_step(self, x, u):
        return self.successors(x, u, np.zeros(len(x), dtype=np.int64), 0)

    def _check_dynamics(self) -> None:
        super()._check_dynamics()
        x, u = self._probe, self._probe_controls()
        zero = np.zeros(len(x), dtype=np.int64)
        self.transition_rows(x, zero)
        self.mode_probabilities(x, u, zero)

    def with_disturbance(self, i: int, mode: int = 0) -> Problem:
        """The deterministic problem with w fixed to the chain's i-th value (and theta to ``mode``)."""
        def f(x, u):
            return self.successors(x, u, np.full(x.shape[:-1], i, dtype=np.int64), mode)

        return Problem(f, self.G, self.U, self._yield if self._yield is not None else self.constant_yield,
                       name=f"{self.name}[w{i},p{mode}]")

    def fingerprint(self) -> dict:
        fp = super().fingerprint()
        fp["disturbance"] = self.disturbance.describe()
        if self.modes is not None:
            fp["modes"] = self.modes.describe()
        return fp
