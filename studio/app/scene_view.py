"""The 3D view: point cloud, normals, grippers at their grasp poses, labels, selection.

Frame choice: the viewer's world frame IS the OpenCV camera frame of the (working-resolution)
scene: x right, y down, z forward, metres. Grasp positions and quaternions (camera frame) go in
unchanged. The scene's up direction is set to -y (the camera's up), and the initial viewpoint
is the camera's own: at the origin, looking along +z towards the cloud's median depth (the
orbit's centre), so the scene first appears as in the camera image, with an orbit that keeps
the camera's up.

Performance: the cloud has a fixed point count per scene and only ``.colors``
changes with the colouring; cups, pads and bodies are three batched meshes (unit shapes,
per-instance pose, scale and colour) re-sent under the same names; labels reuse their names.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
import trimesh
import viser

from ..footprints import Gripper
from ..overlay import heatmap, base_image, score_color
from ..collision import CUP_HEIGHT_MM, INACTIVE_CUP_HEIGHT_MM
from ..params import VIEW_MAX_POINTS
from ..pipeline import Prepared
from ..poses import Grasp
from .recompute import Outcome

__all__ = ["SceneView", "point_colors", "gripper_palette", "CUP_HEIGHT_MM"]

# cup lengths are the collision check's, so what is drawn is what is checked

NORMAL_LENGTH_M = 0.012
MAX_NORMALS = 2500
ALT_COLOR = (255, 40, 200)
"""Colour of the grasps that would win without the F_Std penalty (debug mode)."""
INACTIVE_COLOR = (110, 110, 115)
GHOST_COLOR = (255, 20, 20)
"""Colour of the candidates the collision check rejected (collision debug view)."""
GHOST_OPACITY = 0.55


def _unit_cylinder() -> tuple[np.ndarray, np.ndarray]:
    """Cylinder of radius 1 along z from z = -1 to 0 (vertices, faces)."""
    m = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=24)
    m.apply_translation((0, 0, -0.5))
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


def _unit_box() -> tuple[np.ndarray, np.ndarray]:
    """Box of side 1 in x and y, from z = -1 to 0 (vertices, faces)."""
    m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    m.apply_translation((0, 0, -0.5))
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


def gripper_palette(n: int) -> np.ndarray:
    """n distinct RGB colours (uint8) for the 'best gripper' colouring."""
    base = np.array([(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
                     (148, 103, 189), (140, 86, 75), (227, 119, 194), (188, 189, 34),
                     (23, 190, 207), (127, 127, 127)], np.uint8)
    return base[np.arange(n) % len(base)]


def point_colors(mode: str, prepared: Prepared, outcome: Outcome | None) -> np.ndarray:
    """Per-pixel colours (H, W, 3) uint8 for a colouring mode of COLOR_MODES."""
    if mode == "Q":
        return heatmap(prepared.quality)
    if outcome is not None and mode == "O_Q":
        return heatmap(outcome.detection.match.o_q)
    if outcome is not None and mode == "best gripper":
        m = outcome.detection.match
        names = [g.name for g in outcome.request.grippers]
        fp_gripper = np.array([names.index(f.gripper.name) for f in m.footprints], np.int64)
        pal = gripper_palette(len(names)).astype(np.float32)
        col = pal[fp_gripper[m.o_type.astype(np.int64)]]
        shade = (0.25 + 0.75 * np.clip(m.o_q, 0, 1))[..., None]
        out = col * shade
        out[m.o_q < 0.05] = (60, 60, 64)
        return out.astype(np.uint8)
    return base_image(prepared.scene.color, prepared.prep.depth_m)


def _wxyz(g: Grasp) -> np.ndarray:
    """The grasp's quaternion as (w, x, y, z) for viser."""
    x, y, z, w = g.quaternion
    return np.array([w, x, y, z], np.float32)


