"""``dcoc report DIR``: one self-contained HTML page from every results.json under DIR: the studies as a table,
then per study our numbers beside the dissertation's with the difference marked, the notes, the settings and wall
time, and the figures embedded as data URIs (PNG and SVG as images, PDF as a download link). Written atomically (a
temporary file, then a rename)."""

from __future__ import annotations

import base64
import html
import json
import math
import os
from pathlib import Path

__all__ = ["write_report", "find_results", "compare_value", "REL_TOL"]

REL_TOL = 0.01  # a number within 1 % of the dissertation's counts as matching (marked otherwise)
_MIME = {".png": "image/png", ".svg": "image/svg+xml", ".pdf": "application/pdf"}

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; max-width: 1100px; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; }
td, th { border: 1px solid #ccc; padding: 2px 8px; text-align: right; font-size: 0.9em; }
td:first-child, th:first-child { text-align: left; }
tr.differs td { background: #fde8e8; }
tr.matches td { background: #e8f6e8; }
img { max-width: 100%; border: 1px solid #eee; margin: 0.3em 0; }
pre { background: #f6f6f6; padding: 0.5em; overflow-x: auto; font-size: 0.8em; }
"""


def find_results(root: str | os.PathLike) -> list[Path]:
    """Every results.json below ``root`` (root itself included), sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a folder")
    return sorted(root.rglob("results.json"))


def compare_value(ours, ref) -> str | None:
    """'matches', 'differs', or None where there is nothing to compare (no reference, or not numbers)."""
    if ref is None:
        return None
    if isinstance(ours, bool) or isinstance(ref, bool):
        return "matches" if ours == ref else "differs"
    if isinstance(ours, (int, float)) and isinstance(ref, (int, float)):
        if not math.isfinite(float(ours)):
            return "differs"
        scale = max(abs(float(ref)), 1e-12)
        return "matches" if abs(float(ours) - float(ref)) <= REL_TOL * scale else "differs"
    return "matches" if ours == ref else "differs"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    text = json.dumps(v) if isinstance(v, (list, dict)) else str(v)
    return text if len(text) <= 120 else text[:117] + "..."


def _difference(ours, ref) -> str:
    if isinstance(ours, bool) or isinstance(ref, bool) or not isinstance(ours, (int, float)) \
            or not isinstance(ref, (int, float)) or ref == 0:
        return ""
    return f"{100.0 * (float(ours) - float(ref)) / abs(float(ref)):+.1f} %"


def _study_section(path: Path, res: dict) -> tuple[str, dict]:
    sid = res.get("study", path.parent.name)
    metrics, ref = res.get("metrics", {}), res.get("reference", {})
    keys = list(ref) + [k for k in metrics if k not in ref]
    counts = {"keys": len(keys), "compared": 0, "differ": 0}
    rows = []
    for k in keys:
        ours = metrics.get(k, "missing")
        verdict = compare_value(ours, ref.get(k)) if k in metrics else "differs"
        if verdict is not None:
            counts["compared"] += 1
            counts["differ"] += verdict == "differs"
        cls = f' class="{verdict}"' if verdict else ""
        rows.append(f"<tr{cls}><td>{html.escape(k)}</td><td>{html.escape(_fmt(ours))}</td>"
                    f"<td>{'-' if ref.get(k) is None else html.escape(_fmt(ref.get(k)))}</td>"
                    f"<td>{_difference(ours, ref.get(k)) if k in metrics else ''}</td></tr>")
    figs = []
    for name in res.get("figures", []):
        fig = path.parent / name
        if fig.exists():
            data = base64.b64encode(fig.read_bytes()).decode("ascii")
            mime = _MIME.get(fig.suffix.lower(), "application/octet-stream")
            shown = (f'<img alt="{html.escape(name)}" src="data:{mime};base64,{data}">' if mime.startswith("image/")
                     else f'<a download="{html.escape(name)}" href="data:{mime};base64,{data}">{html.escape(name)}</a>')
            figs.append(f"<figure>{shown}<figcaption>{html.escape(name)}</figcaption></figure>")
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in res.get("notes", []))
    body = (f'<h2 id="{html.escape(sid)}">{html.escape(sid)} <small>({html.escape(res.get("mode", "?"))}, '
            f'{res.get("wall_time_s", float("nan")):.1f} s, dcoc {html.escape(str(res.get("dcoc_version")))})'
            f"</small></h2><p>{html.escape(str(path.parent))}</p>"
            "<table><tr><th>key</th><th>ours</th><th>dissertation</th><th>difference</th></tr>"
            + "".join(rows) + "</table>" + (f"<ul>{notes}</ul>" if notes else "")
            + "<details><summary>settings</summary><pre>"
            + html.escape(json.dumps(res.get("settings", {}), indent=1)) + "</pre></details>" + "".join(figs))
    return body, {"study": sid, "mode": res.get("mode"), "wall": res.get("wall_time_s"), **counts}


def write_report(root: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """Write the report of every run under ``root`` to ``out`` (default ROOT/report.html); returns its path."""
    root = Path(root)
    paths = find_results(root)
    if not paths:
        raise FileNotFoundError(f"no results.json under {root}: run studies first (dcoc run STUDY --out DIR)")
    sections, summary = [], []
    for p in paths:
        try:
            res = json.loads(p.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{p} cannot be read as a results file: {exc}") from None
        body, row = _study_section(p, res)
        sections.append(body)
        summary.append(row)
    head = "".join(f'<tr><td><a href="#{html.escape(r["study"])}">{html.escape(r["study"])}</a></td>'
                   f"<td>{html.escape(str(r['mode']))}</td><td>{r['keys']}</td><td>{r['compared']}</td>"
                   f"<td>{r['differ']}</td><td>{_fmt(r['wall'])}</td></tr>" for r in summary)
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>dcoc report</title>"
            f"<style>{_STYLE}</style></head><body><h1>dcoc: the studies beside the dissertation</h1>"
            f"<p>{len(summary)} run(s) under {html.escape(str(root))}. A number within {100 * REL_TOL:g} % of the "
            "dissertation's is marked green, otherwise red; keys without a published value are not marked.</p>"
            "<table><tr><th>study</th><th>mode</th><th>keys</th><th>compared</th><th>differ</th><th>wall (s)</th>"
            f"</tr>{head}</table>" + "".join(sections) + "</body></html>")
    out = Path(out) if out is not None else root / "report.html"
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, out)
    return out
