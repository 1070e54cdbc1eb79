"""What a reader needs from a figure, checked on the matplotlib Figure a study's draw function returns (issue 17,
item 5): a title, both axes labelled wherever data are drawn (an axis shared with a labelled one counts), every
line of an axes that draws more than one found in a legend of the figure (by its label, or by its colour, line
style and marker: stacked panels may share one legend), and tick labels that do not run into each other."""

from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.colors import to_hex
from matplotlib.transforms import Bbox


def _data_artists(ax: Axes) -> list:
    return [a for a in (*ax.lines, *ax.collections, *ax.images, *ax.patches) if a.get_visible()]


def _style(artist) -> tuple:
    """What tells a line apart in a legend: colour, line style, marker."""
    color = artist.get_color() if hasattr(artist, "get_color") else None
    marker = artist.get_marker() if hasattr(artist, "get_marker") else None
    return (to_hex(color) if isinstance(color, (str, tuple)) else str(color), str(artist.get_linestyle()),
            str(marker))


def _labelled_somewhere(ax: Axes, which: str) -> bool:
    get = (lambda a: a.get_xlabel()) if which == "x" else (lambda a: a.get_ylabel())
    shared = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    return any(get(a).strip() for a in shared.get_siblings(ax))


def _overlaps(labels) -> list[tuple[str, str]]:
    boxes = sorted(((t.get_window_extent(), t.get_text()) for t in labels if t.get_visible() and t.get_text()),
                   key=lambda bt: (bt[0].x0, bt[0].y0))
    out = []
    for (a, ta), (b, tb) in zip(boxes, boxes[1:]):
        inter = Bbox.intersection(a, b)
        if inter is not None and inter.width > 0.5 and inter.height > 0.5:  # pixels: touching is no collision
            out.append((ta, tb))
    return out


def figure_problems(fig) -> list[str]:
    """The checks above as a list of readable problems (empty: the figure passes)."""
    fig.canvas.draw()
    problems = []
    axes = [ax for ax in fig.axes if ax.axison and _data_artists(ax) and ax.get_label() != "<colorbar>"]
    suptitle = getattr(fig, "_suptitle", None)
    if not (suptitle is not None and suptitle.get_text().strip()) and not any(ax.get_title().strip() for ax in
                                                                               fig.axes):
        problems.append("no title")
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend() is not None)]
    texts = {t.get_text() for leg in legends for t in leg.get_texts()}
    styles = {_style(h) for leg in legends for h in leg.legend_handles if hasattr(h, "get_linestyle")}
    for i, ax in enumerate(axes):
        where = f"axes {i} ({ax.get_title() or ax.get_ylabel() or 'untitled'})"
        if not _labelled_somewhere(ax, "x"):
            problems.append(f"{where}: no x label")
        if not _labelled_somewhere(ax, "y"):
            problems.append(f"{where}: no y label")
        # an errorbar is one line: its caps and bars are left out, its data line goes by the container's label
        parts = {id(a) for c in ax.containers for a in c.get_children()}
        label = {id(c.lines[0]): c.get_label() for c in ax.containers if getattr(c, "lines", None)}
        lines = [ln for ln in ax.lines if ln.get_visible() and len(ln.get_xdata()) and
                 (id(ln) not in parts or id(ln) in label)]
        if len(lines) > 1:
            unexplained = [ln for ln in lines if label.get(id(ln), ln.get_label()) not in texts
                           and _style(ln) not in styles]
            if unexplained:
                problems.append(f"{where}: {len(unexplained)} of its {len(lines)} lines in no legend (by label or "
                                f"style)")
        for axis, name in ((ax.get_xticklabels(), "x"), (ax.get_yticklabels(), "y")):
            for a, b in _overlaps(axis):
                problems.append(f"{where}: {name} tick labels {a!r} and {b!r} overlap")
    return problems
