"""What a study is, and how a run is written: results.json (the contract of shared/studies.md), PNG figures and
a printed table of our numbers beside the dissertation's."""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from .._version import __version__

__all__ = ["Study", "StudyRun", "REGISTRY", "register", "run_study", "redraw", "compare_runs", "format_table"]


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
    figure_data: dict = field(default_factory=dict)
    log: Callable[[str], None] = print
    figure_format: str = "png"
    checkpoints: Path | None = None  # the folder of the long solves' checkpoints (dcoc run --checkpoint)
    resume: bool = False  # continue those solves from their checkpoints (dcoc run --resume)
    parts: tuple = ()  # the study's declared parts (Study.parts)

    def solve_options(self, name: str) -> dict:
        """The run keywords of the long solve ``name``: this run's progress setting and
        :meth:`checkpoint_options`."""
        return {"progress": self.progress, **self.checkpoint_options(name)}

    def _stamp(self) -> dict:
        """What a run's numbers depend on (its checkpoints are kept for it): the version and the settings, not
        which parts run."""
        return {"version": __version__, "config": _plain({k: v for k, v in self.config.items() if k != "parts"}),
                "quick": self.quick}

    def checkpoint_options(self, name: str) -> dict:
        """With ``dcoc run --checkpoint`` or ``--resume``, the checkpoint keywords of the long computation
        ``name`` (a solve, a closed loop, a Monte Carlo): CHECKPOINTS/NAME.npz, continued where one is there;
        none otherwise."""
        if self.checkpoints is None:
            return {}
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        # the name carries a digest of the run's settings: a closed loop's checkpoint knows its initial states and
        # its controller's type, not the policy itself, so a run with other --set values must not find it
        digest = hashlib.sha256(json.dumps(self._stamp(), sort_keys=True).encode()).hexdigest()[:10]
        path = self.checkpoints / f"{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}-{digest}.npz"
        if self.resume and path.exists():
            self.note(f"{name} was resumed from its checkpoint: its time counts the resumed part only")
        return {"checkpoint": path, "resume": self.resume}

    def part(self, name: str, fn: Callable, *args, **kwargs):
        """Run ``fn(*args, **kwargs)``, the part ``name`` of the study, and return what it returns (plain JSON data
        that the study combines with other parts' after them, such as a row of a table; None where the part is not
        run). With ``dcoc run --checkpoint`` what the part recorded (metrics, settings, notes, figures) and returned
        is written to CHECKPOINTS/part-NAME.json once it has finished, and ``--resume`` takes it from there instead
        of running the part again (its figures are redrawn from their data), so an interrupted run of many hours
        loses only the part it was in. A part reads only its own results: what depends on several parts is made
        by the study from their returns. A part left out of the setting
        "parts" (``--set 'parts=[...]'``) is not run. A name "PART:ITEM" (a part of one item each, such as a
        chain or a grid of the settings) is kept apart per item and selected by PART."""
        declared = name.split(":", 1)[0]
        if self.parts and declared not in self.parts:
            raise ValueError(f"the study runs a part {declared!r} it does not declare; its parts: {list(self.parts)}")
        if self.parts and declared not in self.config["parts"]:
            return None
        file = re.sub(r"[^A-Za-z0-9_.-]", "_", name.replace(":", "--"))
        path = None if self.checkpoints is None else self.checkpoints / f"part-{file}.json"
        stamp = self._stamp()
        if path is not None and self.resume and path.exists():
            from ..io import SolutionFileError

            try:
                rec = json.loads(path.read_text())
                rec["metrics"], rec["settings"], rec["notes"], rec["figure_data"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise SolutionFileError(f"checkpoint {path} cannot be read as a part of a study run: {exc}; "
                                        f"remove it to run the part again") from None
            if {k: rec.get(k) for k in stamp} != json.loads(json.dumps(stamp)):
                raise SolutionFileError(f"checkpoint {path} was written by another revision or other settings (dcoc "
                                        f"{rec.get('version')}, config {rec.get('config')}): run with the same "
                                        f"--set, or remove it")
            self.metrics.update(rec["metrics"])
            self.settings.update(rec["settings"])
            self.notes.extend(rec["notes"])
            for fig_name, fig in rec["figure_data"].items():
                self.figure_data[fig_name] = fig
                self.figures.append(save_figure(_resolve_draw(fig["draw"])(fig["data"]), self.out, fig_name,
                                                self.figure_format))
            self.note(f"the part {name} was taken from its checkpoint (computed by the interrupted run; the wall "
                      f"time counts the resumed run only)")
            return rec.get("value")
        metrics, before = dict(self.metrics), _plain(self.settings)  # _plain copies: the part may change them
        notes, figures = len(self.notes), set(self.figure_data)
        value = json.loads(json.dumps(_plain(fn(*args, **kwargs)), allow_nan=False))
        if path is None:
            return value
        now = _plain(self.settings)
        rec = {**stamp, "part": name, "value": value,
               "metrics": {k: v for k, v in self.metrics.items() if k not in metrics or metrics[k] != v},
               "settings": {k: v for k, v in now.items() if k not in before or before[k] != v},
               "notes": self.notes[notes:],
               "figure_data": {k: v for k, v in self.figure_data.items() if k not in figures}}
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(rec, allow_nan=False))
        os.replace(tmp, path)
        return value

    def metric(self, key: str, value) -> None:
        self.metrics[key] = _plain(value)

    def note(self, text: str) -> None:
        self.notes.append(text)

    def map(self, fn: Callable, items, **common) -> list:
        """``[fn(item, progress=..., **common) for item in items]``, on the workers of the Dask cluster of
        ``dcoc run --scheduler`` where there is one (each task then without its own progress bar: one bar counts
        the tasks), else here, each with this run's progress setting."""
        from ..parallel import current_executor
        from ..progress import bar

        items = list(items)
        executor = current_executor()
        if executor.name == "local":
            return executor.map(fn, items, progress=self.progress, **common)
        with bar(len(items), enabled=self.progress, desc=f"{len(items)} tasks on the cluster", unit="task") as pb:
            return executor.map(fn, items, tick=pb, **common)

    def figure(self, name: str, draw: Callable[[dict], object], **data) -> None:
        """Record the data of figure ``name`` (plain JSON) in results.json and draw it from that record with
        ``draw(data) -> matplotlib Figure``: the same path ``dcoc plot DIR`` takes to redraw it without recomputing."""
        plain = json.loads(json.dumps(_plain(data, digits=7), allow_nan=False))
        self.figure_data[name] = {"draw": _draw_name(draw), "data": plain}
        self.figures.append(save_figure(draw(plain), self.out, name, self.figure_format))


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
    requires: tuple = ()  # (extra, module, ...): modules beyond dcoc[studies], and the extra that installs them
    # the names of the study's parts (``StudyRun.part``): each mode then has the setting "parts" (all of them), and
    # ``dcoc run STUDY --set 'parts=[...]'`` runs some of them alone
    parts: tuple = ()

    def missing(self) -> str | None:
        """Why this study cannot run here (a module of ``requires`` is not installed), or None."""
        import importlib.util

        if not self.requires:
            return None
        extra, *modules = self.requires
        absent = [m for m in modules if importlib.util.find_spec(m) is None]
        return (f"study {self.id} needs {', '.join(absent)}: pip install 'dcoc[{extra}]'" if absent else None)

    def __post_init__(self):
        if set(self.modes) != {"full", "quick"}:
            raise ValueError(f"study {self.id}: modes must have the keys 'full' and 'quick', got {sorted(self.modes)}")
        missing = set(self.modes["full"]) ^ set(self.modes["quick"])
        if missing:
            raise ValueError(f"study {self.id}: the modes declare different settings {sorted(missing)}")
        if self.parts:
            self.modes = {mode: {**cfg, "parts": list(self.parts)} for mode, cfg in self.modes.items()}

    def config(self, quick: bool, overrides: Mapping | None = None) -> Mapping:
        """The mode's settings, with ``overrides`` (a subset of its keys, each of the default's kind) applied."""
        cfg = dict(self.modes["quick" if quick else "full"])
        for key, value in (overrides or {}).items():
            if key not in cfg:
                raise ValueError(f"study {self.id} has no setting {key!r}; its settings: {', '.join(sorted(cfg))}")
            default = cfg[key]
            if default is not None and _kind(value) != _kind(default):
                raise ValueError(f"setting {key!r} of study {self.id} expects a {_kind(default)} like "
                                 f"{json.dumps(default)}, got {json.dumps(value)}")
            cfg[key] = float(value) if isinstance(default, float) and _kind(value) == "number" else value
        unknown = [p for p in cfg.get("parts", ()) if p not in self.parts] if self.parts else []
        if unknown:
            raise ValueError(f"setting 'parts' of study {self.id}: unknown part(s) {unknown}; its parts: "
                             f"{json.dumps(list(self.parts))}")
        return MappingProxyType(cfg)


