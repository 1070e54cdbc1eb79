"""Linear time-varying DCOC models for mathematical programming, Section 3.2.1: x_{t+1} = A_t x_t + B_t u_t + d_t
(3.7) with polyhedral G_t = {C_s,t x <= b_s,t} (3.2) and U_t = {C_c,t u <= b_c,t} (3.1).

Optionally auxiliary variables zeta_t >= |u_t| (elementwise; (3.32)-(3.34)) enter the dynamics through
``B_abs`` (an accumulated-Delta-v state as in (3.26) and (3.33)) and the objective through a weight (3.35), (3.50).

The normalization x_hat = O x + o (Section 3.4.1.2) and the one membership test with its feasibility tolerance
are those of :class:`dcoc.mathprog.model_base.ConstrainedModel`; the programs impose the rows exactly and ask
HiGHS for primal feasibility to 1e-9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model_base import ConstrainedModel, as_fn, halfspaces, is_time_varying

__all__ = ["LinearDCOC", "NormalizedStep"]


@dataclass
class NormalizedStep:
    """Dynamics and constraints of one time step in normalized coordinates."""

    A: np.ndarray
    B: np.ndarray
    B_abs: np.ndarray | None
    d: np.ndarray
    Cs: np.ndarray  # rows scaled to unit max-norm
    bs: np.ndarray
    Cc: np.ndarray
    bc: np.ndarray


class LinearDCOC(ConstrainedModel):
    """The open-loop linear DCOC problem (3.7).

    A, B, d : arrays (n, n), (n, p), (n,) or callables t -> array (time-varying); d defaults to 0.
    G, U : Box, Polytope, (C, b) or callables t -> (C, b).
    B_abs : optional (n, p) array (or callable): the dynamics gain B_abs zeta_t of zeta_t >= |u_t|, (3.33).
    scale : optional (lower, upper) state ranges for the normalization (default: the finite bounds of G_0).
    integer_controls : u_t in U intersected with the integers (a finite control set such as {-1, 0, 1}), or a
        boolean mask (p,) of the integral components (a lane indicator beside a continuous acceleration); the
        MILPs keep the integrality, the LPs relax it.
    """

    def __init__(self, A, B, G, U, d=None, *, B_abs=None, scale=None, feasibility_tol: float = 1e-6,
                 integer_controls=False, name: str = "linear DCOC"):
        A0 = np.asarray(A(0) if callable(A) else A, dtype=float)
        if A0.ndim != 2 or A0.shape[0] != A0.shape[1]:
            raise ValueError(f"A must be square (n, n), got shape {A0.shape}")
        n = A0.shape[0]
        B0 = np.asarray(B(0) if callable(B) else B, dtype=float)
        if B0.ndim == 1 and n == 1:
            B0 = B0[None, :]
        if B0.ndim != 2 or B0.shape[0] != n:
            raise ValueError(f"B must have shape (n, p) = ({n}, p) to match A, got shape {B0.shape}")
        p = B0.shape[1]

        def check(shape):
            def f(arr, nm):
                if arr.shape != shape:
                    raise ValueError(f"{nm} must have shape {shape}, got {arr.shape}")
                if not np.isfinite(arr).all():
                    raise ValueError(f"{nm} must be finite")
            return f

        self._A = as_fn(A, "A", check((n, n)))
        self._B = as_fn(B if callable(B) else B0, "B", check((n, p)))
        self._d = as_fn(np.zeros(n) if d is None else d, "d", check((n,)))
        self._Babs = None if B_abs is None else as_fn(B_abs, "B_abs", check((n, p)))
        # A, B, B_abs, G and U the same at every t (d_t may still vary): what a kept solver model needs
        self.constant_structure = not any(is_time_varying(v) for v in (A, B, B_abs, G, U))
        self.time_invariant = self.constant_structure and not is_time_varying(d)  # every step_data(t) alike
        self._init_sets(n, p, G, U, scale, feasibility_tol, integer_controls, name)

    # -- time steps ------------------------------------------------------------------------------------------
    def step_data(self, t: int) -> NormalizedStep:
        """A_t, B_t, d_t, G_t and U_t in normalized coordinates (cached per t)."""
        s = self._cache.get(t)
        if s is not None:
            return s
        O, o = self.O, self.o
        A = np.asarray(self._A(t), dtype=float)
        Ah = (O[:, None] * A) / O[None, :]
        Bh = O[:, None] * np.asarray(self._B(t), dtype=float)
        Babs = None if self._Babs is None else O[:, None] * np.asarray(self._Babs(t), dtype=float)
        dh = O * np.asarray(self._d(t), dtype=float) + o - Ah @ o
        Cs, bs = self.normalized_G(t)
        Cc, bc = self._U(t)
        s = NormalizedStep(Ah, Bh, Babs, dh, Cs, bs, np.asarray(Cc, float), np.asarray(bc, float))
        for name in ("A", "B", "B_abs", "d", "Cc", "bc"):
            v = getattr(s, name)
            if v is not None and not np.isfinite(v).all():
                label = {"Cc": "U", "bc": "U"}.get(name, name)
                raise ValueError(f"{self.name}: {label} at t = {t} is not finite (NaN or inf); every stage a "
                                 "program uses must be finite")
        if len(self._cache) < 100_000:
            self._cache[t] = s
        return s

    def reach_step(self, c: np.ndarray, r: np.ndarray, t: int):
        """One step of interval arithmetic in normalized coordinates: the box (center c, radius r; arrays (..., n))
        holding every x_hat_{t+1} reachable from the box at t with admissible controls (and zeta = |u|)."""
        s = self.step_data(t)
        ul, uh = self.control_box(t)
        uc, ur = (ul + uh) / 2, (uh - ul) / 2
        c1 = c @ s.A.T + s.B @ uc + s.d
        r1 = r @ np.abs(s.A).T + np.abs(s.B) @ ur
        if s.B_abs is not None:
            z = np.maximum(np.abs(ul), np.abs(uh)) / 2
            c1 = c1 + s.B_abs @ z
            r1 = r1 + np.abs(s.B_abs) @ z
        return c1, r1

    def row_excess(self, c: np.ndarray, r: np.ndarray, t: int) -> np.ndarray:
        """An upper bound of C_s,t x_hat - b_s,t (normalized rows) over the box (c, r): (..., rows of G_t)."""
        s = self.step_data(t)
        return c @ s.Cs.T + r @ np.abs(s.Cs).T - s.bs

    def big_m(self, c: np.ndarray, r: np.ndarray, t: int, floor: float) -> np.ndarray:
        """The big-M of each row of G_t for states in the box (c, r): above every C_s,t x_hat - b_s,t there, and
        at least ``floor``; ``floor`` where no bound exists (U unbounded)."""
        excess = self.row_excess(c, r, t)
        return np.where(np.isfinite(excess), np.maximum(floor, excess + 1.0), floor)

    def with_G(self, G, name: str | None = None) -> "LinearDCOC":
        """The same dynamics, controls and normalization with another state set (the G~ of (3.18))."""
        other = object.__new__(LinearDCOC)
        other.__dict__.update(self.__dict__)
        other._G = halfspaces(G, self.n, "G")
        other.constant_structure = self.constant_structure and not is_time_varying(G)
        other.time_invariant = self.time_invariant and not is_time_varying(G)
        other._G_constant = not is_time_varying(G)
        other._cache = {}
        other.name = name or f"{self.name} (G~)"
        return other

    def step(self, x, u, t: int, zeta=None) -> np.ndarray:
        """x_{t+1} in the caller's units; zeta defaults to |u|."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float).reshape(self.p)
        y = self._A(t) @ x + self._B(t) @ u + self._d(t)
        if self._Babs is not None:
            y = y + self._Babs(t) @ (np.abs(u) if zeta is None else zeta)
        return y

    def __repr__(self) -> str:
        return f"LinearDCOC({self.name!r}, n={self.n}, p={self.p})"
