"""Write the docs' plots from the tables in the docs, with the product's own chart code
(:mod:`studio.charts`, matplotlib): the measured figures live once, in the Markdown tables.

* docs/img/table1.png: Table I of docs/evaluation.md (the ``| **Simple** | Quality | ...``
  tables), Success, Objects and Quality per category, one colour per method;
* docs/img/real-scenes.png: the first table of docs/real-scenes.md whose header starts with
  ``| Q |``, its rows above the first italic one: grasps per real scene, and those on an object.

Usage: .venv/bin/python scripts/docs_plots.py  (about 2 s; run it after editing those tables).
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
sys.path.insert(0, str(REPO))

from studio.charts import grouped_bars, save_png  # noqa: E402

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
    }


def main() -> int:
    """Write every plot."""
    for name, fig in figures().items():
        out = save_png(fig, DOCS / "img" / name)
        print(f"wrote {out.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
