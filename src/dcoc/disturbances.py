"""Disturbance models of Chapter 4.

- :class:`MarkovChain`: a finite chain (W, P_W), (4.2)-(4.3);
- :class:`StateDependentChain`: P_W(w' | w, x), one matrix per region of the state space (Section 4.6.2);
- :class:`ModeModel`: the hybrid modes theta of Section 4.5.2, P_theta(p | nn(x), nn(u), w) of (4.59) with the
  nearest-neighbour operator (4.55), and optionally mode-dependent transitions P_W(w' | w, p).

Every model exposes its transitions as one stacked table of rows (``table``, shape (R, |W|)) and a rule that
picks the row for (x, w, p); the solvers and the Monte-Carlo simulation use only that.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .validation import check_int

__all__ = ["MarkovChain", "StateDependentChain", "ModeModel", "nearest_neighbor", "check_stochastic_matrix"]


def check_stochastic_matrix(P, n: int, tol: float, name: str = "P") -> np.ndarray:
    """P as a float array of shape (n, n), non-negative, rows summing to 1 within ``tol``; errors name the row."""
    if isinstance(tol, bool) or not (isinstance(tol, (int, float, np.floating)) and np.isfinite(tol)
                                     and 0 <= tol < 0.01):
        raise ValueError(f"tol must be a number in [0, 0.01) (the rows of a stochastic matrix sum to 1 within it), "
                         f"got {tol!r}")
    P = np.asarray(P, dtype=float)
    if P.shape != (n, n):
        raise ValueError(f"{name} must be square of size |W| = {n}, got shape {P.shape}")
    if not np.isfinite(P).all():
        raise ValueError(f"{name} must be finite")
    neg = np.argwhere(P < 0)
    if neg.size:
        i, j = neg[0]
        raise ValueError(f"{name} has a negative entry in row {i}: {name}[{i}, {j}] = {P[i, j]}")
    sums = P.sum(axis=1)
    bad = np.nonzero(np.abs(sums - 1.0) > tol)[0]
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"row {i} of {name} sums to {sums[i]:.12g}, not 1 (tolerance {tol:g})")
    return P


def _values(values) -> np.ndarray:
    W = np.asarray(values, dtype=float)
    if W.ndim == 1:
        W = W[:, None]
    if W.ndim != 2 or W.shape[0] == 0:
        raise ValueError(f"values must have shape (|W|,) or (|W|, q) with |W| >= 1, got {np.shape(values)}")
    if not np.isfinite(W).all():
        raise ValueError("values must be finite")
    return W


def _sample_rows(cum: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF sampling: for cumulative rows cum (N, K) and uniforms u (N,), the index per row."""
    return np.minimum((cum <= u[:, None]).sum(axis=1), cum.shape[1] - 1)


class MarkovChain:
    """Values W (|W|, q) (or (|W|,) for scalar disturbances) and transitions P[i, j] = P_W(w_j | w_i).

    P must be square of size |W|, non-negative, each row summing to 1 within ``tol``."""

    state_dependent = False

    def __init__(self, values, P, tol: float = 1e-9):
        W = _values(values)
        self.values, self.P, self.tol = W, check_stochastic_matrix(P, W.shape[0], tol), float(tol)

    def __len__(self) -> int:
        return self.values.shape[0]

    @property
    def table(self) -> np.ndarray:
        return self.P

    def rows(self, x, w) -> np.ndarray:
        """Row of ``table`` for current states x (N, n) and disturbance indices w (N,)."""
        return np.asarray(w, dtype=np.int64)

    def sample_path(self, w0: int, steps: int, rng) -> np.ndarray:
        """Indices w_0 .. w_steps of one path started in index w0."""
        cum = np.cumsum(self.P, axis=1)
        out = np.empty(steps + 1, dtype=np.int64)
        out[0] = w0
        u = rng.random(steps)
        for t in range(steps):
            out[t + 1] = _sample_rows(cum[out[t]][None], u[t:t + 1])[0]
        return out

    def stationary(self) -> np.ndarray:
        """A stationary distribution (left eigenvector for eigenvalue 1, normalized)."""
        vals, vecs = np.linalg.eig(self.P.T)
        v = np.real(vecs[:, np.argmin(np.abs(vals - 1.0))])
        return v / v.sum()

    def describe(self) -> dict:
        return {"type": "MarkovChain", "values": self.values.tolist(), "P": self.P.tolist()}


class StateDependentChain:
    """P_W(w' | w, x): ``matrices[r]`` is the transition matrix of region r, and ``region(x)`` maps states
    (N, n) to region indices (N,) in 0 .. R-1. Replaces P_W(w' | w) in (4.18) (Section 4.6.2)."""

    state_dependent = True

    def __init__(self, values, matrices, region: Callable[[np.ndarray], np.ndarray], tol: float = 1e-9,
                 region_names=None):
        W = _values(values)
        mats = list(matrices)
        if not mats:
            raise ValueError("matrices must hold at least one transition matrix")
        if not callable(region):
            raise TypeError(f"region must be a callable region(x) -> indices, got {type(region).__name__}")
        self.matrices = np.stack([check_stochastic_matrix(P, W.shape[0], tol, f"matrices[{r}]")
                                  for r, P in enumerate(mats)])
        self.values, self.region, self.tol = W, region, float(tol)
        self.region_names = list(region_names) if region_names is not None else [str(r) for r in range(len(mats))]

    def __len__(self) -> int:
        return self.values.shape[0]

    @property
    def table(self) -> np.ndarray:
        return self.matrices.reshape(-1, len(self))

    def region_of(self, x) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        r = np.asarray(self.region(x))
        if r.shape != x.shape[:-1]:
            raise ValueError(f"region(x) must return one index per state, shape {x.shape[:-1]}, got {r.shape}")
        if r.size and (r.min() < 0 or r.max() >= len(self.matrices) or not np.all(r == np.round(r))):
            raise ValueError(f"region(x) must return integers in 0 .. {len(self.matrices) - 1}, got values "
                             f"{np.unique(r)[:5].tolist()}")
        return r.astype(np.int64)

    def rows(self, x, w) -> np.ndarray:
        return self.region_of(x) * len(self) + np.asarray(w, dtype=np.int64)

    def describe(self) -> dict:
        return {"type": "StateDependentChain", "values": self.values.tolist(),
                "matrices": self.matrices.tolist(), "regions": self.region_names}


