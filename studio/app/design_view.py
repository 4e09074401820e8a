"""The design plane in the 3D view: the edited gripper's cups as draggable handles.

Frame: the plane's frame ``/design`` has the axes of the viewer's world (= camera) frame, so the
tool frame's x and y (mm) map to its x and y (metres) and the footprint looks as in the 2D
preview (tool x to the right, y down). It stands beside the cloud, never in front of it: left of
the cloud's bounds as the camera sees them (the control panel is docked on the right), at the
cloud's median depth and facing the camera (:func:`beside`). Each cup is a transform control limited to the plane (x and y arrows and the
xy slider, no rotation) carrying a disc of the cup's size; a translucent plane behind them
takes clicks (add a cup), the discs too (select or remove one). The selected round cup also
gets a radius handle on its rim (one arrow, along x): dragging it sets the radius. No app
logic here: drags and clicks go to the callbacks given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import trimesh
import viser

from ..footprints import Cup, Gripper
from ..pipeline import Prepared

__all__ = ["DesignView", "CloudBounds", "cloud_bounds", "beside", "plane_point"]

ACTIVE_COLOR = (240, 150, 20)
INACTIVE_COLOR = (150, 150, 160)
PLANE_COLOR = (230, 235, 245)
DISC_MM = 3.0
"""Disc thickness (mm)."""
MARGIN_MM = 15.0
"""Plane margin around the footprint (mm)."""
GAP = 0.03
"""Gap between the cloud and the plane, in the image plane (x / z; about 1.7 degrees)."""
VIEW_HALF_TAN = math.tan(math.radians(37.5))
"""tan of half the viewer's vertical field of view (viser's 75 degrees)."""
DEFAULT_SIZE_M = (0.15, 0.15)
"""Plane size (m) assumed before a gripper is drawn."""


@dataclass(frozen=True)
class CloudBounds:
    """The measured cloud as the camera sees it: image-plane bounds (x / z, y / z) and depth."""

    lo: tuple[float, float]
    hi: tuple[float, float]
    depth_m: float
    """Median depth of the cloud (m)."""


def cloud_bounds(prepared: Prepared) -> CloudBounds | None:
    """The image-plane bounds and median depth of a prepared scene's measured cloud (None if
    it has no point in front of the camera)."""
    pts = prepared.geometry.points_m[prepared.prep.measured]
    pts = pts[pts[:, 2] > 0]
    if not len(pts):
        return None
    uv = pts[:, :2] / pts[:, 2:3]
    lo, hi = uv.min(0), uv.max(0)
    return CloudBounds((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])),
                       float(np.median(pts[:, 2])))


def beside(bounds: CloudBounds, size_m: tuple[float, float]) -> np.ndarray:
    """Centre (camera frame, m) of a fronto-parallel plane of ``size_m`` left of the cloud in the
    camera's view, :data:`GAP` from its bounds, vertically centred on it, at its median depth;
    deeper (at most 4x) where it would not fit left of the cloud in a square view."""
    w, _ = size_m
    right = bounds.lo[0] - GAP
    room = right + VIEW_HALF_TAN - GAP
    z = bounds.depth_m
    if room > 0 and w / z > room:
        z = min(w / room, 4.0 * z)
    return np.array([right * z - 0.5 * w, 0.5 * (bounds.lo[1] + bounds.hi[1]) * z, z])


def plane_point(anchor: np.ndarray, origin: np.ndarray, direction: np.ndarray
                ) -> tuple[float, float] | None:
    """Where a ray (world frame, m) meets the design plane z = anchor z: (x_mm, y_mm) in the
    plane's frame, None if it runs parallel or away."""
    d = np.asarray(direction, np.float64)
    o = np.asarray(origin, np.float64)
    if abs(d[2]) < 1e-9:
        return None
    t = (anchor[2] - o[2]) / d[2]
    if t <= 0:
        return None
    p = o + t * d - anchor
    return 1000.0 * float(p[0]), 1000.0 * float(p[1])


def _cup_mesh(cup: Cup) -> tuple[np.ndarray, np.ndarray]:
    """A thin disc (round cup) or slab (pad) of the cup's contact size, metres, at z = 0."""
    h = DISC_MM / 1000
    if cup.shape == "rect":
        m = trimesh.creation.box(extents=(cup.width_mm / 1000, cup.height_mm / 1000, h))
    else:
        r = cup.radius_mm if cup.shape == "circle" else math.sqrt(cup.area_mm2 / math.pi)
        m = trimesh.creation.cylinder(radius=r / 1000, height=h, sections=32)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


