"""What the stochastic-DP studies share: iterations against the learning rate (Figures 4.6, 4.8, 4.9) and the
Monte-Carlo summary written as metrics."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic import stochastic_value_iteration


def delta_curve(problem, grid, operator, deltas, damping, *, gain=1.0, sweep="inplace", eps=0.01, initial=1.0,
                max_iter=20_000, progress=False):
    """Iterations to convergence for each delta (None where it did not converge) and the statuses; the solves are
    independent, so they run on the workers of a Dask cluster where one is in use (``dcoc run --scheduler``)."""
    from ..parallel import current_executor
    from ..progress import bar

    if operator.problem is not problem or operator.grid != grid:
        raise ValueError("the prebuilt operator was built for another problem or grid")
    with bar(len(deltas), enabled=progress, desc=f"delta sweep zeta={damping}") as pb:
        out = current_executor().map(_delta_run, [float(d) for d in deltas], tick=pb, operator=operator,
                                     settings=dict(gain=gain, damping=damping, sweep=sweep, eps=eps, initial=initial,
                                                   max_iter=max_iter))
    return [n for n, _ in out], [st for _, st in out]


def _delta_run(delta, *, operator, settings):
    """One point of :func:`delta_curve`: (iterations or None, status)."""
    r = stochastic_value_iteration(operator.problem, operator.grid, learning_rate=delta, operator=operator, **settings)
    return (r.iterations if r.success else None), r.status


def first_failure(deltas, iters):
    """The smallest delta that did not converge (None if all did)."""
    bad = [float(d) for d, n in zip(deltas, iters) if n is None]
    return min(bad) if bad else None


def best(deltas, iters):
    """(fewest iterations, its delta) over the converged runs, or (None, None)."""
    ok = [(n, float(d)) for d, n in zip(deltas, iters) if n is not None]
    return min(ok) if ok else (None, None)


def plot_curves(ctx, deltas, curves: dict, title: str, name: str, ylabel="iterations to max|e| <= 0.01"):
    """Iterations against delta, one curve per damping (Figures 4.6, 4.8, 4.9)."""
    ctx.figure(name, draw_curves, deltas=deltas, curves=curves, title=title, ylabel=ylabel)


def draw_curves(d):
    from matplotlib.ticker import MaxNLocator

    from ._plot import plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for (label, it), mk in zip(d["curves"].items(), ("ko", "rx", "go", "bs")):
        ax.plot(d["deltas"], np.asarray(it, dtype=float), mk, mfc="none", label=label)
    deltas = np.asarray(d["deltas"], dtype=float)
    if deltas.size > 1:
        ax.set_xlim(deltas.min(), deltas.max())
    if not any(np.isfinite(np.asarray(it, dtype=float)).any() for it in d["curves"].values()):
        ax.text(0.5, 0.5, "no setting converged within the iteration cap", ha="center", transform=ax.transAxes)
    ax.xaxis.set_major_locator(MaxNLocator(6))  # small deltas (5e-3 and below) ran their labels together
    ax.tick_params(axis="x", labelrotation=30)
    ax.set_xlabel("learning rate delta")
    ax.set_ylabel(d["ylabel"])
    ax.set_title(d["title"])
    ax.legend(fontsize=8)
    return fig


def mc_metrics(ctx, mc, prefix: str, dt: float | None = None, unit: str = "", tag: str = "") -> None:
    """mean, 95 % interval and the censored count of a Monte-Carlo result (``tag``: a suffix of the runs and
    censored keys, where one study writes several results under one prefix)."""
    s = mc.summary(dt)
    ctx.metric(f"{prefix}{unit}", round(s["mean"], 2))
    ctx.metric(f"{prefix}_ci95{unit}", [round(v, 2) for v in s["ci95"]])
    ctx.metric(f"{prefix}_runs{tag}", s["runs"])
    ctx.metric(f"{prefix}_censored{tag}", s["censored"])
    if s["censored"]:
        ctx.note(f"{prefix}{unit}: {s['censored']} of {s['runs']} runs were still in G at the cap of "
                 f"{s['max_steps']} steps (censored); the mean counts them at the cap and is a lower bound")


def note_unconverged(ctx, key: str, result) -> None:
    """A note where a value iteration whose policy a study evaluates stopped short of its tolerance."""
    if not result.success:
        ctx.note(f"{key}: value iteration stopped after {result.nit} sweeps ({result.status}, max |e| "
                 f"{float(result.max_error[-1]):.3g}); the Monte Carlo evaluates the greedy policy of those values")
