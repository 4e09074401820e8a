"""The 'Compare' tab: two grippers (or the edited one's file and its edit) side by side, and a
presentation layout for demos.

A is always the edited gripper; B is its saved file or another library gripper. The toggle
shows either one alone in the 3D view and the 2D views (``AppState.compare``: the next match
uses only that gripper); the table beside it holds both rows of the Coverage tab (objects
reached over the loaded scenes, score, Multi) and the grasps on the scene shown. The
presentation layout folds the control panel and hides the design plane; 'Save view as PNG'
downloads what the browser's 3D view shows (viser's ``get_render``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import viser

from ..coverage import ALL_GROUPS, CoverageRow
from ..errors import StudioError
from ..footprints import Gripper, load_gripper
from .coverage_panel import file_label
from .host import PanelHost

if TYPE_CHECKING:  # pragma: no cover
    from .coverage_panel import CoveragePanel
    from .design_panel import DesignPanel

__all__ = ["ComparePanel", "FILE_CHOICE", "SHOW_CHOICES", "compare_markdown"]

#: The 'B' choice that compares the edited gripper with its saved file.
FILE_CHOICE = "its file"
#: What the 3D view shows.
SHOW_CHOICES = ("library (match scope)", "A: the edit", "B")


def _row(rows: list[CoverageRow], name: str) -> CoverageRow | None:
    """The gripper row (all groups) named ``name``."""
    return next((r for r in rows if r.gripper == name and r.group == ALL_GROUPS), None)


def _fmt(r: CoverageRow | None, attr: str, spec: str) -> str:
    """One figure of a row, '-' if the row or the value is missing."""
    v = getattr(r, attr) if r is not None else float("nan")
    return format(v, spec) if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def compare_markdown(a: str, b: str, rows_a: CoverageRow | None, rows_b: CoverageRow | None,
                     shown: str, n_grasps: int | None) -> str:
    """The A / B table: coverage figures of both, and what the 3D view shows."""
    lines = [f"| | **A:** {a} | **B:** {b} |", "|---|---:|---:|"]
    for label, attr, spec in (("Objects reached %", "objects", ".1f"),
                              ("Reached / objects", "reached", "d"), ("Mean score", "mean_score",
                                                                     ".3f"),
                              ("Multi", "multi", ".2f"), ("Grasps (all scenes)", "grasps", "d")):
        cell_a, cell_b = _fmt(rows_a, attr, spec), _fmt(rows_b, attr, spec)
        if attr == "reached":
            cell_a += f" / {rows_a.total}" if rows_a else ""
            cell_b += f" / {rows_b.total}" if rows_b else ""
        lines.append(f"| {label} | {cell_a} | {cell_b} |")
    tail = f"3D view: **{shown}**" + (f" · {n_grasps} grasps on this scene"
                                        if n_grasps is not None else "")
    return "\n".join(lines) + "\n\n" + tail


class ComparePanel:
    """Controls of the Compare tab (see the module docstring)."""

    def __init__(self, host: PanelHost, coverage: "CoveragePanel", design: "DesignPanel") -> None:
        self.host = host
        self.coverage = coverage
        self.design = design
        gui = host.server.gui
        cb = host.gui_callback
        self.other = gui.add_dropdown(
            "B", options=self._choices(), initial_value=FILE_CHOICE,
            hint="Compare the edited gripper (A) with its saved file or another gripper.")
        self.show = gui.add_dropdown(
            "Show in 3D", options=list(SHOW_CHOICES), initial_value=SHOW_CHOICES[0],
            hint="Toggle the 3D and 2D views between A alone, B alone and the normal matching.")
        self.table = gui.add_markdown("_waiting for the coverage table..._")
        with gui.add_folder("Presentation"):
            self.present = gui.add_checkbox(
                "Presentation layout", initial_value=False,
                hint="Fold the control panel (the rail on the right unfolds it) and hide the "
                     "design plane: a large 3D view for demos.")
            self.png = gui.add_button("Save view as PNG",
                                      hint="Download the 3D view as this browser shows it.")
        self.other.on_update(cb(lambda e: self.set_show(self.show.value)))
        self.show.on_update(cb(lambda e: self.set_show(self.show.value)))
        self.present.on_update(cb(lambda e: self.set_presentation(bool(self.present.value))))
        self.png.on_click(cb(lambda e: self.save_png(e.client), locked=False))
        coverage.listeners.append(self.refresh)

    def _choices(self) -> list[str]:
        """The B options: the file, then the other library grippers."""
        st = self.host.state
        return [FILE_CHOICE] + [g.name for i, g in enumerate(st.library) if i != st.edit_index]

    def _b(self) -> tuple[str, Gripper]:
        """(row name, gripper) of B."""
        st = self.host.state
        if self.other.value == FILE_CHOICE:
            g = st.edited
            if g.source is None or not Path(g.source).is_file():
                raise StudioError("the edited gripper has no file yet: save it or pick another "
                                  "gripper as B", field="B", actual=g.name)
            saved = load_gripper(g.source)
            return (file_label(g.name) if not saved.same_as(g) else g.name), saved
        g = next((x for x in st.library if x.name == self.other.value), None)
        if g is None:
            raise StudioError("no such gripper", field="B", actual=self.other.value)
        return g.name, g

    def set_show(self, choice: str) -> int:
        """Match A alone, B alone or as the match scope says; rematches."""
        if choice not in SHOW_CHOICES:
            raise StudioError("unknown choice", field="Show in 3D", expected=SHOW_CHOICES,
                              actual=choice)
        st = self.host.state
        with st.lock:
            if choice == SHOW_CHOICES[0]:
                st.compare = None
            else:
                st.compare = ("A", st.edited) if choice == SHOW_CHOICES[1] else ("B", self._b()[1])
            with self.host.syncing():
                self.show.value = choice
            self.refresh()
            return self.host.request_recompute()

    def refresh(self) -> None:
        """Rewrite the A / B table from the Coverage tab's rows."""
        st = self.host.state
        with self.host.syncing():
            choices = self._choices()
            if tuple(self.other.options) != tuple(choices):
                self.other.options = choices
                if self.other.value not in choices:
                    self.other.value = FILE_CHOICE
        try:
            b_name, _ = self._b()
        except StudioError as exc:
            self.table.content = f"_{exc}_"
            return
        rows = self.coverage.rows
        a = st.edited.name
        good = st.good
        self.table.content = compare_markdown(
            f"{a} (edit)", b_name, _row(rows, a), _row(rows, b_name), self.show.value,
            len(good.grasps) if good is not None else None)

    def set_presentation(self, on: bool) -> None:
        """Fold the panel and hide the design plane (on), or restore both (off)."""
        panel = self.host.server.gui.main_panel
        (panel.minimize if on else panel.expand)()
        self.design.set_visible(False if on else bool(self.design.show_plane.value))

    def save_png(self, client: viser.ClientHandle | None) -> bytes:
        """Render the asking browser's 3D view and send it as view.png; returns the bytes."""
        if client is None:
            clients = list(self.host.server.get_clients().values())
            if not clients:
                raise StudioError("no browser is connected to render the view", field="PNG")
            client = clients[0]
        cam = client.camera
        img = client.get_render(int(cam.image_height), int(cam.image_width),
                                transport_format="png", timeout=30.0)
        bgr = cv2.cvtColor(np.asarray(img), cv2.COLOR_RGBA2BGRA if img.shape[-1] == 4
                           else cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".png", bgr)
        if not ok:
            raise StudioError("could not encode the view as PNG", field="PNG")
        data = buf.tobytes()
        self.host.send_download(client, "view.png", data)
        return data
