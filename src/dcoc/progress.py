"""Progress bars (tqdm) for long solves and simulations; silent when output is not a terminal."""

from __future__ import annotations

import sys

from tqdm.auto import tqdm


def iteration_bar(total: int, initial: int = 0, desc: str = "", unit: str = "it"):
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, leave=False, mininterval=0.5,
                disable=not sys.stderr.isatty())