class _Instances:
    """Per-instance arrays of one batched mesh."""

    def __init__(self) -> None:
        self.pos: list[np.ndarray] = []
        self.wxyz: list[np.ndarray] = []
        self.scale: list[tuple[float, float, float]] = []
        self.color: list[tuple[int, int, int]] = []
        self.opacity: list[float] = []
        self.owner: list[int] = []

    def add(self, pos, wxyz, scale, color, opacity: float, owner: int) -> None:
        self.pos.append(pos)
        self.wxyz.append(wxyz)
        self.scale.append(scale)
        self.color.append(color)
        self.opacity.append(opacity)
        self.owner.append(owner)

    def __len__(self) -> int:
        return len(self.pos)


def _gripper_instances(grasps: Sequence[Grasp], grippers: dict[str, Gripper],
                       color_of: Callable[[Grasp], tuple[int, int, int]], *, opacity: float,
                       bodies: bool, active_only: bool) -> tuple[_Instances, _Instances]:
    """Instances of cylinders (round cups) and boxes (pads, bodies) for grippers at grasps."""
    cyl, box = _Instances(), _Instances()
    h_act, h_in = CUP_HEIGHT_MM / 1000, INACTIVE_CUP_HEIGHT_MM / 1000
    for rank, g in enumerate(grasps):
        grip = grippers.get(g.gripper)
        if grip is None:
            continue
        R, p, q = g.rotation, np.asarray(g.position, np.float64), _wxyz(g)
        col = color_of(g)
        active = set(g.cups)
        for cup in grip.cups:
            on = cup.id in active
            if active_only and not on:
                continue
            lift = 0.0 if on else h_act - h_in
            h = h_act if on else h_in
            offset = np.array([cup.x_mm / 1000, cup.y_mm / 1000, -lift])
            centre = (p + R @ offset).astype(np.float32)
            ccol = col if on else INACTIVE_COLOR
            if cup.shape == "rect":
                box.add(centre, q, (cup.width_mm / 1000, cup.height_mm / 1000, h), ccol,
                        opacity, rank)
            else:
                r = cup.radius_mm if cup.shape == "circle" else math.sqrt(cup.area_mm2 / math.pi)
                cyl.add(centre, q, (r / 1000, r / 1000, h), ccol, opacity, rank)
        if bodies and grip.body is not None:
            b = grip.body
            base = (p + R @ np.array([0.0, 0.0, -h_act])).astype(np.float32)
            light = tuple(int(0.55 * c + 0.45 * 255) for c in col)
            box.add(base, q, (b.length_mm / 1000, b.width_mm / 1000, b.height_mm / 1000), light,
                    0.35 * opacity, rank)
    return cyl, box


