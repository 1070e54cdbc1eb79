"""Disturbance models: a finite Markov chain (W, P_W) of (4.2)-(4.3)."""

from __future__ import annotations

import numpy as np

__all__ = ["MarkovChain"]


class MarkovChain:
    """Values W (|W|, q) (or (|W|,) for scalar disturbances) and transitions P[i, j] = P_W(w_j | w_i).

    P must be square of size |W|, non-negative, each row summing to 1 within ``tol``."""

    def __init__(self, values, P, tol: float = 1e-9):
        W = np.asarray(values, dtype=float)
        if W.ndim == 1:
            W = W[:, None]
        if W.ndim != 2 or W.shape[0] == 0:
            raise ValueError(f"values must have shape (|W|,) or (|W|, q) with |W| >= 1, got {np.shape(values)}")
        if not np.isfinite(W).all():
            raise ValueError("values must be finite")
        P = np.asarray(P, dtype=float)
        if P.shape != (W.shape[0], W.shape[0]):
            raise ValueError(f"P must be square of size |W| = {W.shape[0]}, got shape {P.shape}")
        if not np.isfinite(P).all():
            raise ValueError("P must be finite")
        neg = np.argwhere(P < 0)
        if neg.size:
            i, j = neg[0]
            raise ValueError(f"P has a negative entry in row {i}: P[{i}, {j}] = {P[i, j]}")
        sums = P.sum(axis=1)
        bad = np.nonzero(np.abs(sums - 1.0) > tol)[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"row {i} of P sums to {sums[i]:.12g}, not 1 (tolerance {tol:g})")
        self.values, self.P, self.tol = W, P, float(tol)

    def __len__(self) -> int:
        return self.values.shape[0]

    def sample_path(self, w0: int, steps: int, rng) -> np.ndarray:
        """Indices w_0 .. w_steps of one path started in index w0."""
        cum = np.cumsum(self.P, axis=1)
        out = np.empty(steps + 1, dtype=np.int64)
        out[0] = w0
        u = rng.random(steps)
        for t in range(steps):
            out[t + 1] = min(int(np.searchsorted(cum[out[t]], u[t], side="right")), len(self) - 1)
        return out

    def describe(self) -> dict:
        return {"type": "MarkovChain", "values": self.values.tolist(), "P": self.P.tolist()}
