"""Chart files drawn with matplotlib (Agg, no display, no pyplot state): grouped bars of
metrics per category and method, and horizontal bars of one share per row.

Every method (or row group) gets its own colour from a qualitative colormap (``tab10`` up to
ten, ``tab20`` up to twenty) and its own legend entry; every axis carries values and a unit.
matplotlib is imported inside the functions, so ``import studio`` stays light. The dashboard
draws its figures with Plotly instead (:func:`studio.coverage.coverage_plotly`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

from .errors import StudioError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["METRIC_AXES", "qualitative_colors", "grouped_bars", "horizontal_bars", "save_png"]

#: Axis title (with its unit) and the axis' upper limit of the metrics a chart can show.
METRIC_AXES: dict[str, tuple[str, float | None]] = {
    "success": ("Success (% of grasps feasible)", 100.0),
    "objects": ("Objects (% with a feasible grasp)", 100.0),
    "quality": ("Quality (mean GT quality, 0-1)", 1.0),
    "none": ("None (% of scenes without a feasible grasp)", 100.0),
    "on_objects": ("On obj (% of grasps on an object)", 100.0),
    "collide": ("Collide (% of grasps hitting a mesh)", 100.0),
    "multi": ("Multi (feasible grasps per object)", None),
    "grasps_per_scene": ("Grasps per scene", None),
}


def qualitative_colors(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` distinct RGBA colours: tab10 for up to 10, tab20 for up to 20 (an error beyond)."""
    from matplotlib import colormaps

    if n > 20:
        raise StudioError("too many methods for one chart", field="methods", expected="at most 20",
                          actual=n)
    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i) for i in range(n)]


def _new_figure(width_in: float, height_in: float) -> "Figure":
    """A figure on the Agg canvas (no pyplot, so no global state and no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def grouped_bars(table: Mapping[str, Mapping[str, Mapping[str, float]]],
                 metrics: Sequence[str], *, axes: Mapping[str, tuple[str, float | None]] | None
                 = None, title: str = "", panel_size_in: tuple[float, float] = (5.0, 4.0),
                 capitalize: bool = True) -> "Figure":
    """One panel per metric: a group of bars per category (table keys), a bar per method.

    ``table[category][method][metric]`` is the value (NaN or missing: no bar). ``axes`` maps a
    metric to (axis title with unit, upper limit or None); :data:`METRIC_AXES` is the default.
    The figure's legend lists every method once, in the order they first appear. Category
    names are capitalised unless ``capitalize`` is False; long ones are set at a slant.
    """
    axes_of = {**METRIC_AXES, **(axes or {})}
    cats = list(table)
    methods = list(dict.fromkeys(m for c in cats for m in table[c]))
    if not cats or not methods:
        raise StudioError("nothing to chart: no category or method", field="table")
    colors = qualitative_colors(len(methods))
    w_in, h_in = panel_size_in
    ncol = min(len(methods), 4)
    legend_rows = math.ceil(len(methods) / ncol)
    fig = _new_figure(w_in * len(metrics), h_in + 0.25 * legend_rows)
    bar_w = 0.8 / len(methods)
    handles = []
    for k, metric in enumerate(metrics):
        ax = fig.add_subplot(1, len(metrics), k + 1)
        values: list[float] = []
        label, top = axes_of.get(metric, (metric.replace("_", " ").capitalize(), None))
        for mi, m in enumerate(methods):
            vals = [float(table[c].get(m, {}).get(metric, math.nan)) for c in cats]
            xs = [ci - 0.4 + (mi + 0.5) * bar_w for ci in range(len(cats))]
            bars = ax.bar(xs, vals, width=bar_w, color=colors[mi], label=m)
            if len(cats) * len(methods) <= 24:  # few bars: each value written on its bar
                ax.bar_label(bars, labels=[f"{v:g}" if math.isfinite(v) else "" for v in vals],
                             padding=2, fontsize=7)
            if k == 0:
                handles.append(bars)
            values.extend(v for v in vals if math.isfinite(v))
        names = [c.capitalize() if capitalize else c for c in cats]
        slant = max(map(len, names)) * len(names) > 40
        ax.set_xticks(range(len(cats)), names, rotation=30 if slant else 0,
                      ha="right" if slant else "center")
        ax.set_ylabel(label)
        if top is not None:
            ax.set_ylim(0, top)
        if values and all(v == int(v) for v in values):  # counts: whole-number ticks
            from matplotlib.ticker import MaxNLocator

            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    if title:
        fig.suptitle(title)
    fig.legend(handles, methods, loc="outside lower center", ncol=ncol, frameon=False)
    return fig


def horizontal_bars(labels: Sequence[str], values: Sequence[float], groups: Sequence[str], *,
                    xlabel: str, xmax: float | None = None, shade: Sequence[bool] = (),
                    width_in: float = 6.0, inner: Sequence[float | None] = (),
                    inner_label: str = "") -> "Figure":
    """One horizontal bar per label (top to bottom), coloured by its group (one legend entry
    each), its value written at its end; ``shade[i]`` draws bar i lighter (a sub-row);
    ``inner[i]`` (not None) a narrow dark bar inside bar i, a part of it (legend: inner_label)."""
    if not labels:
        raise StudioError("nothing to chart: no rows", field="rows")
    names = list(dict.fromkeys(groups))
    colors = dict(zip(names, qualitative_colors(len(names))))
    fig = _new_figure(width_in, 0.9 + 0.28 * len(labels))
    ax = fig.add_subplot(1, 1, 1)
    ys = list(range(len(labels)))
    light = [bool(shade[i]) if i < len(shade) else False for i in ys]
    bars = ax.barh(ys, values, color=[colors[g] for g in groups], height=0.7)
    for b, lo in zip(bars, light):
        if lo:
            b.set_alpha(0.45)
    ax.bar_label(bars, labels=[f"{v:.0f}" if math.isfinite(v) else "-" for v in values],
                 padding=3, fontsize=8)
    ax.set_yticks(ys, labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    if xmax is not None:
        ax.set_xlim(0, xmax * 1.08)
    ax.grid(axis="x", alpha=0.3)
    ax.set_axisbelow(True)
    from matplotlib.patches import Patch

    handles, entries = [Patch(color=colors[n]) for n in names], list(names)
    parts = [(y, float(v)) for y, v in zip(ys, inner) if v is not None]
    if parts:
        ax.barh([y for y, _ in parts], [v for _, v in parts], height=0.28, color="0.15",
                alpha=0.75)
        handles.append(Patch(color="0.15", alpha=0.75))
        entries.append(inner_label)
    fig.legend(handles, entries, loc="outside lower center", ncol=min(len(entries), 3),
               frameon=False, fontsize=8)
    return fig


def save_png(fig: "Figure", path: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG (parent folders made); the path. An unwritable path is an error."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=dpi, format="png")
    except OSError as exc:
        raise StudioError(f"cannot write chart: {exc.strerror or exc}", file=p) from exc
    return p
