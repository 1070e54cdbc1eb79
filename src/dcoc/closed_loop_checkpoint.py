"""Checkpoints of a closed loop in progress (:func:`dcoc.closed_loop.run_closed_loop` with ``checkpoint=PATH``),
so that a run of a year of MPC steps, or a Monte Carlo of many hours, interrupted or killed, continues with
``resume=True`` from its last checkpoint instead of from the start.

A checkpoint holds the runs' arrays (states, disturbance indices, exit times, censoring, yields), what the
recorder kept, the step timings, the random streams of a stochastic plant (their generators' states and the
drawn block), the group of runs in progress and its next step, and the controller's own state where it declares
one (``controller.checkpoint_state()`` -> JSON data, ``controller.restore_state(data)``, e.g. the LP-MPC's warm
start tau_lb,0 and its counters). A controller that keeps per-run state (``vectorized = False``) without
``checkpoint_state`` is checkpointed only between its runs. It is refused by a run that differs in anything the
runs depend on (initial states, seed, horizon, recorded runs, plant and controller type, the problem's fingerprint).

Resumed runs are the uninterrupted runs where the controller's control depends only on its state and what it
restores: the plant and the streams continue exactly. A controller that keeps a solver's warm start outside its
declared state (the LP-MPC's kept HiGHS model, do-mpc's initial guess) builds it afresh, which can change the
answer only where an optimization has several optimal solutions.
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np

from .checkpoint_files import read_state_file, restore_controller, write_state_file

__all__ = ["LoopCheckpoint", "FORMAT"]

FORMAT = "dcoc-closed-loop-checkpoint-1"


def _digest(a) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()[:32]


def run_signature(plant, controller, X0, W0, run_ids, **settings) -> dict:
    """What a checkpoint's runs depend on (compared as a whole when a run resumes from it)."""
    sig = {"plant": type(plant).__name__, "controller": type(controller).__name__, "x0": _digest(X0),
           "w0": _digest(W0), "run_ids": _digest(np.asarray(run_ids, dtype=np.int64)), **settings}
    fingerprint = getattr(plant, "fingerprint", None)
    if callable(fingerprint):
        sig["fingerprint"] = fingerprint()
    return json.loads(json.dumps(sig))


class LoopCheckpoint:
    """The checkpoint file of one :func:`run_closed_loop` call: ``save`` every ``every`` seconds (from the
    engine's step loop and between groups of runs), ``restore`` into the engine's arrays."""

    def __init__(self, path, every: float, signature: dict, controller, *, mid_run: bool):
        """path and every as checked by :func:`dcoc.checkpoint_files.check_checkpoint_args`."""
        self.path, self.every, self.signature, self.controller = path, float(every), signature, controller
        self.mid_run = mid_run  # the controller's state can be saved inside a run (see the module docstring)
        self.last, self.cost = time.perf_counter(), 0.0

    def due(self) -> bool:
        """``every`` seconds since the last write, and at least ten times as long as that write took (so a
        large checkpoint, of many recorded runs, costs at most a tenth of the run); every step where every = 0."""
        return time.perf_counter() - self.last >= (max(self.every, 10.0 * self.cost) if self.every else 0.0)

    def save_due(self, state, group: int, step: int, alive) -> None:
        """:meth:`save` where ``every`` seconds have passed since the last one."""
        if self.due():
            self.save(state, group, step, alive)

    def save(self, state, group: int, step: int, alive) -> None:
        """Write the engine's ``state`` (a :class:`dcoc.closed_loop._LoopState`) with the group ``group`` of runs
        next at step ``step`` with the runs ``alive`` still going (step 0 and no runs: the group has not started)."""
        start = time.perf_counter()
        rec, ids = state.rec, state.rec.ids
        lists = [rec.rec[i] for i in ids]
        n, p = state.X.shape[1], state.p
        arrays = {"X": state.X, "W": state.W, "exit_times": state.exit_times, "censored": state.censored,
                  "totals": state.totals, "alive": np.asarray(alive, dtype=np.int64),
                  "rec_len": np.array([len(r["t"]) for r in lists], dtype=np.int64),
                  "rec_t": np.array([t for r in lists for t in r["t"]], dtype=np.int64),
                  "rec_x": np.array([x for r in lists for x in r["x"]], dtype=float).reshape(-1, n),
                  "rec_u": np.array([u for r in lists for u in r["u"]], dtype=float).reshape(-1, p),
                  "rec_w": np.array([w for r in lists for w in r["w"]], dtype=np.int64),
                  "rec_m": np.array([m for r in lists for m in r["m"]], dtype=np.int64)}
        meta = {"group": int(group), "step": int(step)}
        if state.step_times is not None:
            arrays["st_len"] = np.array([len(state.step_times[i]) for i in ids], dtype=np.int64)
            arrays["st"] = np.array([s for i in ids for s in state.step_times[i]], dtype=float)
        if state.streams is not None:
            arrays["stream_buf"] = state.streams.buf
            meta["streams"] = [g.bit_generator.state for g in state.streams.gens]
        write_state_file(self.path, FORMAT, self.signature, self.controller, meta, **arrays)
        self.cost = time.perf_counter() - start
        self.last = time.perf_counter()

    def restore(self, state) -> tuple[int, int, np.ndarray]:
        """Load the checkpoint into ``state``; returns (group, step, alive) to continue from. Refuses a file of
        another format or of other runs with a :class:`dcoc.io.SolutionFileError` naming the file and the reason."""
        from .io import SolutionFileError

        meta, arrays = read_state_file(self.path, FORMAT, self.signature, "a closed-loop checkpoint")
        try:
            for name in ("X", "W", "exit_times", "censored", "totals"):
                target = getattr(state, name)
                target[...] = arrays[name].reshape(target.shape)
            ids, rec = state.rec.ids, state.rec.rec
            cut = np.cumsum(arrays["rec_len"])[:-1]
            per = {k: np.split(arrays[f"rec_{k}"], cut) if len(ids) else [] for k in ("t", "x", "u")}
            stoch = state.streams is not None
            for k in ("w", "m"):
                per[k] = np.split(arrays[f"rec_{k}"], cut) if stoch and len(ids) else [[] for _ in ids]
            for j, i in enumerate(ids):
                rec[i] = {"t": [int(t) for t in per["t"][j]], "x": list(per["x"][j]), "u": list(per["u"][j]),
                          "w": [int(w) for w in per["w"][j]], "m": [int(m) for m in per["m"][j]]}
            if state.step_times is not None:
                for i, s in zip(ids, np.split(arrays["st"], np.cumsum(arrays["st_len"])[:-1])):
                    state.step_times[i] = list(s)
            if stoch:
                state.streams.buf[...] = arrays["stream_buf"]
                for g, st in zip(state.streams.gens, meta["streams"], strict=True):
                    g.bit_generator.state = st
            group, step, alive = int(meta["group"]), int(meta["step"]), arrays["alive"]
        except (KeyError, ValueError, TypeError) as exc:
            raise SolutionFileError(f"checkpoint {self.path} is damaged: {type(exc).__name__}: {exc}") from None
        restore_controller(self.path, meta, self.controller)
        self.last = time.perf_counter()
        return group, step, alive

