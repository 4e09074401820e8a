"""The 'Probe' tab: click a point of the cloud (or type a pixel) to see why it is, or is not, a
grasp (:func:`studio.probe.probe`), with the winning footprint drawn at the point.

Clicks come from ``server.scene.on_click`` (point clouds have no click events): its ray is in the
viewer's world frame, which is the working-resolution camera frame, and
:func:`~studio.probe.pixel_from_ray` finds the surface pixel it hits. The probe is re-run on
every new result, so an edit shows at once how the pixel's breakdown changes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import StudioError
from ..pipeline import Detection
from ..probe import Probe, cluster_labels, pixel_from_ray, probe, probe_markdown
from .host import PanelHost
from .recompute import Outcome

if TYPE_CHECKING:  # pragma: no cover
    from .scene_view import SceneView

__all__ = ["ProbePanel", "PROBE_COLOR"]

PROBE_COLOR = (0, 200, 255)
"""Colour of the probed footprint in the 3D view."""
HELP = ("Tick 'Probe on click' and click a point of the cloud, or type a pixel: the best "
        "footprint and yaw there, every footprint's terms, and why it is not a grasp.")


class ProbePanel:
    """Controls and result of the probe; the probed footprint in the 3D view."""

    def __init__(self, host: PanelHost, view: "SceneView") -> None:
        self.host = host
        self.view = view
        gui = host.server.gui
        cb = host.gui_callback
        self.clicks = gui.add_checkbox(
            "Probe on click", initial_value=False,
            hint="Clicking the 3D view probes the surface point under the cursor.")
        self.u = gui.add_number("Probe u (px)", initial_value=0, min=0, step=1,
                                hint="Image column at the working resolution.")
        self.v = gui.add_number("Probe v (px)", initial_value=0, min=0, step=1,
                                hint="Image row at the working resolution.")
        self.button = gui.add_button("Probe pixel", hint="Probe the pixel typed above.")
        self.text = gui.add_markdown(HELP)
        self.pixel: tuple[int, int] | None = None
        self.last: Probe | None = None
        """The probe shown now (for tests and screenshots)."""
        self._labels: tuple[Detection, np.ndarray] | None = None
        self.clicks.on_update(cb(lambda e: self.enable_clicks(bool(self.clicks.value))))
        self.button.on_click(cb(lambda e: self.probe_pixel(int(self.u.value),
                                                           int(self.v.value))))

    def enable_clicks(self, on: bool) -> None:
        """Register (or remove) the scene click callback."""
        scene = self.host.server.scene
        scene.remove_click_callback(self._clicked)
        if on:
            scene.on_click()(self._clicked)

    def _clicked(self, event: Any) -> None:
        """A click in the 3D view: probe the surface point its ray hits."""
        self.host.gui_callback(lambda e: self.probe_ray(np.asarray(e.ray_origin),
                                                       np.asarray(e.ray_direction)))(event)

    def probe_ray(self, origin: np.ndarray, direction: np.ndarray) -> Probe:
        """Probe the first surface point along a ray of the 3D view (camera frame, metres)."""
        with self.host.state.lock:
            prep = self._detection().prepared
            px = pixel_from_ray(prep.geometry.points_m, prep.prep.measured,
                                prep.scene.intrinsics.fx, origin, direction)
            if px is None:
                raise StudioError("the click hit no point of the cloud", field="probe")
            return self.probe_pixel(*px)

    def probe_pixel(self, u: int, v: int) -> Probe:
        """Probe pixel (u, v) of the shown result and show the breakdown."""
        with self.host.state.lock:
            p = self._probe(self._detection(), u, v)
            self.pixel = (u, v)
            with self.host.syncing():
                self.u.value, self.v.value = u, v
            self._show(p)
            return p

    def refresh(self, out: Outcome) -> None:
        """Re-probe the probed pixel on a new result (called after each publish)."""
        if self.pixel is None:
            return
        h, w = out.prepared.quality.shape
        u, v = self.pixel
        if not (0 <= u < w and 0 <= v < h):
            self.clear()
            return
        self._show(self._probe(out.detection, u, v))

    def clear(self) -> None:
        """Forget the probed pixel and hide its footprint."""
        self.pixel, self.last = None, None
        self.text.content = HELP
        self.view.set_marked("/probe", [], {}, PROBE_COLOR)

    def _detection(self) -> Detection:
        """The detection on screen, else a StudioError."""
        good = self.host.state.good
        if good is None:
            raise StudioError("no result yet: wait for the first matching", field="probe")
        return good.detection

    def _probe(self, det: Detection, u: int, v: int) -> Probe:
        """The probe, with the detection's graspable areas computed once per detection."""
        if self._labels is None or self._labels[0] is not det:
            self._labels = (det, cluster_labels(det))
        return probe(det, u, v, self._labels[1])

    def _show(self, p: Probe) -> None:
        """Show a probe: the Markdown breakdown and the winning footprint at the point."""
        self.last = p
        self.text.content = probe_markdown(p)
        good = self.host.state.good
        grippers = good.grippers_by_name if good is not None else {}
        shown = [p.grasp] if p.grasp is not None and p.best is not None else []
        self.view.set_marked("/probe", shown, grippers, PROBE_COLOR)
