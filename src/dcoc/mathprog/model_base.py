"""What the linear and the nonlinear programming models share: polyhedral G_t = {C_s,t x <= b_s,t} (3.2) and
U_t = {C_c,t u <= b_c,t} (3.1), the normalization x_hat = O x + o of Section 3.4.1.2 and the one membership test.

Normalization: O diagonal, chosen so that the state ranges ``scale`` (default: the bounding box of G_0 where it
is finite, else [0, 1]) map onto [0, 1]. It is internal: inputs and outputs are in the caller's units.

Feasibility tolerance: x is in G_t iff every row of C_s,t x <= b_s,t holds to within ``feasibility_tol`` in
normalized units (each row of the normalized constraints scaled to unit max-norm; default 1e-6 of the normalized
range). The programs impose the rows exactly, so every state a program returns as inside passes this test, and the
simulation that checks a control sequence uses the same test.
"""

from __future__ import annotations

import numpy as np

from ..sets import halfspaces, is_time_varying

__all__ = ["ConstrainedModel"]


def as_fn(value, name: str, shape_fn):
    """A constant array or a callable of t, returned as a callable checked at t = 0."""
    if callable(value):
        fn = value
    else:
        arr = np.asarray(value, dtype=float)
        fn = (lambda t, arr=arr: arr)
    out = np.asarray(fn(0), dtype=float)
    shape_fn(out, name)
    return fn


def nonempty(C, b) -> bool:
    """Whether {C u <= b} is non-empty (an LP feasibility check)."""
    from scipy.optimize import linprog

    res = linprog(np.zeros(C.shape[1]), A_ub=C, b_ub=b, bounds=[(None, None)] * C.shape[1], method="highs")
    return res.status == 0


class ConstrainedModel:
    """G_t, U_t, the normalization and the membership test of a DCOC model with n states and p controls.
    Subclasses provide ``step(x, u, t)`` (x_{t+1} in the caller's units)."""

    def _init_sets(self, n: int, p: int, G, U, scale, feasibility_tol: float, integer_controls,
                   name: str) -> None:
        self.n, self.p, self.name = n, p, name
        mask = np.asarray(integer_controls)
        if mask.dtype != bool or mask.ndim > 1 or mask.ndim == 1 and mask.shape != (p,):
            raise ValueError(f"integer_controls must be a bool or a boolean mask of length p = {p}, got "
                             f"{integer_controls!r}")
        self.integer_mask = np.broadcast_to(mask, (p,)).copy()  # which controls are integral
        self.integer_controls = bool(self.integer_mask.any())
        self._G = halfspaces(G, n, "G")
        self._U = halfspaces(U, p, "U")
        self._G_constant, self._U_constant = not is_time_varying(G), not is_time_varying(U)
        Cc, bc = self._U(0)
        if not nonempty(Cc, bc):
            raise ValueError("U is empty: no control satisfies C_c u <= b_c")
        if not (np.isfinite(feasibility_tol) and feasibility_tol >= 0):
            raise ValueError(f"feasibility_tol must be a finite number >= 0, got {feasibility_tol}")
        self.feasibility_tol = float(feasibility_tol)
        lo, hi = self._scale(scale)
        self.O = 1.0 / (hi - lo)
        self.o = -lo * self.O
        self._cache: dict = {}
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

    def normalized_G(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(C_hat, b_hat): G_t in normalized coordinates, each row scaled to unit max-norm (cached per t)."""
        key = ("G", t)
        out = self._cache.get(key)
        if out is None:
            C, b = self._G(t)
            Ch = np.asarray(C, dtype=float) / self.O[None, :]
            bh = np.asarray(b, dtype=float) + Ch @ self.o
            r = np.max(np.abs(Ch), axis=1)
            r[r == 0] = 1.0
            out = (Ch / r[:, None], bh / r)
            if not (np.isfinite(out[0]).all() and np.isfinite(out[1]).all()):
                raise ValueError(f"{self.name}: G at t = {t} is not finite (NaN or inf); every stage a program "
                                 "uses must be finite")
            if len(self._cache) < 100_000:
                self._cache[key] = out
        return out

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

    def normalize(self, x) -> np.ndarray:
        return np.asarray(x, dtype=float) * self.O + self.o

    def denormalize(self, xh) -> np.ndarray:
        return (np.asarray(xh, dtype=float) - self.o) / self.O

    def in_G(self, x, t: int = 0) -> bool:
        """x in G_t, with the feasibility tolerance."""
        Cs, bs = self.normalized_G(t)
        return bool(np.all(Cs @ self.normalize(x) <= bs + self.feasibility_tol))

    def membership_rows(self, t: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(C, b) in the caller's units with x in G_t (with the tolerance, as :meth:`in_G`) iff C x <= b: what an
        event function of a continuous-time plant needs."""
        Cs, bs = self.normalized_G(t)
        return Cs * self.O[None, :], bs + self.feasibility_tol - Cs @ self.o

    def step(self, x, u, t: int) -> np.ndarray:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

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
        if not np.isfinite(x0).all():
            raise ValueError(f"x0 must be finite, got {x0.tolist()}")
        if not self.in_G(x0, t0):
            raise ValueError(f"x0 = {x0.tolist()} is not in G_{t0}: the problem is infeasible from it")
        return x0
