"""Progress of long solves and simulations, when asked for: a tqdm bar on a terminal; without one (a log file, a
CI job, a notebook's captured stderr) a line when a phase starts, one a minute while it runs, and one when it ends,
so that a long run is never silent until it finishes."""

from __future__ import annotations

import sys
import time

from tqdm.auto import tqdm

__all__ = ["bar", "LineProgress"]


def bar(total: int, *, enabled: bool, initial: int = 0, desc: str = "", unit: str = "it"):
    """A tqdm bar on a terminal; :class:`LineProgress` when stderr is no terminal; disabled (a no-op with the same
    methods) when ``enabled`` is false."""
    if enabled and not sys.stderr.isatty():
        return LineProgress(total, initial=initial, desc=desc, unit=unit)
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, leave=False, mininterval=0.5,
                disable=not enabled)


class LineProgress:
    """The part of tqdm's interface the solvers use (update, set_postfix_str, close, disable, a context manager),
    written as lines to ``stream`` (stderr): at the start, every ``every`` seconds, and at the end."""

    def __init__(self, total: int, *, initial: int = 0, desc: str = "", unit: str = "it", every: float = 60.0,
                 stream=None):
        self.total, self.n, self.desc, self.unit, self.every = total, initial, desc or "progress", unit, every
        self.stream = stream if stream is not None else sys.stderr
        self.disable, self.postfix, self.closed = False, "", False
        self.start = self.last = time.perf_counter()
        self._line(f"started ({total} {unit} at most)" if total else "started")

    def _line(self, text: str) -> None:
        print(f"[dcoc] {self.desc}: {text}", file=self.stream, flush=True)

    def _state(self) -> str:
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        extra = f", {self.postfix}" if self.postfix else ""
        return f"{done} {self.unit}, {time.perf_counter() - self.start:.0f} s{extra}"

    def update(self, k: int = 1) -> None:
        self.n += k
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            self._line(self._state())

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        self.postfix = text

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._line("done, " + self._state())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
