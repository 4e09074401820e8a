"""Write the docs' plots from the tables in the docs, with the product's own chart code
(:mod:`studio.charts`, matplotlib): the measured figures live once, in the Markdown tables.

* docs/img/table1.png: Table I of docs/evaluation.md (the ``| **Simple** | Quality | ...``
  tables), Success, Objects and Quality per category, one colour per method;
* docs/img/real-scenes.png: the first table of docs/real-scenes.md whose header starts with
  ``| Q |``, its rows above the first italic one: grasps per real scene, and those on an object;
* docs/img/payload.png: the payload model (docs/payload.md, :mod:`studio.payload`) on the
  library's grippers: cups, hull and the mass held for each centre of mass (top view), the
  forces of one tipping case (side view), and the mass held as the centre of mass moves off.

Usage: .venv/bin/python scripts/docs_plots.py  (about 2 s; run it after editing those tables).
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
sys.path.insert(0, str(REPO))

from studio.charts import grouped_bars, qualitative_colors, save_png  # noqa: E402

#: Table I column -> metric key of studio.evaluation.
TABLE1_COLUMNS = {"Quality": "quality", "Success": "success", "Objects": "objects"}


def _cells(line: str) -> list[str]:
    """The cells of one Markdown table row."""
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _tables(text: str) -> list[list[list[str]]]:
    """Every Markdown table of ``text`` as rows of cells (header first, the rule left out)."""
    out: list[list[list[str]]] = []
    rows: list[list[str]] = []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            if not re.fullmatch(r"\|[\s:|-]+\|", line.strip()):
                rows.append(_cells(line))
        elif rows:
            out.append(rows)
            rows = []
    return out


def _number(cell: str) -> float:
    """'97.9%' -> 97.9; '-' -> NaN."""
    cell = cell.strip().rstrip("%").strip()
    return math.nan if cell in ("", "-") else float(cell)


def table1(md: str) -> dict[str, dict[str, dict[str, float]]]:
    """{category: {method: {metric: value}}} from the ``| **Category** | Quality |`` tables."""
    table: dict[str, dict[str, dict[str, float]]] = {}
    for rows in _tables(md):
        head = rows[0]
        m = re.fullmatch(r"\*\*(\w+)\*\*", head[0])
        if not m or head[1] != "Quality":
            continue
        cols = {i: TABLE1_COLUMNS[h] for i, h in enumerate(head) if h in TABLE1_COLUMNS}
        table[m.group(1).lower()] = {r[0]: {k: _number(r[i]) for i, k in cols.items()}
                                     for r in rows[1:]}
    if not table:
        raise SystemExit("docs/evaluation.md: no '| **Simple** | Quality | ...' table found")
    return table


def _scene_names(header: str) -> list[str]:
    """'apc_shelf_frame00 / 05 / 10' -> the three names (a short part replaces the digits)."""
    names: list[str] = []
    for part in (p.strip() for p in header.split("/")):
        if names and part.isdigit():
            names.append(re.sub(r"\d+$", part, names[-1]))
        else:
            names.append(part)
    return names


def real_scenes(md: str) -> dict[str, dict[str, dict[str, float]]]:
    """{scene: {Q row: {"grasps": n, "on_object": k or NaN}}} from the real-scene table."""
    for rows in _tables(md):
        if rows[0][0] != "Q":
            continue
        scenes = [_scene_names(h) for h in rows[0][1:]]
        table: dict[str, dict[str, dict[str, float]]] = {
            s: {} for group in scenes for s in group}
        for r in rows[1:]:
            if r[0].startswith("*"):
                break
            for group, cell in zip(scenes, r[1:]):
                for s, v in zip(group, (c.strip() for c in cell.split("/"))):
                    m = re.fullmatch(r"(\d+)(?: \((\d+)\))?", v)
                    if m is None:
                        raise SystemExit(f"docs/real-scenes.md: cannot read {v!r} ({s}, {r[0]})")
                    n = float(m.group(1))
                    k = float(m.group(2)) if m.group(2) else (0.0 if n == 0 else math.nan)
                    table[s][r[0].replace("`", "")] = {"grasps": n, "on_object": k}
        return table
    raise SystemExit("docs/real-scenes.md: no table whose header starts with '| Q |'")


def _all_cups(gripper: object) -> object:
    """The gripper's footprint with every cup active (its group 'all', else its first)."""
    fps = gripper.footprints()
    return next((f for f in fps if f.group == "all"), fps[0])


