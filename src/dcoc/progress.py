"""Progress bars (tqdm) for long solves and simulations; silent unless asked for and stderr is a terminal."""

from __future__ import annotations

import sys

from tqdm.auto import tqdm

__all__ = ["bar"]


def bar(total: int, *, enabled: bool, initial: int = 0, desc: str = "", unit: str = "it"):
    """A tqdm bar, disabled (a no-op with the same methods) when ``enabled`` is false or stderr is no terminal."""
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, leave=False, mininterval=0.5,
                disable=not (enabled and sys.stderr.isatty()))
