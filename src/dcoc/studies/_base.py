"""What a study is, and how a run is written: results.json (the contract of shared/studies.md), PNG figures and
a printed table of our numbers beside the dissertation's."""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Mapping

from .._version import __version__

__all__ = ["Study", "StudyRun", "REGISTRY", "register", "run_study", "format_table"]


@dataclass
class StudyRun:
    """What a study's code computed in one run."""

    quick: bool
    out: Path
    progress: bool = False
    config: Mapping = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    log: Callable[[str], None] = print

    def metric(self, key: str, value) -> None:
        self.metrics[key] = _plain(value)

    def note(self, text: str) -> None:
        self.notes.append(text)

    def save_figure(self, fig, name: str) -> None:
        """Save a matplotlib figure as PNG atomically."""
        path = self.out / f"{name}.png"
        tmp = self.out / f".{name}.tmp.png"
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        os.replace(tmp, path)
        self.figures.append(path.name)
        from ._plot import plt

        plt.close(fig)


@dataclass
class Study:
    """A case study: the dissertation's numbers (``reference``, the keys every run writes), the code that computes
    ours, and its settings for each mode as data (``modes['full']``, ``modes['quick']``: grids, runs, gains, ...),
    which the run reads from ``ctx.config`` and results.json records under ``settings['config']``."""

    id: str
    section: str
    title: str
    reference: dict
    run: Callable[[StudyRun], None]
    modes: dict = field(default_factory=lambda: {"full": {}, "quick": {}})

    def __post_init__(self):
        if set(self.modes) != {"full", "quick"}:
            raise ValueError(f"study {self.id}: modes must have the keys 'full' and 'quick', got {sorted(self.modes)}")
        missing = set(self.modes["full"]) ^ set(self.modes["quick"])
        if missing:
            raise ValueError(f"study {self.id}: the modes declare different settings {sorted(missing)}")

    def config(self, quick: bool) -> Mapping:
        return MappingProxyType(dict(self.modes["quick" if quick else "full"]))


REGISTRY: dict[str, Study] = {}


def register(study: Study) -> Study:
    REGISTRY[study.id] = study
    return study


def _plain(v):
    """JSON-ready numbers (NaN and inf become null)."""
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def format_table(study: Study, metrics: dict) -> str:
    keys = list(study.reference) + [k for k in metrics if k not in study.reference]
    rows = [("key", "ours", "dissertation")]
    for k in keys:
        ours = metrics.get(k, "missing")
        ref = study.reference.get(k)
        rows.append((k, _fmt(ours), "-" if ref is None else _fmt(ref)))
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [f"{study.id}: {study.title} (Section {study.section})"]
    for i, r in enumerate(rows):
        lines.append(f"  {r[0]:<{w[0]}}  {r[1]:>{w[1]}}  {r[2]:>{w[2]}}")
        if i == 0:
            lines.append("  " + "-" * (sum(w) + 4))
    return "\n".join(lines)


def _fmt(v, width: int = 36) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    text = str(v)
    return text if len(text) <= width else text[:width - 22] + "... (results.json)"


def run_study(study_id: str, quick: bool = False, out: str | os.PathLike | None = None, progress: bool = True,
              log: Callable[[str], None] = print) -> dict:
    """Run a study and write DIR/results.json (atomically, last) and its figures; returns the results dict."""
    if study_id not in REGISTRY:
        raise KeyError(f"unknown study {study_id!r}; known: {', '.join(sorted(REGISTRY))}")
    study = REGISTRY[study_id]
    out = Path(out) if out is not None else Path("results") / study_id
    out.mkdir(parents=True, exist_ok=True)
    run = StudyRun(quick=quick, out=out, progress=progress, log=log, config=study.config(quick))
    run.settings["config"] = dict(run.config)
    t0 = time.perf_counter()
    study.run(run)
    wall = time.perf_counter() - t0
    missing = [k for k in study.reference if k not in run.metrics]
    if missing:
        raise RuntimeError(f"study {study_id} did not compute {missing}")
    results = {
        "study": study.id,
        "mode": "quick" if quick else "full",
        "dcoc_version": __version__,
        "metrics": _plain(run.metrics),
        "reference": _plain(study.reference),
        "settings": _plain(run.settings),
        "notes": run.notes,
        "figures": run.figures,
        "wall_time_s": round(wall, 3),
    }
    tmp = out / ".results.json.tmp"
    tmp.write_text(json.dumps(results, indent=2, allow_nan=False))
    os.replace(tmp, out / "results.json")
    log(format_table(study, run.metrics))
    for n in run.notes:
        log(f"  note: {n}")
    log(f"  wrote {out / 'results.json'} and {len(run.figures)} figure(s) in {wall:.1f} s")
    return results
