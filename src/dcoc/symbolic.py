"""One model code for two evaluators: a model written against ``ops`` (this module's ``NUMPY`` or ``CASADI``)
evaluates numerically with NumPy and builds the symbolic expression CasADi differentiates and hands to IPOPT or
Bonmin. A model function takes x and u as indexable vectors (x[i] is a scalar) and returns ``ops.vector([...])``.

The operations are the few the models need: elementary functions, |a|, max(a, 0), the cross and dot products,
constant-matrix times vector, and vector assembly.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NUMPY", "CASADI", "Ops"]


class Ops:
    """The operations of one evaluator (see the module docstring)."""

    def __init__(self, name, sin, cos, tan, sqrt, fmax, fabs, vector, matvec, zeros):
        self.name = name
        self.sin, self.cos, self.tan, self.sqrt, self.fmax, self.fabs = sin, cos, tan, sqrt, fmax, fabs
        self.vector, self.matvec, self.zeros = vector, matvec, zeros

    def cross(self, a, b):
        """a x b of two 3-vectors."""
        return self.vector([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])

    def dot(self, a, b, k: int = 3):
        out = a[0] * b[0]
        for i in range(1, k):
            out = out + a[i] * b[i]
        return out

    def positive(self, a):
        """max(a, 0)."""
        return self.fmax(a, 0.0)

    def __repr__(self) -> str:
        return f"Ops({self.name!r})"


def _np_vector(items):
    return np.array([np.asarray(v, dtype=float).reshape(()) for v in items], dtype=float)


NUMPY = Ops("numpy", np.sin, np.cos, np.tan, np.sqrt, np.maximum, np.abs, _np_vector,
            lambda M, v: np.asarray(M, dtype=float) @ np.asarray(v, dtype=float), lambda k: np.zeros(k))


def _casadi():
    try:
        import casadi as ca
    except ImportError as exc:  # pragma: no cover - casadi is a declared dependency
        raise ImportError("the nonlinear programs need CasADi: pip install casadi") from exc
    return ca


class _CasadiOps(Ops):
    """CasADi's SX/MX operations, imported on first use."""

    def __init__(self):
        self.name = "casadi"

    def __getattr__(self, item):
        if item.startswith("__"):
            raise AttributeError(item)
        ca = _casadi()
        table = {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "sqrt": ca.sqrt, "fmax": ca.fmax, "fabs": ca.fabs,
                 "vector": lambda items: ca.vertcat(*items),
                 "matvec": lambda M, v: ca.mtimes(ca.DM(np.asarray(M, dtype=float)), v),
                 "zeros": lambda k: ca.DM.zeros(k, 1)}
        if item not in table:
            raise AttributeError(item)
        setattr(self, item, table[item])
        return table[item]


CASADI = _CasadiOps()
