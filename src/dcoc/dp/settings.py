"""Frozen, documented settings of the grid-DP solvers (one field, one docstring, as do-mpc's settings), separate from
the run options (progress, callback, checkpoint, threads) that do not change the answer. ``dataclasses.asdict`` of
a settings object is what results, studies and checkpoints record."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ..validation import check_choice, check_int, check_number

__all__ = ["VISettings", "StochasticVISettings", "BaseTrajectorySettings", "LayeredSettings", "ADPSettings",
           "RunOptions", "apply_overrides", "prepare_run", "check_number"]





def _check_backend(value):
    if value is None or isinstance(value, str):
        from ..kernels import get_backend

        get_backend(value)  # names the known backends if not one of them
    return value


@dataclass(frozen=True)
class _Iterative:
    """Fields of every iterative grid solver."""

    eps: float = 1e-3
    """Stop when max |e_n| <= eps over the grid, (2.67)."""
    max_iter: int = 100_000
    """The most sweeps to make."""
    divergence_threshold: float | None = None
    """Report 'diverged' when max |e_n| exceeds it (or is not finite). None: eps / machine epsilon (4.5e12 for
    eps = 1e-3), where double precision can no longer resolve eps. Below it growing errors may still turn: for
    k > 1 the iteration is non-normal, and errors can grow by orders of magnitude before they decay (LEO 1)."""
    beyond_grid: str = "clamp"
    """'clamp' or 'zero': the value of a successor in G but outside the grid box (:mod:`dcoc.interpolation`)."""
    backend: object = None
    """Kernel backend: 'numba' (default, compiled), 'numpy' (the reference) or a backend object."""

    # fields that may differ between a checkpoint and the run that resumes it (they do not change the iterate)
    RESUMABLE = ("eps", "max_iter", "divergence_threshold", "backend")

    def __post_init__(self):
        object.__setattr__(self, "eps", check_number(self.eps, "eps", low=0.0, low_inclusive=False))
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", 1))
        if self.divergence_threshold is not None:
            object.__setattr__(self, "divergence_threshold", check_number(
                self.divergence_threshold, "divergence_threshold", low=0.0, low_inclusive=False, allow_inf=True))
        check_choice(self.beyond_grid, "beyond_grid", ("clamp", "zero"))
        _check_backend(self.backend)

    @property
    def threshold(self) -> float:
        """The divergence threshold in force."""
        if self.divergence_threshold is None:
            return self.eps / np.finfo(float).eps
        return self.divergence_threshold

    def record(self) -> dict:
        """The settings as plain data (for results, studies and checkpoints)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = "array"
            elif f.name == "backend" and v is not None and not isinstance(v, str):
                v = type(v).__name__
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


@dataclass(frozen=True)
class _Gains(_Iterative):
    """Fields of proportional-feedback value iteration."""

    gain: float = 1.0
    """k of (2.25) / (4.35), or k_0 of (2.37), (4.48)-(4.49) when ``learning_rate > 0``."""
    learning_rate: float = 0.0
    """delta of (2.37) / (4.48)-(4.49); 0 gives a constant gain."""
    damping: float | None = None
    """zeta of (4.49) in (0, 1]; None: no damping."""
    gain_bounds: tuple | None = None
    """(k_min, k_max) clipping the adaptive gains; None: unclipped."""
    sweep: str = "jacobi"
    """'jacobi' (every state from the previous iterate) or 'inplace' (Gauss-Seidel, lexicographic order)."""

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "gain", check_number(self.gain, "gain"))
        object.__setattr__(self, "learning_rate", check_number(self.learning_rate, "learning_rate", low=0.0))
        if self.damping is not None:
            z = check_number(self.damping, "damping")
            if not 0 < z <= 1:
                raise ValueError(f"damping (zeta) must be in (0, 1], got {self.damping}")
            object.__setattr__(self, "damping", z)
        if self.gain_bounds is not None:
            if not isinstance(self.gain_bounds, (tuple, list, np.ndarray)) or len(self.gain_bounds) != 2:
                raise ValueError(f"gain_bounds must be a pair (k_min, k_max), got {self.gain_bounds!r}")
            kmin, kmax = (check_number(b, "gain_bounds", allow_inf=True) for b in self.gain_bounds)
            if kmin > kmax:
                raise ValueError(f"gain_bounds must have k_min <= k_max, got {self.gain_bounds}")
            object.__setattr__(self, "gain_bounds", (kmin, kmax))
        check_choice(self.sweep, "sweep", ("jacobi", "inplace"))

    def gain_rule(self):
        from .gain import GainRule

        return GainRule(self.gain, self.learning_rate, self.damping, self.gain_bounds)