def peak_memory_gb() -> float | None:
    """The process's peak resident memory so far in GB (None where the platform does not report it)."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return None
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9, 2)  # ru_maxrss: KiB on Linux


def _kind(value) -> str:
    """The JSON kind of a setting: overrides keep it (a number may stand for a number, a list for a list)."""
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, (list, tuple)):
        return "list"
    if isinstance(value, dict):
        return "mapping"
    return "string" if isinstance(value, str) else ("null" if value is None else type(value).__name__)


REGISTRY: dict[str, Study] = {}


FIGURE_FORMATS = ("png", "svg", "pdf")


def check_figure_format(fmt: str) -> str:
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    return fmt


def save_figure(fig, out: Path, name: str, fmt: str = "png") -> str:
    """Save a matplotlib figure as DIR/name.FMT (png, svg or pdf) atomically, close it, return the file name."""
    from ._plot import plt

    check_figure_format(fmt)
    tmp = out / f".{name}.tmp.{fmt}"
    fig.savefig(tmp, dpi=110, bbox_inches="tight", format=fmt)
    os.replace(tmp, out / f"{name}.{fmt}")
    plt.close(fig)
    return f"{name}.{fmt}"


def _draw_name(draw) -> str:
    name = f"{draw.__module__}:{draw.__qualname__}"
    if not draw.__module__.startswith("dcoc.studies.") or "<" in draw.__qualname__:
        raise ValueError(f"a figure's draw function must be a module-level function of dcoc.studies, got {name}")
    return name


def _resolve_draw(name: str):
    import importlib

    module, _, qual = name.partition(":")
    if not module.startswith("dcoc.studies.") or not qual.isidentifier():
        raise ValueError(f"results.json names an unknown draw function {name!r}")
    return getattr(importlib.import_module(module), qual)


def redraw(out: str | os.PathLike, log: Callable[[str], None] = print, fmt: str = "png") -> list[str]:
    """Draw every figure of the run in ``out`` again from its results.json (nothing is recomputed), as ``fmt``."""
    check_figure_format(fmt)
    out = Path(out)
    path = out / "results.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: run the study first (dcoc run STUDY --out {out})")
    results = json.loads(path.read_text())
    drawn = []
    for name, rec in results.get("figure_data", {}).items():
        try:
            fig = _resolve_draw(rec["draw"])(rec["data"])
        except KeyError as e:  # data of another version of the study than the draw function's
            version = results.get("dcoc_version")
            origin = (f"the file is from dcoc {version}, this is {__version__}" if version != __version__ else
                      "the file was written by another revision of the study")
            raise ValueError(f"{path}: the data of {name} have no {e.args[0]!r}, which this version's drawing "
                             f"needs ({origin}); run the study again to draw it") from None
        drawn.append(save_figure(fig, out, name, fmt))
    log(f"redrew {len(drawn)} figure(s) of {results.get('study')} in {out}")
    return drawn


# keys that measure computing time (and LP fallbacks under a solver time limit): what differs from run to run and
# machine to machine. Seconds and milliseconds that are results are not: exit times, periods, values, survival
# times, a Delta v in m/s, a velocity, a sampling period
TIMING_KEYS = (r"^(?!.*(exit|period|value|survival|dv_ms|_m_per_s|dt_mpc))"
               r".*(tcomp|_s$|_s_|solve_s|_ms|wall|build_s|fallbacks|_seconds|peak_memory)")


def compare_runs(a: str | os.PathLike, b: str | os.PathLike, ignore: str = TIMING_KEYS) -> dict:
    """Compare the metrics of two runs (two results.json files, two folders with results.json, or two folders of
    such folders) key by key, a nested table's entries one by one ("table.row.column"). Keys matching the regular
    expression ``ignore`` (wall times and what depends on them, such as LP fallbacks under a solver time limit) are
    counted apart. Returns {study: {"keys": n, "differ": [(key, a, b)], "ignored": n}}; a path that holds no run
    raises FileNotFoundError."""
    import re

    pattern = re.compile(ignore)
    a, b = Path(a), Path(b)
    if a.is_file():
        pairs = [(a, b)]
    elif (a / "results.json").exists():
        pairs = [(a / "results.json", b / "results.json")]
    else:
        pairs = [(f, b / f.parent.name / "results.json") for f in sorted(a.glob("*/results.json"))]
    if not pairs:
        raise FileNotFoundError(f"{a} is neither a results.json nor a folder with runs (no results.json in it or "
                                "in its subfolders)")
    out = {}
    for fa, fb in pairs:
        if not fb.exists():
            raise FileNotFoundError(f"{fb} does not exist (it is in {fa.parent})")
        ra, rb = json.loads(fa.read_text()), json.loads(fb.read_text())
        ma, mb = _flat(ra["metrics"]), _flat(rb["metrics"])
        keys = sorted(set(ma) | set(mb))
        diff = [(k, ma.get(k, "missing"), mb.get(k, "missing")) for k in keys
                if ma.get(k, "missing") != mb.get(k, "missing")]
        out[ra["study"]] = {"keys": len(keys), "differ": [d for d in diff if not pattern.search(d[0])],
                            "ignored": sum(1 for d in diff if pattern.search(d[0]))}
    return out


def _flat(metrics: dict, prefix: str = "") -> dict:
    """Nested dict metrics (a table of policies) as one key per leaf, "table.row.column", so that the timings
    inside a table are counted apart like any other."""
    out = {}
    for k, v in metrics.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def register(study: Study) -> Study:
    REGISTRY[study.id] = study
    return study


def _plain(v, digits: int | None = None):
    """JSON-ready numbers (NaN and inf become null); with ``digits``, float arrays are kept to that many
    significant digits (figure data: what a drawing can show, and it keeps results.json small)."""
    if digits is not None and isinstance(v, np.ndarray) and v.dtype.kind == "f" and v.ndim:
        v = np.array([float(f"{x:.{digits}g}") for x in v.ravel()]).reshape(v.shape)
    if hasattr(v, "tolist"):  # NumPy arrays and scalars
        v = v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): _plain(x, digits) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x, digits) for x in v]
    return v


def format_table(study: Study, metrics: dict, quick: bool = False) -> str:
    """Ours beside the dissertation's, key by key, with a column saying whether they match (within the report's
    1 %) and, where they differ for a reason every study shares, that reason (quick settings, a wall-clock time);
    the study's notes, printed after the table, give the others."""
    from .report import compare_value

    keys = list(study.reference) + [k for k in metrics if k not in study.reference]
    rows = [("key", "ours", "dissertation", "match", "")]
    for k in keys:
        ours = metrics.get(k, "missing")
        ref = study.reference.get(k)
        verdict = compare_value(ours, ref) if k in metrics else "differs"
        why = ""
        if verdict == "differs":
            why = "quick settings" if quick else ("wall-clock time, this machine" if re.search(TIMING_KEYS, k)
                                                  else "see the notes")
        rows.append((k, _fmt(ours), "-" if ref is None else _fmt(ref),
                     {"matches": "yes", "differs": "no", None: "-"}[verdict], why))
    w = [max(len(r[i]) for r in rows) for i in range(5)]
    mode = " [quick mode: reduced settings, numbers not comparable]" if quick else ""
    lines = [f"{study.id}: {study.title} (Section {study.section}){mode}"]
    for i, r in enumerate(rows):
        lines.append(f"  {r[0]:<{w[0]}}  {r[1]:>{w[1]}}  {r[2]:>{w[2]}}  {r[3]:>{w[3]}}  {r[4]}".rstrip())
        if i == 0:
            lines.append("  " + "-" * (sum(w) + 8))
    return "\n".join(lines)