class DesignView:
    """Scene nodes of the design plane (see the module docstring)."""

    def __init__(self, server: viser.ViserServer, *,
                 on_drag: Callable[[str, str, tuple[float, float]], None],
                 on_cup_click: Callable[[str], None],
                 on_plane_click: Callable[[tuple[float, float]], None],
                 on_radius: Callable[[str, str, float], None] | None = None) -> None:
        self.server = server
        self.on_radius = on_radius
        """Called with (phase, cup id, radius_mm) while the radius handle is dragged."""
        self.radius_control: viser.TransformControlsHandle | None = None
        self.radius_cup: str | None = None
        self.radius_dragging = False
        self.on_drag = on_drag
        """Called with (phase, cup id, (x_mm, y_mm)) while a cup handle is dragged."""
        self.on_cup_click = on_cup_click
        self.on_plane_click = on_plane_click
        self.anchor = np.array([0.0, 0.0, 0.5])
        self.visible = True
        self.controls: dict[str, viser.TransformControlsHandle] = {}
        self._discs: dict[str, viser.MeshHandle] = {}
        self._shown: dict[str, tuple] = {}
        self.dragging: set[str] = set()
        self._frame = server.scene.add_frame("/design", show_axes=False,
                                             position=tuple(self.anchor))
        self._plane_size: tuple[float, float] | None = None
        self._bounds: CloudBounds | None = None
        self._resized = False
        """The plane grew or shrank during a drag: it is re-placed after the release."""

    @property
    def plane_size(self) -> tuple[float, float]:
        """(width, height) of the plane (m)."""
        return self._plane_size or DEFAULT_SIZE_M

    def place(self, prepared: Prepared) -> None:
        """Stand the plane beside a newly shown scene's cloud (:func:`beside`)."""
        self._bounds = cloud_bounds(prepared)
        self._place()

    def _place(self) -> None:
        """Move the plane beside the cloud for its current size (no cloud: where it is)."""
        self._resized = False
        if self._bounds is not None:
            self.anchor = beside(self._bounds, self.plane_size)
            self._frame.position = tuple(float(v) for v in self.anchor)

    def set_visible(self, visible: bool) -> None:
        """Show or hide the plane and its handles."""
        self.visible = bool(visible)
        self._frame.visible = self.visible

    def show(self, g: Gripper, active: set[str], editable: bool, grid_mm: float,
             selected: str | None = None) -> None:
        """Draw gripper ``g``: handles for its cups (active ones highlighted), and the radius
        handle of the ``selected`` cup if it is round."""
        ids = [c.id for c in g.cups] if editable else []
        self._show_radius(next((c for c in g.cups if c.id == selected and c.shape == "circle"),
                               None) if editable else None)
        for cid in [c for c in self.controls if c not in ids]:
            self.controls.pop(cid).remove()
            self._discs.pop(cid, None)
            self._shown.pop(cid, None)
        for cup in g.cups if editable else ():
            self._show_cup(cup, cup.id in active)
        self._show_plane(g, grid_mm)
        if self._resized and not (self.dragging or self.radius_dragging):
            self._place()  # never while a handle is held: the handle would run from the mouse

    def _show_cup(self, cup: Cup, active: bool) -> None:
        """Create or update one cup's handle and disc (a dragged handle is left alone)."""
        name = f"/design/cups/{cup.id}"
        pos = (cup.x_mm / 1000, cup.y_mm / 1000, 0.0)
        ctl = self.controls.get(cup.id)
        if ctl is None:
            ctl = self.server.scene.add_transform_controls(
                name, scale=0.035, active_axes=(True, True, False), disable_rotations=True,
                depth_test=False, position=pos)
            ctl.on_update(lambda e, cid=cup.id: self._dragged(cid, e))
            self.controls[cup.id] = ctl
        elif cup.id not in self.dragging and tuple(ctl.position) != pos:
            ctl.position = pos
        shape = (cup.shape, cup.radius_mm, cup.width_mm, cup.height_mm, active)
        if self._shown.get(cup.id) != shape:
            v, f = _cup_mesh(cup)
            disc = self.server.scene.add_mesh_simple(
                f"{name}/disc", v, f, color=ACTIVE_COLOR if active else INACTIVE_COLOR,
                opacity=0.9, cast_shadow=False, receive_shadow=False)
            disc.on_click(lambda e, cid=cup.id: self.on_cup_click(cid))
            self._discs[cup.id] = disc
            self.server.scene.add_label(f"{name}/label", cup.id, position=(0.0, 0.0, -0.004))
            self._shown[cup.id] = shape

    def _show_radius(self, cup: Cup | None) -> None:
        """The radius handle on the rim of ``cup`` (+x side); None removes it."""
        if cup is None:
            if self.radius_control is not None:
                self.radius_control.remove()
                self.radius_control, self.radius_cup = None, None
            return
        pos = ((cup.x_mm + cup.radius_mm) / 1000, cup.y_mm / 1000, 0.0)
        if self.radius_control is None:
            self.radius_control = self.server.scene.add_transform_controls(
                "/design/radius", scale=0.02, active_axes=(True, False, False),
                disable_rotations=True, disable_sliders=True, depth_test=False, position=pos)
            self.radius_control.on_update(self._radius_dragged)
        elif not self.radius_dragging and tuple(self.radius_control.position) != pos:
            self.radius_control.position = pos
        self.radius_cup = cup.id
        self._radius_centre = (cup.x_mm, cup.y_mm)

    def _radius_dragged(self, event: viser.TransformControlsEvent) -> None:
        """The radius handle moved: report the new radius (mm, distance to the cup centre)."""
        phase = getattr(event, "phase", "update")
        self.radius_dragging = phase != "end"
        if self.radius_cup is None or self.on_radius is None:
            return
        x, y = (1000.0 * float(v) for v in event.target.position[:2])
        cx, cy = self._radius_centre
        self.on_radius(phase, self.radius_cup, math.hypot(x - cx, y - cy))

    def radius_to(self, radius_mm: float, phase: str = "update") -> None:
        """Move the radius handle from Python as a browser drag does (benchmarks and tests)."""
        ctl = self.radius_control
        if ctl is None:
            raise ValueError("no radius handle: select a round cup first")
        cx, cy = self._radius_centre
        ctl.position = ((cx + radius_mm) / 1000, cy / 1000, 0.0)
        self._radius_dragged(_Event(ctl, phase))

    def _show_plane(self, g: Gripper, grid_mm: float) -> None:
        """The translucent plane (takes add-cup clicks) and the snapping grid."""
        reach = max(c.reach_mm for c in g.cups) + MARGIN_MM
        size = (2 * reach / 1000, 2 * reach / 1000)
        if size == self._plane_size:
            return
        self._plane_size = size
        self._resized = True  # a larger plane must still stay beside the cloud
        w, h = size
        verts = np.array([[-w / 2, -h / 2, 0.002], [w / 2, -h / 2, 0.002], [w / 2, h / 2, 0.002],
                          [-w / 2, h / 2, 0.002]], np.float32)
        faces = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
        plane = self.server.scene.add_mesh_simple(
            "/design/plane", verts, faces, color=PLANE_COLOR, opacity=0.18, side="double",
            cast_shadow=False, receive_shadow=False)
        plane.on_click(self._plane_clicked)
        cell = max(grid_mm, 1.0) / 1000
        self.server.scene.add_grid("/design/grid", width=w, height=h, plane="xy",
                                   cell_size=5 * cell, section_size=25 * cell,
                                   cell_color=(200, 200, 210), section_color=(150, 150, 170),
                                   shadow_opacity=0.0)

    def _plane_clicked(self, event: viser.SceneNodePointerEvent) -> None:
        """A click on the plane: where, in the plane's frame (mm)."""
        p = plane_point(self.anchor, np.asarray(event.ray_origin),
                        np.asarray(event.ray_direction))
        if p is not None:
            self.on_plane_click(p)

    def _dragged(self, cup_id: str, event: viser.TransformControlsEvent) -> None:
        """A handle moved: report the cup centre (mm) with the drag phase."""
        phase = getattr(event, "phase", "update")
        if phase == "start":
            self.dragging.add(cup_id)
        elif phase == "end":
            self.dragging.discard(cup_id)
        x, y = (1000.0 * float(v) for v in event.target.position[:2])
        self.on_drag(phase, cup_id, (x, y))

    def drag_to(self, cup_id: str, xy_mm: tuple[float, float], phase: str = "update") -> None:
        """Move a handle from Python as a browser drag does (benchmarks and tests)."""
        ctl = self.controls[cup_id]
        ctl.position = (xy_mm[0] / 1000, xy_mm[1] / 1000, 0.0)
        self._dragged(cup_id, _Event(ctl, phase))


class _Event:
    """The fields of a TransformControlsEvent that :meth:`DesignView._dragged` reads."""

    def __init__(self, target: viser.TransformControlsHandle, phase: str) -> None:
        self.target, self.phase, self.client = target, phase, None
