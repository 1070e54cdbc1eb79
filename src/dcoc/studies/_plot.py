"""Matplotlib set-up for figures written by studies (no display needed)."""

try:
    import matplotlib
except ImportError as exc:  # pragma: no cover - exercised by the packaging test in a subprocess
    raise ImportError("the case studies draw figures with matplotlib: pip install 'dcoc[studies]'") from exc

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt", "finish_phase_plane", "mark_bounds"]


def finish_phase_plane(ax, lower, upper, style="k--", fontsize=8):
    """Draw the box G = [lower, upper] of a planar (r1, r2) state (labelled G), label the axes, add the legend."""
    (x0, y0), (x1, y1) = lower, upper
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], style, label="G")
    ax.set_xlabel("r1")
    ax.set_ylabel("r2")
    ax.legend(fontsize=fontsize)


def mark_bounds(ax, values, label: str = "bound of G", **style) -> None:
    """Horizontal lines at the bounds ``values`` of G on ``ax`` (red dotted unless ``style`` says otherwise); the
    first carries ``label``, so that a legend names them once."""
    style = {"color": "r", "ls": ":"} | style
    for i, v in enumerate(values):
        ax.axhline(v, label=label if i == 0 else "_nolegend_", **style)