def nearest_neighbor(points, support) -> np.ndarray:
    """The nearest-neighbour operator (4.55): each row of ``points`` (N, d) mapped onto ``support``.

    ``support`` is a :class:`dcoc.Grid` (the nearest point of a rectilinear grid is the per-axis nearest) or an
    array of points (K, d) (ties go to the first)."""
    from .grid import Grid

    P = np.atleast_2d(np.asarray(points, dtype=float))
    if isinstance(support, Grid):
        if P.shape[-1] != support.ndim:
            raise ValueError(f"points have dimension {P.shape[-1]}, the support grid {support.ndim}")
        out = np.empty_like(P)
        for i, ax in enumerate(support.axes):
            j = np.clip(np.searchsorted(ax, P[:, i]), 1, max(ax.size - 1, 1))
            if ax.size == 1:
                out[:, i] = ax[0]
                continue
            lo, hi = ax[j - 1], ax[j]
            out[:, i] = np.where(P[:, i] - lo <= hi - P[:, i], lo, hi)
        return out
    S = np.atleast_2d(np.asarray(support, dtype=float))
    if S.shape[-1] != P.shape[-1]:
        raise ValueError(f"points have dimension {P.shape[-1]}, the support {S.shape[-1]}")
    d2 = ((P[:, None, :] - S[None, :, :]) ** 2).sum(axis=-1)
    return S[np.argmin(d2, axis=1)]


class ModeModel:
    """The hybrid modes of Section 4.5.2: theta in {0, .., n_modes - 1} with probabilities (4.59)
    P_theta(p | nn_G~(x), nn_U~(u), w) and, optionally, mode-dependent transitions P_W(w' | w, p).

    ``probabilities(x, u, w_values)`` returns shape (N, n_modes), rows summing to 1; it is evaluated at
    nn_G~(x) and nn_U~(u), with ``x_support`` and ``u_support`` the discrete sets G~ and U~ (a Grid or a point
    array; None: used as given). ``transitions`` (n_modes, |W|, |W|) replaces the chain's P_W, or None to keep it.
    """

    def __init__(self, n_modes: int, probabilities: Callable, transitions=None, *, x_support=None,
                 u_support=None, names=None, tol: float = 1e-9):
        n_modes = check_int(n_modes, "n_modes", 1)
        if not callable(probabilities):
            raise TypeError(f"probabilities must be callable (x, u, w) -> (N, n_modes), got "
                            f"{type(probabilities).__name__}")
        self.n_modes, self.probabilities = int(n_modes), probabilities
        self.transitions = None if transitions is None else np.asarray(transitions, dtype=float)
        self.x_support, self.u_support, self.tol = x_support, u_support, float(tol)
        self.names = list(names) if names is not None else [f"mode {p}" for p in range(self.n_modes)]
        if len(self.names) != self.n_modes:
            raise ValueError(f"names must have n_modes = {self.n_modes} entries, got {len(self.names)}")

    def validate(self, n_w: int) -> None:
        if self.transitions is not None:
            if self.transitions.shape != (self.n_modes, n_w, n_w):
                raise ValueError(f"transitions must have shape (n_modes, |W|, |W|) = ({self.n_modes}, {n_w}, "
                                 f"{n_w}), got {self.transitions.shape}")
            for p in range(self.n_modes):
                check_stochastic_matrix(self.transitions[p], n_w, self.tol, f"transitions[{p}]")

    def probs(self, x, u, w_values) -> np.ndarray:
        """P_theta(. | nn(x), nn(u), w), shape (N, n_modes), checked."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.atleast_2d(np.asarray(u, dtype=float))
        xs = x if self.x_support is None else nearest_neighbor(x, self.x_support)
        us = u if self.u_support is None else nearest_neighbor(u, self.u_support)
        pr = np.asarray(self.probabilities(xs, np.broadcast_to(us, (len(xs), us.shape[-1])), w_values),
                        dtype=float)
        if pr.shape != (len(xs), self.n_modes):
            raise ValueError(f"mode probabilities must have shape (N, n_modes) = ({len(xs)}, {self.n_modes}), "
                             f"got {pr.shape}")
        if not np.isfinite(pr).all() or (pr < 0).any() or np.any(np.abs(pr.sum(axis=1) - 1) > self.tol):
            i = int(np.argmax(~np.isfinite(pr).all(axis=1) | (pr < 0).any(axis=1)
                              | (np.abs(pr.sum(axis=1) - 1) > self.tol)))
            raise ValueError(f"mode probabilities at state {xs[i].tolist()} are {pr[i].tolist()}: they must be "
                             f">= 0 and sum to 1")
        return pr

    def describe(self) -> dict:
        return {"type": "ModeModel", "n_modes": self.n_modes, "names": self.names,
                "transitions": None if self.transitions is None else self.transitions.tolist()}
