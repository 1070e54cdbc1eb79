"""The one iteration loop of every grid-DP solver (value iteration, stochastic VI, base-trajectory VI, the
per-level pass, the layer pass, backward induction), after QuantEcon's operator_iteration: a solver supplies
``step() -> (max |e|, signed Delta V)`` and a stop rule; the engine runs the monitor (progress bar, callback,
atomic checkpoints), the divergence rule and Ctrl-C, and returns (status, message, n).

Checkpoints are .npz files written atomically (a temporary file, then ``os.replace``). Reading one checks the
solver that wrote it, its settings, and the shape, dtype and finiteness of every array before any kernel sees it.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import math
import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..checkpoint_files import savez_atomic
from ..io import SolutionFileError
from ..progress import bar
from ..result import Status

__all__ = ["Tolerance", "ModifiedTolerance", "Passes", "Monitor", "iterate", "write_checkpoint", "read_checkpoint",
           "CHECKPOINT_FORMAT", "interrupts_propagate"]

CHECKPOINT_FORMAT = 2
_PROPAGATE = contextvars.ContextVar("dcoc_interrupts_propagate", default=False)


@contextlib.contextmanager
def interrupts_propagate():
    """Inside this block Ctrl-C ends a solve by raising KeyboardInterrupt again (after its final checkpoint), where
    it would otherwise return the last iterate with status 'interrupted': for callers, such as a study run, that
    must not go on with an unfinished solve."""
    token = _PROPAGATE.set(True)
    try:
        yield
    finally:
        _PROPAGATE.reset(token)


@dataclass(frozen=True)
class Tolerance:
    """Stop when the error passes ``eps`` (``<=``, or ``<`` when ``strict``); 'diverged' when it is not finite or
    exceeds ``threshold``."""

    eps: float
    threshold: float = np.inf
    strict: bool = False
    label: str = "max |e_n|"
    unit: str = "iterations"

    def __call__(self, n: int, e: float):
        if not math.isfinite(e):
            return Status.DIVERGED, f"non-finite values at iteration {n}"
        if e > self.threshold:
            return Status.DIVERGED, (f"max |e_n| grew to {e:.3g} at iteration {n}, beyond {self.threshold:.3g} "
                                     f"where eps = {self.eps:g} can no longer be resolved")
        if (e < self.eps) if self.strict else (e <= self.eps):
            return Status.CONVERGED, (f"{self.label} = {e:.3g} {'<' if self.strict else '<='} eps = "
                                      f"{self.eps:g} after {n} {self.unit}")
        return None

    def exhausted(self, max_iter: int):
        return Status.MAX_ITER, f"max_iter={max_iter} reached before {self.label} {'<' if self.strict else '<='} " \
                                f"{self.eps:g}"


class ModifiedTolerance:
    """Algorithm 4.1's modified convergence rule (Section 4.5.3), on top of :class:`Tolerance`: converged when
    max |e_n| < ``near`` and max |e_n+1| > max |e_n| (the iterate to keep is then the previous one:
    ``rollback`` is set), not converged ('diverged') when max |e_n| > ``blowup`` with n >= ``after`` ("max |e_100+n|
    > 1 for some n in Z>=0")."""

    def __init__(self, base: Tolerance, near: float = 0.05, blowup: float = 1.0, after: int = 100):
        self.base, self.near, self.blowup, self.after = base, near, blowup, after
        self.prev = math.inf
        self.rollback = False

    def __call__(self, n: int, e: float):
        done = self.base(n, e)
        if done is None and n >= self.after and e > self.blowup:
            done = Status.DIVERGED, (f"not converged: max |e_n| = {e:.3g} > {self.blowup:g} after {n} iterations "
                                     f"(at least {self.after}; Algorithm 4.1's modified rule)")
        if done is None and self.prev < self.near and e > self.prev:
            self.rollback = True
            done = Status.CONVERGED, (f"max |e_n| = {self.prev:.3g} < {self.near:g} and the next error is larger "
                                      f"({e:.3g}): converged at iteration {n - 1} by Algorithm 4.1's modified rule")
        self.prev = e
        return done

    def exhausted(self, max_iter: int):
        return self.base.exhausted(max_iter)


@dataclass(frozen=True)
class Passes:
    """A finite pass of ``total`` steps (layers, levels), exact when it completes."""

    total: int
    message: str

    def __call__(self, n: int, e: float):
        if not math.isfinite(e):
            return Status.DIVERGED, f"non-finite values at step {n}"
        if n >= self.total:
            return Status.CONVERGED, self.message
        return None

    def exhausted(self, max_iter: int):
        return Status.MAX_ITER, f"stopped after {max_iter} of {self.total} steps"


class Monitor:
    """What runs after each step of any solver: the progress bar, the user's callback(n, max |e|) and the periodic
    atomic checkpoint of ``state() -> dict of arrays``."""

    def __init__(self, options, total: int, n0: int, desc: str, state: Callable[[], dict] | None = None,
                 meta: dict | None = None, unit: str = "it"):
        self.bar = bar(total, enabled=options.progress, initial=n0, desc=desc, unit=unit)
        self.callback = options.callback
        self.checkpoint = options.checkpoint if state is not None else None
        self.every = options.checkpoint_every
        self.state, self.meta = state, meta or {}
        self.errs: list = []
        self.dvs: list = []
        self.last = time.perf_counter()

    def after(self, n: int, emax: float) -> None:
        if not self.bar.disable:
            self.bar.update(1)
            self.bar.set_postfix_str(f"max|e|={emax:.3g}", refresh=False)
        if self.callback is not None:
            self.callback(n, emax)
        if self.checkpoint is not None and time.perf_counter() - self.last > self.every:
            self.final(n)
            self.last = time.perf_counter()

    def final(self, n: int, status=None) -> None:
        if self.checkpoint is not None:
            meta = self.meta if status is None else {**self.meta, "status": str(status)}
            write_checkpoint(self.checkpoint, self.state(), n, self.errs, self.dvs, meta)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.bar.close()
        return False


def iterate(step: Callable[[], tuple], stop, *, n0: int, max_iter: int, monitor: Monitor):
    """Call ``step() -> (max |e|, signed Delta V)`` until ``stop(n, max |e|)`` gives a status, ``max_iter`` steps
    are done, or Ctrl-C. Appends to ``monitor.errs`` / ``monitor.dvs`` and runs ``monitor.after`` after each step;
    writes the final checkpoint. Returns (status, message, n); Ctrl-C raises again inside
    :func:`interrupts_propagate`."""
    status, message = stop.exhausted(max_iter)
    n = n0
    with monitor:
        try:
            while n < max_iter:
                emax, dv = step()
                n += 1
                monitor.errs.append(emax)
                monitor.dvs.append(dv)
                monitor.after(n, emax)
                done = stop(n, emax)
                if done is not None:
                    status, message = done
                    break
        except KeyboardInterrupt:
            status, message = Status.INTERRUPTED, f"interrupted after {n} iterations; the last completed iterate " \
                                                  "is kept"
            if _PROPAGATE.get():
                monitor.final(n, status)
                raise
        monitor.final(n, status)
    return status, message, n


def write_checkpoint(path, arrays: dict, n: int, errs, dvs, meta: dict) -> None:
    savez_atomic(path, n=n, errs=np.asarray(errs, dtype=float), dvs=np.asarray(dvs, dtype=float),
                 meta=json.dumps({"format": CHECKPOINT_FORMAT, **meta}), **{f"a_{k}": v for k, v in arrays.items()})


def read_checkpoint(path, meta: dict, expected: dict, resumable=()):
    """The arrays, n, errs, dvs and the stored status of a checkpoint written with ``meta`` (solver, settings,
    problem fingerprint, grid) whose arrays have the shapes of ``expected`` (name -> template array). Refuses
    anything else with a :class:`dcoc.io.SolutionFileError` (a ValueError) naming the file and the reason."""
    try:
        with np.load(path, allow_pickle=False) as z:
            got = json.loads(str(z["meta"]))
            n, errs, dvs = z["n"], z["errs"], z["dvs"]
            arrays = {k: z[f"a_{k}"] for k in expected}
    except Exception as exc:  # truncated or damaged files fail in many ways inside zipfile / zlib / json
        raise SolutionFileError(f"checkpoint {path} cannot be read as a dcoc checkpoint of this solver: "
                                f"{type(exc).__name__}: {exc}") from None
    bad = SolutionFileError
    if not isinstance(got, dict) or got.get("format") != CHECKPOINT_FORMAT:
        raise bad(f"checkpoint {path} has format {got.get('format') if isinstance(got, dict) else None}, "
                  f"expected {CHECKPOINT_FORMAT}")
    if got.get("solver") != meta["solver"]:
        raise bad(f"checkpoint {path} was written by {got.get('solver')}, not by {meta['solver']}")
    for key in ("problem", "grid_shape", "states"):
        if got.get(key) != meta.get(key):
            raise bad(f"checkpoint {path} is for {key} {got.get(key)!r}, this run has {meta.get(key)!r}")
    if meta.get("fingerprint") is not None:
        from ..problem import fingerprint_differences

        diff = fingerprint_differences(meta["fingerprint"], got.get("fingerprint") or {})
        if diff:
            raise bad(f"checkpoint {path} was written for another problem named {meta['problem']!r}; differences in: "
                      f"{', '.join(diff)}")
    mine, theirs = meta.get("settings", {}), got.get("settings", {})
    mismatch = sorted(k for k in set(mine) | set(theirs) if k not in resumable and mine.get(k) != theirs.get(k))
    if mismatch:
        raise bad(f"checkpoint {path} was written with other settings: {mismatch}")
    if n.shape != () or not np.issubdtype(n.dtype, np.integer) or n < 0:
        raise bad(f"checkpoint {path} holds no valid iteration count")
    n = int(n)
    for name, arr in (("errs", errs), ("dvs", dvs)):
        if arr.ndim != 1 or arr.size != n or arr.dtype != np.float64:
            raise bad(f"checkpoint {path}: {name} must be {n} float64 values, got {arr.dtype} {arr.shape}")
    for k, tmpl in expected.items():
        a = arrays[k]
        if a.shape != tmpl.shape or a.dtype != tmpl.dtype:
            raise bad(f"checkpoint {path}: array {k} has {a.dtype} {a.shape}, expected {tmpl.dtype} {tmpl.shape}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise bad(f"checkpoint {path}: array {k} holds NaN or inf")
    arrays = {k: np.ascontiguousarray(v).copy() for k, v in arrays.items()}
    return arrays, n, list(errs), list(dvs), got.get("status")


def operator_iteration(op, V, active, settings, options, *, backend, meta: dict, desc: str):
    """Proportional-feedback VI of the successor operator ``op`` (deterministic or stochastic: anything with
    ``sweep(backend, V_read, V_write, active, gain) -> (max |e|, signed Delta V)``) from V under
    ``settings.gain_rule()``, Jacobi or in place. Resumes from ``options.checkpoint`` when asked. Returns
    (V, gain state, status, message, n, errs, dvs)."""
    gain = settings.gain_rule().state(V.size)
    meta = {**meta, "settings": settings.record(), "states": int(V.size)}
    n0, errs, dvs = 0, [], []
    if options.resume and os.path.exists(options.checkpoint):
        arrays, n0, errs, dvs, done = read_checkpoint(options.checkpoint, meta,
                                                      {"V": V, "K": gain.K, "e_prev": gain.e_prev},
                                                      resumable=settings.RESUMABLE)
        V, gain.K, gain.e_prev = arrays["V"], arrays["K"], arrays["e_prev"]
        if done == Status.CONVERGED and errs and errs[-1] <= settings.eps:  # a finished solve: return it as it is
            return V, gain, Status.CONVERGED, (f"resumed a finished solve: max |e_n| = {errs[-1]:.3g} <= eps = "
                                               f"{settings.eps:g} after {n0} iterations"), n0, np.asarray(errs), \
                np.asarray(dvs)
    it = {"V": V, "other": V.copy() if settings.sweep == "jacobi" else V}
    nchunks = 4 * max(1, options.threads or backend.threads())

    def step():
        e, dv = op.sweep(backend, it["V"], it["other"], active, gain, nchunks)
        if settings.sweep == "jacobi":
            it["V"], it["other"] = it["other"], it["V"]
        return e, dv

    monitor = Monitor(options, settings.max_iter, n0, desc,
                      lambda: {"V": it["V"], "K": gain.K, "e_prev": gain.e_prev}, meta)
    monitor.errs, monitor.dvs = errs, dvs
    stop = Tolerance(settings.eps, settings.threshold)
    previous = backend.threads()
    if options.threads is not None:  # for this solve only
        backend.set_threads(options.threads)
    try:
        status, message, n = iterate(step, stop, n0=n0, max_iter=settings.max_iter, monitor=monitor)
    finally:
        if options.threads is not None:
            backend.set_threads(previous)
    tail = errs[-20:]
    if status == Status.MAX_ITER and len(tail) == 20 and max(tail) - min(tail) <= 1e-9 * max(1.0, abs(tail[-1])):
        message += (f"; max |e_n| stays at {tail[-1]:.6g} sweep after sweep: V grows without bound, so the exit time "
                    "looks unbounded (some policy holds the state in G for ever)")
    return it["V"], gain, status, message, n, np.asarray(errs), np.asarray(dvs)