@dataclass(frozen=True)
class VISettings(_Gains):
    """Settings of :func:`dcoc.value_iteration` (Section 2.3)."""

    initial: object = "exit-sets"
    """V_0: a number, an array of the grid's shape, or 'exit-sets' (Section 2.6.1.1: V_0 = 2 on H (2.26) and
    V = max_u g on K0 (2.27))."""
    hold_k0: bool | None = None
    """Keep V fixed on K0 (None: True with 'exit-sets', else False)."""

    def __post_init__(self):
        super().__post_init__()
        if isinstance(self.initial, str):
            check_choice(self.initial, "initial", ("exit-sets",))
        elif np.ndim(self.initial) == 0:
            object.__setattr__(self, "initial", check_number(self.initial, "initial"))

    @property
    def holds_k0(self) -> bool:
        return isinstance(self.initial, str) if self.hold_k0 is None else bool(self.hold_k0)

    def record(self) -> dict:
        out = super().record()
        out["hold_k0"] = self.holds_k0
        return out


@dataclass(frozen=True)
class StochasticVISettings(_Gains):
    """Settings of :func:`dcoc.stochastic_value_iteration` (Section 4.4, and 4.5.2 for hybrid problems)."""

    eps: float = 0.01
    """Stop when max over grid x W of |e_n| <= eps."""
    sweep: str = "inplace"
    """'inplace' (Gauss-Seidel, lexicographic, the disturbance index fastest) or 'jacobi'."""
    initial: float = 1.0
    """V_0 on G x W (0 outside G)."""

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "initial", check_number(self.initial, "initial"))