def _fmt(v, width: int = 36) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    text = str(v)
    return text if len(text) <= width else text[:width - 22] + "... (results.json)"


def run_study(study_id: str, quick: bool = False, out: str | os.PathLike | None = None, progress: bool = True,
              log: Callable[[str], None] = print, overrides: Mapping | None = None,
              figure_format: str = "png", checkpoints: bool = False, resume: bool = False) -> dict:
    """Run a study and write DIR/results.json (atomically, last) and its figures; returns the results dict.
    ``overrides`` replaces some of the mode's settings (``dcoc run STUDY --set KEY=VALUE``); results.json records
    them, and such a run goes to results/STUDY-set (results/STUDY-quick-set) unless ``out`` is given, so that it
    never replaces a run of the study's own settings. ``checkpoints``: the long solves write checkpoints into
    DIR/checkpoints, and ``resume`` (which implies it) continues an interrupted run from them; the folder is removed
    once results.json is written. Ctrl-C ends the run (after the solve's checkpoint) and writes no results."""
    if study_id not in REGISTRY:
        raise KeyError(f"unknown study {study_id!r}; known: {', '.join(sorted(REGISTRY))}")
    study = REGISTRY[study_id]
    why = study.missing()
    if why:
        raise ModuleNotFoundError(why)
    config = study.config(quick, overrides)  # checked before anything is written
    check_figure_format(figure_format)
    if out is None:
        out = Path("results") / (study_id + ("-quick" if quick else "") + ("-set" if overrides else ""))
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    run = StudyRun(quick=quick, out=out, progress=progress, log=log, config=config, figure_format=figure_format,
                   checkpoints=out / "checkpoints" if checkpoints or resume else None, resume=resume,
                   parts=tuple(study.parts))
    run.settings["config"] = dict(run.config)
    if overrides:
        run.settings["overrides"] = dict(overrides)
    from ..parallel import current_executor

    executor = current_executor()
    if executor.name != "local":
        run.settings["cluster"] = {"executor": executor.name, "workers": len(executor.workers)}
    from ..dp.engine import interrupts_propagate

    t0 = time.perf_counter()
    with interrupts_propagate():  # never results from a solve cut short
        study.run(run)
    wall = time.perf_counter() - t0
    # a key the run did not compute is written as null and named, never a reason to lose what it did compute: a run
    # with overrides may leave out what the keys need (a grid left out of rocket-attitude's ``grids``); in a run of
    # the study's own settings it is the study's error, raised once results.json is on disk
    missing = [k for k in study.reference if k not in run.metrics]
    for k in missing:
        run.metrics[k] = None
    if missing:
        run.notes.append(f"not computed (null): {', '.join(missing)}" + (" (left out by the overridden settings)"
                                                                         if overrides else ""))
    left_out = [p for p in study.parts if p not in config.get("parts", study.parts)]
    if run.checkpoints is not None and left_out:  # kept: a later run of the other parts with --resume takes these
        run.notes.append(f"the checkpoints in {run.checkpoints} are kept, since parts were left out "
                         f"({', '.join(left_out)}): the same --out with --resume runs the others and takes these "
                         "from there")
    results = {
        "study": study.id,
        "mode": "quick" if quick else "full",
        "dcoc_version": __version__,
        "metrics": _plain(run.metrics),
        "reference": _plain(study.reference),
        "settings": _plain(run.settings),
        "notes": run.notes,
        "missing_keys": missing,
        "figures": run.figures,
        "figure_data": run.figure_data,
        "wall_time_s": round(wall, 3),
    }
    tmp = out / ".results.json.tmp"
    tmp.write_text(json.dumps(results, indent=2, allow_nan=False))
    os.replace(tmp, out / "results.json")
    if run.checkpoints is not None and run.checkpoints.exists() and not left_out:
        shutil.rmtree(run.checkpoints)  # the run is complete: nothing left to resume
    log(format_table(study, run.metrics, quick))
    for n in run.notes:
        log(f"  note: {n}")
    log(f"  wrote {out / 'results.json'} and {len(run.figures)} figure(s) in {wall:.1f} s")
    if missing and not overrides:
        raise RuntimeError(f"study {study_id} did not compute {missing} (written as null in {out / 'results.json'})")
    return results
