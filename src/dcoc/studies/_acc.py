"""The ACC sample figure shared by the DP and SMPC studies (Figures 4.10 and 5.5)."""

from __future__ import annotations

import numpy as np

from ..models import acc


def acc_sample_figure(ctx, tr, title: str, name: str) -> None:
    """Time gap, follower speed, acceleration and lead speed of one recorded run."""
    ctx.figure(name, draw_acc_sample, states=tr.states, controls=tr.controls[:-1, 0],
               lead_speeds=acc.LEAD_SPEEDS[tr.disturbances], exit_time=tr.exit_time, title=title)


def draw_acc_sample(d):
    from ._plot import mark_bounds, plt

    states = np.asarray(d["states"], dtype=float)
    t = np.arange(states.shape[0]) * acc.DT
    fig, ax = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    ax[0, 0].plot(t, states[:, 0] / states[:, 1], lw=0.6, label="follower")
    mark_bounds(ax[0, 0], (0.5, 2.5), label="bounds of G")
    ax[0, 0].set_ylabel("T_g [s]")
    ax[0, 0].legend(fontsize=8, loc="best")
    ax[0, 1].plot(t, states[:, 1], lw=0.6)
    mark_bounds(ax[0, 1], (30,), label="_nolegend_")
    ax[0, 1].set_ylabel("v_f [m/s]")
    ax[1, 0].step(t[:-1], d["controls"], where="post", lw=0.5)
    ax[1, 0].set_ylabel("a [m/s^2]")
    ax[1, 1].plot(t, d["lead_speeds"], lw=0.6)
    ax[1, 1].set_ylabel("v_l [m/s]")
    for a in ax[1]:
        a.set_xlabel("t [s]")
    fig.suptitle(f"{d['title']}: exit at {d['exit_time'] * acc.DT:.0f} s")
    fig.tight_layout()
    return fig