@dataclass(frozen=True)
class BaseTrajectorySettings(_Iterative):
    """Settings of :func:`dcoc.dp.base_trajectory_vi` (Section 2.5, Algorithms 2.2-2.3)."""

    max_iter: int = 10_000
    """The most sweeps of Algorithm 2.3."""
    base_control: object = None
    """The base policy: None (u = 0, Assumption 2.3), a control vector, or a callable pi_0(x)."""
    i_th: object = None
    """Freeze the maximizing pair after i_th >= 1 sweeps (Remark 2.8): an int for every state, a callable
    ``i_th(X) -> (S,)`` of the grid states giving each its own (``np.inf``: never; rocket-attitude's "i_th(x) = 8
    for all x with m >= 0.77 kg"), or None: never."""
    initial: str = "base-exit"
    """V_0: 'base-exit' (tau(x, pi_0), Algorithm 2.2, line 1 of Algorithm 2.3) or 'exit-sets' (1 on K0 of (2.27),
    2 elsewhere in G: the initialization of Section 2.6.4.4)."""
    sweep: str = "jacobi"
    """'jacobi' (V_n from F_{n-1}, as Algorithm 2.3 prints it) or 'inplace' (each state from the values so far, in
    the order of ``sweep_axis``)."""
    sweep_axis: int | None = None
    """With sweep='inplace': visit the states in increasing order of this state component (a resource that the
    switching controls lower, so lower levels are final first), grid order among equal ones; None: grid order."""
    max_steps: int = 1_000_000
    """The longest base trajectory allowed (Assumption 2.4 needs a finite exit time)."""
    stage_axis: int | None = None
    """A state component on exact resource levels: one matrix-free pass per level (see the module docstring)."""
    clock_axis: int | None = None
    """With ``stage_axis``: a state component that every step increases (the time), the last one besides
    ``stage_axis``, where the base trajectories and switches are the same at every level (checked on sampled
    starts, as for ``shared_successors``). The pass then takes the starts one node of the clock at a time, from the
    last, simulating each once and replaying its recorded successors for every level (:mod:`dcoc.dp.clocked`): the
    level-by-level values bit for bit, the trajectories simulated once instead of once a level, one node's
    successors in memory. Needs the problem's compiled dynamics; with a backend without the record and replay
    kernels the pass runs level by level (a warning says so)."""
    layer_axis: int | None = None
    """A time component that the base step and every switching control increase (later times beyond the grid on
    its last layer): the layers are solved from the last to the first, each by its own sweeps (``sweep``, up to
    ``max_iter``, to ``eps``) or by policy iteration (``layer_solve``), with only its own base trajectories'
    successors stored (see the module docstring);
    ``i_th`` and ``initial`` have no effect. Not with ``stage_axis``."""
    layer_solve: str = "sweeps"
    """With ``layer_axis``: 'sweeps' (each layer iterated by sweeps of (2.57) until max |V_n - V_n-1| <= eps) or
    'policy' (policy iteration: a sweep picks each state's maximizing pair, the values of those pairs are solved
    exactly, the limit of Remark 2.8's frozen sweeps, as one sparse linear system of the layer's states, until a
    sweep changes no value by more than eps; ``max_iter`` counts those sweeps)."""
    memory_limit: float = 8e9
    """Bytes the stored successors of the base trajectories may take (without ``stage_axis``; with
    ``layer_axis``, those of one layer)."""
    chunk: int = 400_000
    """Trajectories per chunk of the per-level pass."""
    values: str = "float64"
    """The value array of the per-level pass (``stage_axis``): 'float64', or 'float32' for half the memory (a grid
    whose float64 values do not fit). Each stored value is then rounded to 24 bits (at most 1.5e-5 steps at 500
    steps); the interpolation sums in float64 with weights summing to 1, so after L levels the values differ from
    the float64 pass by at most L such roundings."""
    shared_successors: bool | None = None
    """The per-level pass (``stage_axis``) where the base trajectories and their switching successors are the same
    at every level (the dynamics of the other axes do not depend on the resource; checked on sampled starts at
    levels 0, 1, the middle and the top): True computes them once, stores them (float32 fractions, as the stored
    sweeps do) and evaluates each level from them (with a compiled backend skipping the successors that an upper
    bound shows cannot raise a start's maximum; False simulates them again at every level and stores nothing (with
    a compiled backend skipping alike the interpolation of the successors on the level below that cannot raise it);
    either skip changes a maximum by at most the rounding of an interpolation (a few units in the last place,
    :func:`dcoc.kernels.base_trajectory._may_raise`);
    None chooses True where that holds, the grid has at least 10 million states, the backend has ``shared_level``,
    and the stored successors fit in ``memory_limit`` and, with the values, in 85 % of the machine's memory."""

    RESUMABLE = _Iterative.RESUMABLE + ("chunk", "memory_limit")

    def __post_init__(self):
        super().__post_init__()
        check_choice(self.values, "values", ("float64", "float32"))
        if self.shared_successors is not None and not isinstance(self.shared_successors, (bool, np.bool_)):
            raise TypeError(f"shared_successors must be True, False or None, got {self.shared_successors!r}")
        if self.values != "float64" and self.stage_axis is None:
            raise ValueError("values='float32' needs stage_axis (the per-level pass); the stored sweeps keep float64")
        if self.i_th is not None and not callable(self.i_th):
            object.__setattr__(self, "i_th", check_int(self.i_th, "i_th (an int >= 1, a callable of X, or None)", 1))
        if self.initial not in ("base-exit", "exit-sets"):
            raise ValueError(f"initial must be 'base-exit' or 'exit-sets', got {self.initial!r}")
        check_choice(self.sweep, "sweep", ("jacobi", "inplace"))
        if self.sweep_axis is not None:
            object.__setattr__(self, "sweep_axis", check_int(self.sweep_axis, "sweep_axis", 0))
        if self.clock_axis is not None:
            object.__setattr__(self, "clock_axis", check_int(self.clock_axis, "clock_axis", 0))
            if self.stage_axis is None:
                raise ValueError("clock_axis needs stage_axis (the per-level pass it reorders)")
        if self.layer_axis is not None:
            object.__setattr__(self, "layer_axis", check_int(self.layer_axis, "layer_axis", 0))
            if self.stage_axis is not None:
                raise ValueError("give stage_axis or layer_axis, not both")
        check_choice(self.layer_solve, "layer_solve", ("sweeps", "policy"))
        object.__setattr__(self, "max_steps", check_int(self.max_steps, "max_steps", 1))
        object.__setattr__(self, "chunk", check_int(self.chunk, "chunk", 1))

    def record(self) -> dict:
        out = super().record()
        b = self.base_control
        out["base_control"] = "callable" if callable(b) else (None if b is None else np.asarray(b).tolist())
        if callable(self.i_th):
            out["i_th"] = "callable"
        return out


