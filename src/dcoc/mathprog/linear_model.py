"""Linear time-varying DCOC models for mathematical programming, Section 3.2.1: x_{t+1} = A_t x_t + B_t u_t + d_t
(3.7) with polyhedral G_t = {C_s,t x <= b_s,t} (3.2) and U_t = {C_c,t u <= b_c,t} (3.1).

Optionally auxiliary variables zeta_t >= |u_t| (elementwise; (3.32)-(3.34)) enter the dynamics through
``B_abs`` (an accumulated-Delta-v state as in (3.26) and (3.33)) and the objective through a weight (3.35), (3.50).

Normalization (Section 3.4.1.2): the programs are posed in x_hat = O x + o, O diagonal, chosen so that the
state ranges ``scale`` (default: the bounding box of G_0 where it is finite, else [0, 1]) map onto [0, 1]. It is
internal: inputs and outputs are in the caller's units.

Feasibility tolerance: x is in G_t iff every row of C_s,t x <= b_s,t holds to within ``feasibility_tol`` in
normalized units (each row of the normalized constraints scaled to unit max-norm; default 1e-6 of the normalized
range). The programs impose the rows exactly and ask HiGHS for primal feasibility to 1e-9, so every state a
program returns as inside passes the membership test, and the simulation that checks a control sequence uses the
same test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sets import Box, Polytope, polytope_form

__all__ = ["LinearDCOC", "NormalizedStep"]


def _as_fn(value, name: str, shape_fn):
    """A constant array or a callable of t, returned as a callable checked at t = 0."""
    if callable(value):
        fn = value
    else:
        arr = np.asarray(value, dtype=float)
        fn = (lambda t, arr=arr: arr)
    out = np.asarray(fn(0), dtype=float)
    shape_fn(out, name)
    return fn


def _halfspaces(S, n: int, name: str):
    """(C, b) from a Box, Polytope or (C, b) pair; a callable of t is kept as such."""
    if callable(S) and not isinstance(S, (Box, Polytope)):
        return S
    if isinstance(S, (Box, Polytope)):
        if S.ndim != n:
            raise ValueError(f"{name} has dimension {S.ndim}, expected {n}")
        C, b = polytope_form(S)
    else:
        try:
            C, b = S
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a Box, a Polytope, a pair (C, b) or a callable t -> (C, b), "
                            f"got {type(S).__name__}") from None
    C, b = np.atleast_2d(np.asarray(C, dtype=float)), np.asarray(b, dtype=float).reshape(-1)
    if C.shape[1] != n:
        raise ValueError(f"{name}: C must have {n} columns, got shape {C.shape}")
    if b.shape[0] != C.shape[0]:
        raise ValueError(f"{name}: b must have one entry per row of C ({C.shape[0]}), got {b.shape[0]}")
    if not (np.isfinite(C).all() and np.isfinite(b).all()):
        raise ValueError(f"{name}: C and b must be finite")
    return (lambda t, C=C, b=b: (C, b))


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


class LinearDCOC:
    """The open-loop linear DCOC problem (3.7).

    A, B, d : arrays (n, n), (n, p), (n,) or callables t -> array (time-varying); d defaults to 0.
    G, U : Box, Polytope, (C, b) or callables t -> (C, b).
    B_abs : optional (n, p) array (or callable): the dynamics gain B_abs zeta_t of zeta_t >= |u_t|, (3.33).
    scale : optional (lower, upper) state ranges for the normalization (default: the finite bounds of G_0).
    integer_controls : u_t in U intersected with the integers (a finite control set such as {-1, 0, 1}); the
        MILPs keep the integrality, the LPs relax it.
    """

    def __init__(self, A, B, G, U, d=None, *, B_abs=None, scale=None, feasibility_tol: float = 1e-6,
                 integer_controls: bool = False, name: str = "linear DCOC"):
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
        self.n, self.p, self.name = n, p, name
        self.integer_controls = bool(integer_controls)

        def check(shape):
            def f(arr, nm):
                if arr.shape != shape:
                    raise ValueError(f"{nm} must have shape {shape}, got {arr.shape}")
                if not np.isfinite(arr).all():
                    raise ValueError(f"{nm} must be finite")
            return f

        self._A = _as_fn(A, "A", check((n, n)))
        self._B = _as_fn(B if callable(B) else B0, "B", check((n, p)))
        self._d = _as_fn(np.zeros(n) if d is None else d, "d", check((n,)))
        self._Babs = None if B_abs is None else _as_fn(B_abs, "B_abs", check((n, p)))
        self._G = _halfspaces(G, n, "G")
        self._U = _halfspaces(U, p, "U")
        self._U_constant = not (callable(U) and not isinstance(U, (Box, Polytope)))
        # A, B, B_abs, G and U the same at every t (d_t may still vary): what a kept solver model needs
        self.constant_structure = not any(callable(v) and not isinstance(v, (Box, Polytope))
                                          for v in (A, B, B_abs, G, U))
        Cc, bc = self._U(0)
        if not _nonempty(Cc, bc):
            raise ValueError("U is empty: no control satisfies C_c u <= b_c")
        if not (np.isfinite(feasibility_tol) and feasibility_tol >= 0):
            raise ValueError(f"feasibility_tol must be a finite number >= 0, got {feasibility_tol}")
        self.feasibility_tol = float(feasibility_tol)
        lo, hi = self._scale(scale)
        self.O = 1.0 / (hi - lo)
        self.o = -lo * self.O
        self._cache: dict[int, NormalizedStep] = {}
        self.zero_control_admissible = bool(np.all(bc >= 0))

    def _scale(self, scale):
        n = self.n
        if scale is not None:
            lo, hi = (np.asarray(v, dtype=float).reshape(-1) for v in scale)
            if lo.shape != (n,) or hi.shape != (n,) or not np.all(hi > lo):
                raise ValueError(f"scale must be (lower, upper) of length {n} with upper > lower")
            return lo, hi
        C, b = self._G(0)
        lo, hi = np.zeros(n), np.ones(n)
        for i in range(n):
            e = np.zeros(n)
            e[i] = 1.0
            up = [b[r] / C[r, i] for r in range(len(b)) if np.allclose(C[r], C[r, i] * e) and C[r, i] > 0]
            dn = [b[r] / C[r, i] for r in range(len(b)) if np.allclose(C[r], C[r, i] * e) and C[r, i] < 0]
            if up and dn and min(up) > max(dn):
                lo[i], hi[i] = max(dn), min(up)
        return lo, hi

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
        C, b = self._G(t)
        Ch = C / O[None, :]
        bh = b + Ch @ o
        r = np.max(np.abs(Ch), axis=1)
        r[r == 0] = 1.0
        Cc, bc = self._U(t)
        s = NormalizedStep(Ah, Bh, Babs, dh, Ch / r[:, None], bh / r, np.asarray(Cc, float), np.asarray(bc, float))
        for name in ("A", "B", "B_abs", "d", "Cs", "bs", "Cc", "bc"):
            v = getattr(s, name)
            if v is not None and not np.isfinite(v).all():
                label = {"Cs": "G", "bs": "G", "Cc": "U", "bc": "U"}.get(name, name)
                raise ValueError(f"{self.name}: {label} at t = {t} is not finite (NaN or inf); every stage a "
                                 "program uses must be finite")
        if len(self._cache) < 100_000:
            self._cache[t] = s
        return s

    def control_box(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """The bounding box (lower, upper) of U_t (one LP per bound; inf where U_t is unbounded), cached per t."""
        key = ("u-box", 0 if self._U_constant else t)
        box = self._cache.get(key)
        if box is None:
            from scipy.optimize import linprog

            Cc, bc = self._U(t)
            lo, hi = np.full(self.p, -np.inf), np.full(self.p, np.inf)
            for i in range(self.p):
                for sign, out in ((1.0, lo), (-1.0, hi)):
                    c = np.zeros(self.p)
                    c[i] = sign
                    res = linprog(c, A_ub=Cc, b_ub=bc, bounds=[(None, None)] * self.p, method="highs")
                    if res.status == 0:
                        out[i] = res.x[i]
            box = (lo, hi)
            self._cache[key] = box
        return box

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

    def normalize(self, x) -> np.ndarray:
        return np.asarray(x, dtype=float) * self.O + self.o

    def denormalize(self, xh) -> np.ndarray:
        return (np.asarray(xh, dtype=float) - self.o) / self.O

    def in_G(self, x, t: int = 0) -> bool:
        """x in G_t, with the feasibility tolerance."""
        s = self.step_data(t)
        return bool(np.all(s.Cs @ self.normalize(x) <= s.bs + self.feasibility_tol))

    def with_G(self, G, name: str | None = None) -> "LinearDCOC":
        """The same dynamics, controls and normalization with another state set (the G~ of (3.18))."""
        other = object.__new__(LinearDCOC)
        other.__dict__.update(self.__dict__)
        other._G = _halfspaces(G, self.n, "G")
        other.constant_structure = self.constant_structure and not (callable(G) and not isinstance(G, (Box, Polytope)))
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

    def check_control(self, u, t: int, tol: float = 1e-7) -> bool:
        Cc, bc = self._U(t)
        return bool(np.all(Cc @ np.asarray(u, dtype=float).reshape(self.p) <= bc + tol))

    def exit_time(self, x0, controls, t0: int = 0, max_steps: int | None = None) -> int:
        """tau of (3.4): the first t >= 1 with x_t outside G_t, applying ``controls`` (then u = 0 after them)."""
        x = np.asarray(x0, dtype=float)
        controls = np.asarray(controls, dtype=float).reshape(-1, self.p)
        limit = max_steps if max_steps is not None else len(controls) + 100_000
        for t in range(limit):
            u = controls[t] if t < len(controls) else np.zeros(self.p)
            x = self.step(x, u, t0 + t)
            if not self.in_G(x, t0 + t + 1):
                return t + 1
        return limit

    def trajectory(self, x0, controls, t0: int = 0) -> np.ndarray:
        xs = [np.asarray(x0, dtype=float)]
        for t, u in enumerate(np.asarray(controls, dtype=float).reshape(-1, self.p)):
            xs.append(self.step(xs[-1], u, t0 + t))
        return np.array(xs)

    def check_x0(self, x0, t0: int = 0) -> np.ndarray:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self.n,):
            raise ValueError(f"x0 must have shape ({self.n},), got {x0.shape}")
        if not self.in_G(x0, t0):
            raise ValueError(f"x0 = {x0.tolist()} is not in G_{t0}: the problem is infeasible from it")
        return x0

    def __repr__(self) -> str:
        return f"LinearDCOC({self.name!r}, n={self.n}, p={self.p})"


def _nonempty(C, b) -> bool:
    """Whether {C u <= b} is non-empty (an LP feasibility check)."""
    from scipy.optimize import linprog

    res = linprog(np.zeros(C.shape[1]), A_ub=C, b_ub=b, bounds=[(None, None)] * C.shape[1], method="highs")
    return res.status == 0
