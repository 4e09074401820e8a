"""GUI panels: the status line, the 'Scene' tab and the 2D views (colour, Q, O_Q, overlay)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol

import cv2
import numpy as np

from ..overlay import base_image, draw_grasps, heatmap
from ..poses import Grasp
from ..quality import available_sources
from .host import PanelHost
from .recompute import Outcome
from .scene_view import ALT_COLOR
from .state import COLOR_MODES

if TYPE_CHECKING:  # pragma: no cover
    import viser

    from ..pipeline import Prepared

__all__ = ["StatusPanel", "SceneActions", "ScenePanel", "ViewsPanel", "overlay_image"]

#: Width of the 2D views sent to the panel (pixels); the panel shows them at its own width.
VIEW_WIDTH_PX = 480


def status_markdown(scene: str, outcome: Outcome | None, update_ms: float | None, warm: bool,
                    error: str | None, updates: int) -> str:
    """The status line: scene, grasp count, last matching time, the quality source, a warning
    on mostly unmeasured depth, warm-up and error notes."""
    parts = [f"**Scene:** {scene}"]
    if outcome is None:
        parts.append("matching... (the first run compiles the matching kernels)")
    else:
        det = outcome.detection
        h, w = outcome.prepared.scene.shape
        if update_ms is None:
            latency = ""
        elif updates <= 1:
            latency = f" · first result after {update_ms / 1000:.1f} s"
        else:
            latency = f" · edit to update {update_ms:.0f} ms"
        parts.append(f"**{len(det.grasps)} grasps** · matching {det.timings_ms['matching']:.0f} ms"
                     f"{latency} · {w}x{h} px · update #{updates}")
        parts.extend(f"_{m}_" for m in outcome.prepared.messages
                     if m.startswith(("quality:", "depth:")))
    if not warm:
        parts.append("_warming up: compiling matching kernels in the background..._")
    if error:
        parts.append(f"**Not applied:** {error}")
    return "  \n".join(parts)


class StatusPanel:
    """A markdown status line above the tabs."""

    def __init__(self, host: PanelHost) -> None:
        self.text = host.server.gui.add_markdown("**Suction Studio** · starting...")

    def show(self, content: str) -> None:
        """Replace the status text."""
        self.text.content = content


class SceneActions(Protocol):
    """The app actions of the 'Scene' tab."""

    def select_scene(self, index: int) -> int:
        """Switch to scene ``index``."""
        ...

    def set_params(self, **overrides: object) -> int:
        """Change detection parameters."""
        ...

    def set_color_mode(self, mode: str) -> None:
        """Recolour the cloud."""
        ...

    def set_normals(self, visible: bool) -> None:
        """Show or hide the normals."""
        ...

    def upload_zip(self, filename: str, content: bytes,
                   client: "viser.ClientHandle | None" = None) -> object:
        """Add the scenes of an uploaded zip."""
        ...

    def grasp_json(self) -> tuple[str, bytes]:
        """(file name, bytes) of the current grasp list."""
        ...


class ScenePanel:
    """The 'Scene' tab: scene choice, upload, Q source, colouring, normals, grasp count, JSON."""

    def __init__(self, host: PanelHost, actions: SceneActions, max_upload_bytes: int) -> None:
        self.host = host
        gui = host.server.gui
        st = host.state
        self.scene = gui.add_dropdown(
            "Scene", options=[s.label for s in st.scenes], initial_value=st.scene.label,
            hint="The scene shown and matched: folders given to 'studio serve' and uploads.")
        self.quality = gui.add_dropdown(
            "Q source", options=list(available_sources()), initial_value=st.params.quality,
            hint="Grasp quality map: network if a checkpoint exists (auto), the trained network, "
                 "or the analytic 1 - S_Std.")
        self.color = gui.add_dropdown(
            "Colour by", options=list(COLOR_MODES), initial_value=st.color_mode,
            hint="Point colours: camera RGB, grasp quality Q, best matching score O_Q, or the "
                 "gripper that wins at each pixel.")
        self.normals = gui.add_checkbox(
            "Show normals", initial_value=st.show_normals,
            hint="Surface normals as short segments on a sparse grid.")
        self.top_k = gui.add_slider(
            "Grasps shown", min=1, max=50, step=1, initial_value=st.params.poses.top_k,
            hint="Number of grasps returned (best first), as 'studio detect --top'.")
        self.upload = gui.add_upload_button(
            "Upload scene (.zip)", icon=None, mime_type="application/zip",
            hint="A zip of a scene folder (scene.json, depth.png, ...); at most "
                 f"{max_upload_bytes // (1024 * 1024)} MB.")
        self.download = gui.add_button(
            "Download grasps (JSON)", hint="The grasp list of the current result, as written by "
                                           "'studio detect' (camera frame, metres).")
        cb = host.gui_callback
        self.scene.on_update(cb(lambda e: actions.select_scene(
            [s.label for s in st.scenes].index(self.scene.value))))
        self.quality.on_update(cb(lambda e: actions.set_params(quality=self.quality.value)))
        self.color.on_update(cb(lambda e: actions.set_color_mode(self.color.value)))
        self.normals.on_update(cb(lambda e: actions.set_normals(self.normals.value)))
        self.top_k.on_update(cb(lambda e: actions.set_params(top_k=int(self.top_k.value))))
        self.upload.on_upload(cb(lambda e: actions.upload_zip(
            self.upload.value.name, self.upload.value.content, e.client), locked=False))
        self.download.on_click(cb(lambda e: host.send_download(e.client, *actions.grasp_json())))

    def sync(self) -> None:
        """Show the state's scene list and choice (call under the app's sync guard)."""
        st = self.host.state
        self.scene.options = [s.label for s in st.scenes]
        self.scene.value = st.scene.label


def _fit_width(img: np.ndarray, width: int = VIEW_WIDTH_PX) -> np.ndarray:
    """Resize an RGB image to ``width`` pixels wide (area filter when shrinking)."""
    h, w = img.shape[:2]
    if w == width:
        return img
    interp = cv2.INTER_AREA if w > width else cv2.INTER_LINEAR
    return cv2.resize(img, (width, max(1, round(h * width / w))), interpolation=interp)


def overlay_image(prepared: "Prepared", outcome: Outcome,
                  alternatives: list[Grasp] | None = None) -> np.ndarray:
    """Footprints of the grasps on the colour image; debug alternatives as magenta outlines."""
    det = outcome.detection
    scale = det.match.params.px_per_mm
    img = draw_grasps(base_image(prepared.scene.color, prepared.prep.depth_m), det.grasps, scale)
    for g in alternatives or []:
        if g.footprint is None:
            continue
        for cup, (u, v) in zip(g.footprint.cups, g.cup_pixels):
            r = cup.radius_mm if cup.shape == "circle" else 0.5 * math.hypot(cup.width_mm,
                                                                               cup.height_mm)
            cv2.circle(img, (int(u), int(v)), max(2, int(round(r * g.scale(scale)))), ALT_COLOR, 2,
                       cv2.LINE_AA)
        if len(g.cup_pixels) > 1:
            cv2.polylines(img, [np.array(g.cup_pixels, np.int32)], False, ALT_COLOR, 1, cv2.LINE_AA)
    return img


class ViewsPanel:
    """The 2D views: colour image, Q heatmap, O_Q heatmap and the footprint overlay."""

    def __init__(self, host: PanelHost) -> None:
        gui = host.server.gui
        blank = np.zeros((36, 48, 3), np.uint8)
        self.color = gui.add_image(blank, label="Colour image", format="jpeg")
        self.quality = gui.add_image(blank, label="Q heatmap", format="jpeg")
        self.o_q = gui.add_image(blank, label="O_Q (best score per pixel)", format="jpeg")
        self.overlay = gui.add_image(blank, label="Footprint overlay", format="jpeg")

    def show_scene(self, prepared: "Prepared") -> None:
        """Images that depend on the scene and Q only."""
        self.color.image = _fit_width(base_image(prepared.scene.color, prepared.prep.depth_m))
        self.quality.image = _fit_width(heatmap(prepared.quality))

    def show_result(self, outcome: Outcome, alternatives: list[Grasp] | None) -> None:
        """Images that change with every matching."""
        self.o_q.image = _fit_width(heatmap(outcome.detection.match.o_q))
        self.overlay.image = _fit_width(overlay_image(outcome.prepared, outcome, alternatives))