@dataclass(frozen=True)
class LayeredSettings(_Iterative):
    """Settings of :func:`dcoc.dp.layered.layered_value_iteration` (the backward layer pass)."""

    max_iter: int = 100_000
    """The most sweeps per time layer."""
    initial: float = 0.0
    """V_0 on G."""


@dataclass(frozen=True)
class ADPSettings:
    """Settings of :func:`dcoc.dp.adp_value_iteration` (Algorithm 2.1, Section 2.4; Algorithm 4.1, Section 4.5.3)."""

    gain: float = 1.0
    """k of (2.25) / (4.35): V_train <- V_train + k e_n."""
    eps: float = 0.1
    """Stop when max |e_n| over the training set is <= eps (Algorithm 2.1, line 5)."""
    max_iter: int = 1000
    """The most iterations (fits of the approximator)."""
    initial: float = 1.0
    """V_train,x at the start (Algorithm 2.1, line 3: 1 in Section 2.6.2; Algorithm 4.1, line 2: 0)."""
    batch_size: int | None = None
    """None: one fit on the whole training set per iteration (Algorithm 2.1, line 9); n_mb: the mini-batch updates
    of Algorithm 4.1, lines 6-12 (the training set size must be a multiple of n_mb)."""
    passes: int = 1
    """With ``batch_size``: passes over the mini-batches per iteration (Algorithm 4.1 makes 1; a network trained
    with a small learning rate lags its targets, more passes let it follow)."""
    stop: str = "printed"
    """'printed': max |e_n| <= eps; 'modified': Algorithm 4.1's rule of Section 4.5.3 as well: converged at V~_n
    when max |e_n| < ``near`` and max |e_n+1| > max |e_n|; not converged when max |e_n| > ``blowup`` at an
    iteration n >= ``blowup_after``."""
    near: float = 0.05
    """The 0.05 of the modified rule."""
    blowup: float = 1.0
    """The 1 of the modified rule."""
    blowup_after: int = 100
    """The 100 of the modified rule."""
    divergence_threshold: float | None = None
    """'diverged' when max |e_n| exceeds it or is not finite; None: eps / machine epsilon."""
    beyond_training: str = "extrapolate"
    """The value of a successor in G but outside the bounding box of the training set: 'extrapolate' (the
    approximator's own prediction, (2.38) as printed) or 'zero' (0 there, as ``beyond_grid='zero'`` of grid DP
    and the reading of leo1 / leo2; a linear-trend Kriging model extrapolates linearly, which makes LEO 2 diverge)."""
    residual: str = "train"
    """What e_n is measured against: 'train', V_train as (4.64) prints it; 'prediction', V~_n(x) as (2.25) reads
    with V_n = V~_n. The same for an interpolating approximator (Kriging); for a network that has not yet fitted
    V_train, 'train' reports a small error while V~ is still far from V_train, 'prediction' does not."""

    RESUMABLE = ("eps", "max_iter", "divergence_threshold")

    def __post_init__(self):
        object.__setattr__(self, "gain", check_number(self.gain, "gain"))
        object.__setattr__(self, "eps", check_number(self.eps, "eps", low=0.0, low_inclusive=False))
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", 1))
        object.__setattr__(self, "initial", check_number(self.initial, "initial"))
        if self.batch_size is not None:
            object.__setattr__(self, "batch_size", check_int(self.batch_size, "batch_size", 1))
        object.__setattr__(self, "passes", check_int(self.passes, "passes", 1))
        check_choice(self.stop, "stop", ("printed", "modified"))
        check_choice(self.residual, "residual", ("train", "prediction"))
        check_choice(self.beyond_training, "beyond_training", ("extrapolate", "zero"))
        object.__setattr__(self, "near", check_number(self.near, "near", low=0.0, low_inclusive=False))
        object.__setattr__(self, "blowup", check_number(self.blowup, "blowup", low=0.0, low_inclusive=False))
        object.__setattr__(self, "blowup_after", check_int(self.blowup_after, "blowup_after", 0))
        if self.divergence_threshold is not None:
            object.__setattr__(self, "divergence_threshold", check_number(
                self.divergence_threshold, "divergence_threshold", low=0.0, low_inclusive=False, allow_inf=True))

    @property
    def threshold(self) -> float:
        return self.eps / np.finfo(float).eps if self.divergence_threshold is None else self.divergence_threshold

    def record(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class RunOptions:
    """How a solve runs, not what it computes: none of these changes the answer."""

    progress: bool = False
    """Show a progress bar (tqdm; silent when stderr is not a terminal)."""
    callback: object = None
    """``callback(n, max |e_n|)`` after every sweep (or pass)."""
    checkpoint: object = None
    """Path of an atomic checkpoint, written every ``checkpoint_every`` seconds and at the end."""
    checkpoint_every: float = 60.0
    """Seconds between checkpoints."""
    resume: bool = False
    """Start from ``checkpoint`` if it exists (refused if it was written by another solver or settings)."""
    threads: int | None = None
    """Threads of the kernel backend (None: its default)."""

    def __post_init__(self):
        from ..checkpoint_files import check_checkpoint_args

        check_checkpoint_args(self.checkpoint, self.resume, self.checkpoint_every)
        if self.callback is not None and not callable(self.callback):
            raise TypeError(f"callback must be callable as callback(n, max_error), got {type(self.callback).__name__}")
        if self.threads is not None:
            check_int(self.threads, "threads", 1)


def apply_overrides(cls, settings, overrides: dict, where: str):
    """``settings`` (an instance of ``cls`` or None) with the keyword ``overrides``; unknown names are refused."""
    if settings is None:
        settings = cls()
    elif not isinstance(settings, cls):
        raise TypeError(f"settings must be a {cls.__name__}, got {type(settings).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise TypeError(f"{where}() got unknown setting(s) {unknown}; the settings are {sorted(names)}")
    return replace(settings, **overrides) if overrides else settings


def prepare_run(cls, settings, overrides: dict, where: str, options, run_kwargs: dict):
    """What every solver front-end does first: the settings (with keyword overrides), the run options (given, or
    made from the keywords), and the kernel backend. Returns (settings, options, backend)."""
    from ..kernels import get_backend

    settings = apply_overrides(cls, settings, overrides, where)
    options = options or RunOptions(**run_kwargs)
    return settings, options, get_backend(settings.backend)