class SceneView:
    """Owns the 3D scene nodes of the dashboard (see the module docstring for the frame)."""

    def __init__(self, server: viser.ViserServer, *, max_points: int = VIEW_MAX_POINTS,
                 on_pick: Callable[[int], None] | None = None) -> None:
        self.server = server
        self.max_points = max_points
        self.on_pick = on_pick
        """Called with the rank (0-based) of a clicked grasp."""
        self._cyl_mesh = _unit_cylinder()
        self._box_mesh = _unit_box()
        self._scene_key: object = None
        self._pixels: np.ndarray | None = None
        self._cloud: viser.PointCloudHandle | None = None
        self._normals: viser.LineSegmentsHandle | None = None
        self._meshes: dict[str, viser.BatchedMeshHandle | None] = {}
        self._owners: dict[str, np.ndarray] = {}
        self._n_labels = 0
        self._selected: viser.FrameHandle | None = None
        self.normals_visible = False
        server.scene.set_up_direction("-y")

    # -- scene ------------------------------------------------------------------------------

    def camera_pose(self, prepared: Prepared) -> tuple[np.ndarray, np.ndarray]:
        """(position, look_at) of the initial viewpoint, camera frame (m): the camera itself, at
        the origin, looking along +z at the measured cloud's median depth (1 m without one)."""
        pts = prepared.geometry.points_m[prepared.prep.measured]
        depth = float(np.median(pts[:, 2])) if len(pts) else 1.0
        return np.zeros(3), np.array([0.0, 0.0, depth])

    def set_scene(self, prepared: Prepared, key: object) -> bool:
        """Show a new scene's cloud and normals (no-op for the same key); True if replaced."""
        if key == self._scene_key:
            return False
        self._scene_key = key
        measured = prepared.prep.measured.reshape(-1)
        idx = np.flatnonzero(measured)
        if len(idx) > self.max_points:
            idx = idx[:: int(math.ceil(len(idx) / self.max_points))]
        self._pixels = idx
        pts = prepared.geometry.points_m.reshape(-1, 3)[idx].astype(np.float32)
        z = float(np.median(pts[:, 2])) if len(pts) else 1.0
        size = 1.6 * z / prepared.scene.intrinsics.fx
        colors = point_colors("RGB", prepared, None).reshape(-1, 3)[idx]
        self._cloud = self.server.scene.add_point_cloud(
            "/scene/cloud", pts, colors, point_size=size, point_shape="square")
        self._normals = self._add_normals(prepared)
        pos, look = self.camera_pose(prepared)
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = tuple(pos), tuple(look), (0.0, -1.0, 0.0)
        for client in self.server.get_clients().values():
            client.camera.position, client.camera.look_at = tuple(pos), tuple(look)
            client.camera.up_direction = (0.0, -1.0, 0.0)
        return True

    def _add_normals(self, prepared: Prepared) -> viser.LineSegmentsHandle:
        """Normals as short segments from the surface towards the camera, on a sparse grid."""
        h, w = prepared.scene.shape
        n_meas = max(1, int(prepared.prep.measured.sum()))
        stride = max(1, int(math.ceil(math.sqrt(n_meas / MAX_NORMALS))))
        sel = np.zeros((h, w), bool)
        sel[stride // 2 :: stride, stride // 2 :: stride] = True
        sel &= prepared.prep.measured
        p = prepared.geometry.points_m[sel]
        n = prepared.geometry.normals[sel]
        seg = np.stack([p, p + NORMAL_LENGTH_M * n], axis=1).astype(np.float32)
        col = np.clip((0.5 - 0.5 * n) * 255, 0, 255).astype(np.uint8)
        seg_col = np.repeat(col[:, None, :], 2, axis=1)
        if len(seg) == 0:
            seg = np.zeros((1, 2, 3), np.float32)
            seg_col = np.zeros((1, 2, 3), np.uint8)
        return self.server.scene.add_line_segments(
            "/scene/normals", seg, seg_col, thickness=1.5, thickness_units="screen",
            visible=self.normals_visible)

    def set_normals_visible(self, visible: bool) -> None:
        """Show or hide the normals."""
        self.normals_visible = bool(visible)
        if self._normals is not None:
            self._normals.visible = self.normals_visible

    def set_colors(self, mode: str, prepared: Prepared, outcome: Outcome | None) -> None:
        """Recolour the cloud (only ``.colors`` is sent)."""
        if self._cloud is None or self._pixels is None:
            return
        self._cloud.colors = point_colors(mode, prepared, outcome).reshape(-1, 3)[self._pixels]

    # -- grasps -----------------------------------------------------------------------------

    def _set_batch(self, name: str, inst: _Instances, mesh: tuple[np.ndarray, np.ndarray]) -> None:
        """(Re)send one batched mesh under a fixed name; remove it when empty."""
        old = self._meshes.get(name)
        if len(inst) == 0:
            if old is not None:
                old.remove()
            self._meshes[name] = None
            self._owners.pop(name, None)
            return
        handle = self.server.scene.add_batched_meshes_simple(
            name, mesh[0], mesh[1],
            batched_wxyzs=np.stack(inst.wxyz), batched_positions=np.stack(inst.pos),
            batched_scales=np.array(inst.scale, np.float32),
            batched_colors=np.array(inst.color, np.uint8),
            batched_opacities=np.array(inst.opacity, np.float32),
            lod="off", flat_shading=False, cast_shadow=False, receive_shadow=False)
        owners = np.array(inst.owner, np.int64)
        self._owners[name] = owners
        if self.on_pick is not None and name.startswith("/grasps"):
            @handle.on_click
            def _(event: viser.SceneNodePointerEvent, owners: np.ndarray = owners) -> None:
                i = event.instance_index
                if i is not None and 0 <= i < len(owners) and self.on_pick is not None:
                    self.on_pick(int(owners[i]))
        self._meshes[name] = handle

    def set_grasps(self, outcome: Outcome, alternatives: Sequence[Grasp] = ()) -> None:
        """Draw every grasp's gripper coloured by score, rank labels, and debug alternatives."""
        grippers = outcome.grippers_by_name
        grasps = outcome.grasps
        cyl, box = _gripper_instances(grasps, grippers, lambda g: score_color(g.score),
                                      opacity=1.0, bodies=True, active_only=False)
        self._set_batch("/grasps/cups", cyl, self._cyl_mesh)
        self._set_batch("/grasps/boxes", box, self._box_mesh)
        acyl, abox = _gripper_instances(alternatives, grippers, lambda g: ALT_COLOR,
                                        opacity=0.75, bodies=False, active_only=True)
        self._set_batch("/debug/cups", acyl, self._cyl_mesh)
        self._set_batch("/debug/pads", abox, self._box_mesh)
        self._set_labels(grasps, grippers)

    def set_ghosts(self, outcome: Outcome | None) -> None:
        """Draw the rejected (colliding) candidates as red translucent grippers; None hides."""
        rejected = outcome.detection.rejected if outcome is not None else []
        grippers = outcome.grippers_by_name if outcome is not None else {}
        cyl, box = _gripper_instances(rejected, grippers, lambda g: GHOST_COLOR,
                                      opacity=GHOST_OPACITY, bodies=True, active_only=False)
        self._set_batch("/ghosts/cups", cyl, self._cyl_mesh)
        self._set_batch("/ghosts/boxes", box, self._box_mesh)

    def _set_labels(self, grasps: Sequence[Grasp], grippers: dict[str, Gripper]) -> None:
        """Rank labels above each gripper; labels of vanished ranks are removed."""
        for rank, g in enumerate(grasps):
            grip = grippers.get(g.gripper)
            top = CUP_HEIGHT_MM + (grip.body.height_mm if grip and grip.body else 0.0) + 8.0
            pos = np.asarray(g.position) + g.rotation @ np.array([0.0, 0.0, -top / 1000])
            self.server.scene.add_label(f"/grasps/labels/{rank}", f"#{rank + 1}",
                                        position=tuple(float(v) for v in pos),
                                        anchor="bottom-center")
        for rank in range(len(grasps), self._n_labels):
            self.server.scene.remove_by_name(f"/grasps/labels/{rank}")
        self._n_labels = len(grasps)

    def set_selected(self, grasp: Grasp | None) -> None:
        """Mark the inspected grasp with a tool frame (x red, y green, z = approach blue)."""
        if grasp is None:
            if self._selected is not None:
                self._selected.visible = False
            return
        self._selected = self.server.scene.add_frame(
            "/grasps/selected", wxyz=tuple(float(v) for v in _wxyz(grasp)),
            position=tuple(float(v) for v in grasp.position), axes_length=0.05,
            axes_radius=0.0025)

    def set_marked(self, prefix: str, grasps: Sequence[Grasp], grippers: dict[str, Gripper],
                   color: tuple[int, int, int], opacity: float = 0.85) -> None:
        """Draw the active cups of grippers at ``grasps`` in one colour under ``prefix``
        (the probe's footprint); an empty list hides them."""
        cyl, box = _gripper_instances(grasps, grippers, lambda g: color, opacity=opacity,
                                      bodies=False, active_only=True)
        self._set_batch(f"{prefix}/cups", cyl, self._cyl_mesh)
        self._set_batch(f"{prefix}/pads", box, self._box_mesh)

    def instance_owners(self, name: str) -> np.ndarray:
        """Grasp rank of each instance of a batched mesh (for tests and picking)."""
        return self._owners.get(name, np.zeros(0, np.int64))
