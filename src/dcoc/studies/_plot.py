"""Matplotlib set-up for figures written by studies (no display needed)."""

try:
    import matplotlib
except ImportError as exc:  # pragma: no cover - exercised by the packaging test in a subprocess
    raise ImportError("the case studies draw figures with matplotlib: pip install 'dcoc[studies]'") from exc

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt"]