def _cup_terms(fp: object) -> tuple[list[float], np.ndarray, np.ndarray]:
    """(largest pull per cup N, cup centres (n, 2) mm, hull of their outlines) of a footprint."""
    from studio.payload import convex_hull, cup_force_n, cup_outline

    forces = [cup_force_n(c, fp.gripper.vacuum_kpa) for c in fp.cups]
    centres = np.array([[c.x_mm, c.y_mm] for c in fp.cups])
    return forces, centres, convex_hull(np.concatenate([cup_outline(c) for c in fp.cups]))


def _held_kg(fp: object, coms_mm: list[tuple[float, float, float]],
             gravity: tuple[float, float, float]) -> list[float]:
    """Largest mass (kg, safety factor applied) a footprint's cups hold, all sealed, with the
    centre of mass at each of ``coms_mm``."""
    from studio.payload import G, max_load_n

    forces, centres, hull = _cup_terms(fp)
    return [max_load_n(forces, centres, hull, c, gravity, fp.gripper.friction)[0]
            / (G * fp.gripper.safety_factor) for c in coms_mm]


def payload_figure() -> object:
    """The payload model drawn on the library (docs/img/payload.png, docs/payload.md)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon, Rectangle

    from studio.footprints import load_library

    lib = load_library(REPO / "footprints")
    fp = _all_cups(next(g for g in lib if g.name == "linear-3cup"))
    forces, centres, hull = _cup_terms(fp)
    fig = Figure(figsize=(15.0, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    top, side, curve = fig.subplots(1, 3, width_ratios=(1.25, 1.15, 1.0))
    # (a) top view: the mass held for each centre of mass, gravity along the approach
    xs, ys = np.linspace(-150, 150, 241), np.linspace(-90, 90, 145)
    kg = np.reshape(_held_kg(fp, [(x, y, 40.0) for y in ys for x in xs], (0, 0, 1)),
                    (len(ys), len(xs)))
    im = top.imshow(kg, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]), cmap="viridis")
    fig.colorbar(im, ax=top, label="largest mass held (kg, safety factor 2)", shrink=0.85)
    cs = top.contour(xs, ys, kg, levels=(1.0, 2.0), colors="white", linewidths=0.8)
    top.clabel(cs, fmt="%g kg", fontsize=7)
    for c in fp.cups:
        top.add_patch(Circle((c.x_mm, c.y_mm), c.radius_mm, fill=False, color="white", lw=1.5))
    top.add_patch(Polygon(hull, closed=True, fill=False, ls="--", color="orange", lw=1.2))
    com = (100.0, 0.0, 40.0)
    top.plot([0], [0], "+", color="white", ms=10, mew=2)
    top.plot([com[0]], [com[1]], "*", color="red", ms=12)
    top.annotate("centre of mass", (com[0], com[1]), (55, 55), color="white", fontsize=8,
                 arrowprops={"arrowstyle": "->", "color": "white"})
    top.set(title="(a) linear-3cup from above: mass held by\nwhere the centre of mass lies "
                  "(cups, hull H dashed)",
            xlabel="tool x (mm)", ylabel="tool y (mm)")
    # (b) side view of the case marked in (a): pulls, weight and the lip's compression
    W = _held_kg(fp, [com], (0, 0, 1))[0] * 9.80665 * fp.gripper.safety_factor
    C = sum(forces) - W
    q = -W * com[0] / C  # the compression's centre: on the far lip, where it tips
    side.add_patch(Rectangle((-90, 0), 270, 80, color="0.85"))
    side.add_patch(Rectangle((-80, -60), 160, 55, color="0.6"))
    scale = 1.6  # mm of arrow per N
    for (x, _), f in zip(centres, forces):
        side.add_patch(Rectangle((x - 12, -5), 24, 5, color="0.3"))
        side.annotate("", (x, -f * scale), (x, 0), arrowprops={"arrowstyle": "-|>",
                                                                "color": "tab:blue", "lw": 2})
        side.text(x, -f * scale - 4, f"{f:.1f} N", ha="center", va="bottom", fontsize=8,
                  color="tab:blue")
    side.annotate("", (com[0], com[2] + W * scale), (com[0], com[2]),
                  arrowprops={"arrowstyle": "-|>", "color": "tab:red", "lw": 2})
    side.plot([com[0]], [com[2]], "*", color="red", ms=12)
    side.text(com[0] + 5, com[2] + W * scale, f"weight W* = {W:.1f} N\n= {W / 9.80665:.2f} kg:"
              f" holds\n{W / 9.80665 / fp.gripper.safety_factor:.2f} kg at safety 2",
              fontsize=8, color="tab:red", va="center")
    side.annotate("", (q, C * scale), (q, 0), arrowprops={"arrowstyle": "-|>",
                                                          "color": "tab:green", "lw": 2})
    side.text(q - 5, C * scale, f"lip presses\nC = {C:.1f} N\nat x = {q:.0f}", fontsize=8,
              color="tab:green", ha="right", va="center")
    side.set(xlim=(-150, 220), ylim=(150, -110), aspect="equal",
             title=f"(b) the star of (a) from the side: it tips\nabout the far lip; "
                   f"pulls {sum(forces):.1f} N = W* + C",
             xlabel="tool x (mm)", ylabel="tool z (mm, into the object)")
    # (c) every gripper of the library: the mass held as the centre of mass moves off
    off = np.linspace(0, 150, 151)
    colours = qualitative_colors(len(lib))
    tilt = (math.sin(math.radians(45)), 0.0, math.cos(math.radians(45)))
    for g, col in zip(lib, colours):
        f = _all_cups(g)
        coms = [(x, 0.0, 40.0) for x in off]
        curve.plot(off, _held_kg(f, coms, (0, 0, 1)), color=col, lw=2)
        curve.plot(off, _held_kg(f, coms, tilt), color=col, lw=1.5, ls="--")
    curve.set(title="(c) the library, every cup sealed: mass\nheld by CoM offset "
                    "(40 mm deep)",
              xlabel="centre of mass offset along tool x (mm)",
              ylabel="largest mass held (kg, safety factor 2)", ylim=(0, None))
    curve.grid(alpha=0.3)
    handles = [Line2D([], [], color=c, lw=2) for c in colours] + [
        Line2D([], [], color="0.3", lw=2), Line2D([], [], color="0.3", lw=1.5, ls="--")]
    names = [g.name for g in lib] + ["gravity along the approach",
                                     "gravity 45 deg off it, towards +x"]
    fig.legend(handles, names, loc="outside lower center", ncol=len(names), frameon=False)
    return fig


def figures() -> dict[str, object]:
    """File name under docs/img -> matplotlib figure."""
    t1 = table1((DOCS / "evaluation.md").read_text())
    rs = real_scenes((DOCS / "real-scenes.md").read_text())
    return {
        "table1.png": grouped_bars(
            t1, ("success", "objects", "quality"), panel_size_in=(4.6, 3.6),
            title="Table I: 30 synthetic bins (10 per category), each method with the "
                  "collision check on and off"),
        "real-scenes.png": grouped_bars(
            rs, ("grasps", "on_object"), capitalize=False, panel_size_in=(5.2, 3.6),
            axes={"grasps": ("Grasps returned (count)", None),
                  "on_object": ("Grasps on an object (count)", None)},
            title="Real scenes: grasps with the default settings"),
        "payload.png": payload_figure(),
    }


def main() -> int:
    """Write every plot."""
    for name, fig in figures().items():
        out = save_png(fig, DOCS / "img" / name)
        print(f"wrote {out.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
