"""Matplotlib set-up for figures written by studies (no display needed)."""

try:
    import matplotlib
except ImportError as exc:  # pragma: no cover - exercised by the packaging test in a subprocess
    raise ImportError("the case studies draw figures with matplotlib: pip install 'dcoc[studies]'") from exc

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt", "finish_phase_plane"]


def finish_phase_plane(ax, lower, upper, style="k--", fontsize=8):
    """Draw the box G = [lower, upper] of a planar (r1, r2) state, label the axes, add the legend."""
    (x0, y0), (x1, y1) = lower, upper
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], style)
    ax.set_xlabel("r1")
    ax.set_ylabel("r2")
    ax.legend(fontsize=fontsize)
