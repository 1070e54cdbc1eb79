"""Heavy kernels behind one seam: the algorithms ask :func:`get_backend` for a backend and call only its methods.

The interface every backend provides (arrays are NumPy arrays; V flat, in grid order):

- ``sweep(V_read, V_write, s0, block, active, gain) -> (max |e|, signed Delta V)``: one sweep of (2.24) under the
  gain rule ``gain`` (:class:`GainState`: (2.25), (2.37), (4.49)) over a block of a successor operator, Jacobi
  when ``V_read is not V_write`` and in place otherwise;
- ``stochastic_sweep(V_read, V_write, op, active, gain)``: the same for (4.34) over grid x W (``op`` a
  :class:`dcoc.stochastic_operator.StochasticOperator`);
- ``backup(V_next, V_out, s0, block, active)``: one Bellman backup V_out = max_u g + F_next(f(x, u));
- ``interpolate(values, grid_arrays, points, method)``: batch evaluation of an interpolant;
- ``interpolate_rows(values, base, frac, offsets)`` (optional; where a backend lacks it the NumPy reference
  serves): every column of a (S, k) value matrix at located points, the value F(x, w') of a stochastic policy;
- ``simulate_greedy(...)``: the closed-loop step loop of a greedy policy with compiled dynamics;
- ``base_trajectory_sweep(...)`` and ``staged_level(..., bound=None, stage=None, block=1)``: base-trajectory VI
  (2.57), stored and per exact level; where the backend has ``cell_maxima`` the per-level pass gives
  ``staged_level`` the level below's cell maxima over blocks of cells (``stage`` = (axis, level)), with which it
  may skip successors that cannot raise a maximum;
- ``shared_level(W, ptr, base, q0, frac, L, offsets, bound=None, lead=None)`` (optional; where a backend lacks it
  the per-level pass simulates every level with ``staged_level``): one exact level over successors stored once for
  every level; where the backend has ``cell_maxima(values, shape, axes=None)`` (optional) the pass gives it each
  cell's largest corner value along every axis but the last, so that it may skip successors that cannot raise a
  maximum;
- ``clock_record(...)`` and ``clock_replay(...)`` (optional; where a backend lacks them, ``clock_axis`` runs the
  per-level pass level by level): a clock node's successors recorded once and replayed for every level;
- ``set_threads(n)``, ``threads()``.

Backends: ``"numba"`` (:mod:`dcoc.kernels.compiled`, the default, compiled and parallel) and ``"numpy"``
(:mod:`dcoc.kernels.reference`, plain NumPy/SciPy from the definitions, the reference every kernel is tested
against). A user backend is any object with these methods, passed as ``backend=`` in a solver's settings or
registered under a name with :func:`register_backend`. The distributed backend ``"dask"``
(:class:`dcoc.parallel.DaskBackend`) is registered, and made the default, inside :func:`dcoc.parallel.use_cluster`.
"""

from __future__ import annotations

import importlib

from .common import (GAIN_ADAPTIVE, GAIN_CONSTANT, GAIN_DAMPED, METHOD_CUBIC, METHOD_LINEAR,  # noqa: F401
                     METHOD_NEAREST, GainState, corner_offsets)

__all__ = ["get_backend", "register_backend", "unregister_backend", "set_default_backend", "available_backends",
           "jit", "is_compiled", "GainState", "corner_offsets", "DEFAULT_BACKEND", "BACKEND_METHODS"]

DEFAULT_BACKEND = "numba"
BACKEND_METHODS = ("sweep", "stochastic_sweep", "backup", "interpolate", "simulate_greedy",
                   "base_trajectory_sweep", "staged_level", "set_threads", "threads")
_MODULES = {"numba": "dcoc.kernels.compiled", "numpy": "dcoc.kernels.reference"}
_REGISTERED: dict = {}
_DEFAULT = [DEFAULT_BACKEND]


def register_backend(name: str, backend) -> None:
    """Make ``backend`` (an object with the methods of :data:`BACKEND_METHODS`) available as ``backend=name``."""
    missing = [m for m in BACKEND_METHODS if not callable(getattr(backend, m, None))]
    if missing:
        raise TypeError(f"backend {name!r} lacks the kernel method(s) {missing}")
    _REGISTERED[str(name)] = backend


def unregister_backend(name: str):
    """Remove the backend registered as ``name``; returns it (None if there was none)."""
    return _REGISTERED.pop(str(name), None)


def set_default_backend(name: str) -> str:
    """Make ``name`` the backend of ``backend=None`` (what :func:`dcoc.parallel.use_cluster` does for its block);
    returns the previous default."""
    if name not in _MODULES and name not in _REGISTERED:
        raise ValueError(f"backend must be one of {available_backends()}, got {name!r}")
    previous, _DEFAULT[0] = _DEFAULT[0], str(name)
    return previous


def available_backends() -> list[str]:
    return sorted(set(_MODULES) | set(_REGISTERED))


def get_backend(backend=None):
    """The backend named ``backend`` (None: the default, ``"numba"`` unless :func:`set_default_backend` chose
    another), or ``backend`` itself if it is one."""
    if backend is None:
        backend = _DEFAULT[0]
    if not isinstance(backend, str):
        missing = [m for m in BACKEND_METHODS if not callable(getattr(backend, m, None))]
        if missing:
            raise TypeError(f"backend must be a backend name {available_backends()} or an object with the "
                            f"kernel methods; {type(backend).__name__} lacks {missing}")
        return backend
    if backend in _REGISTERED:
        return _REGISTERED[backend]
    if backend not in _MODULES:
        raise ValueError(f"backend must be one of {available_backends()}, got {backend!r}")
    return importlib.import_module(_MODULES[backend]).BACKEND


def is_compiled(fn) -> bool:
    """Whether ``fn`` is a compiled function the compiled loops can call (made by :func:`jit`)."""
    from .compiled import is_compiled as _is

    return _is(fn)


def jit(fn=None, **options):
    """Compile a function for the compiled kernels (a step function ``step(x, u, t, out)`` for
    ``Problem(jit_dynamics=...)``, a membership test for ``Predicate(jit_fn=...)``); usable as ``@jit`` or
    ``@jit(cache=True)``. The models use this instead of importing a compiler themselves."""
    from .compiled import jit as _jit

    if fn is None:
        return lambda f: _jit(f, **options)
    return _jit(fn, **options)
