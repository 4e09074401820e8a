"""The Workspace tab without a browser: box edits re-run the scene, save/reload, bad files,
collision ghosts and the inspector's collision rows (real app on a real viser server)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import viser

from studio.app.demo_scene import write_demo_scene
from studio.app.workspace_edit import EDITED, default_box, moved_box, resized_box, with_box
from studio.errors import StudioError
from studio.workspace import Box, read_workspace

#: A small bin (fast matching on a busy machine).
SIZE = (160, 120)


@pytest.fixture
def scene(tmp_path: Path) -> Path:
    """A generated bin of its own (tests write workspace.json into it)."""
    return write_demo_scene(tmp_path / "ws-bin", *SIZE, seed=3)


def _wait(app, gen: int) -> None:
    """Wait until request ``gen`` is published (fail on a failed recompute)."""
    assert app.state.wait_generation(gen, 120.0), "no result"
    assert app.state.published_generation >= gen, app.state.error


def _inside(box: Box, grasps) -> np.ndarray:
    """Which grasps lie inside the box (sides only)."""
    return box.contains(np.array([g.position for g in grasps]).reshape(-1, 3))


def test_moved_box_keeps_its_vertical_axis():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    box = Box(T, (0.3, 0.2, 0.1))
    tilt = viser.transforms.SO3.from_x_radians(0.4) @ viser.transforms.SO3.from_z_radians(0.5)
    wxyz = (viser.transforms.SO3.from_matrix(T[:3, :3]) @ tilt).wxyz
    out = moved_box(box, np.array([0.1, 0.0, 0.8]), wxyz)
    np.testing.assert_allclose(out.T_camera_box[:3, 2], T[:3, 2], atol=1e-9)  # z unchanged
    np.testing.assert_allclose(out.T_camera_box[:3, 3], [0.1, 0.0, 0.8])
    R = out.T_camera_box[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert abs(math.degrees(math.acos(R[:, 0] @ T[:3, 0]))) > 10  # it did turn about z
    with pytest.raises(StudioError, match="box length"):
        resized_box(box, 0.0, 0.2, 0.1, 0.0)
    with pytest.raises(StudioError, match="wall thickness"):
        resized_box(box, 0.3, 0.2, 0.1, 0.9)


def test_editing_the_box_reruns_the_scene_and_drops_grasps_outside(make_app, scene):
    app = make_app([scene])
    # the demo bin's empty-bin image gives it a workspace; start from none, as a scene without
    _wait(app, app.set_workspace_mode("off"))
    before = app.state.good.grasps
    assert app.current_workspace().empty and len(before) >= 3
    app.set_box_editing(True)
    assert app.ws_view.gizmo is not None and app.state.workspace_edit.box is not None
    box = app.state.workspace_edit.box
    assert _inside(box, before).all()  # the default box holds the whole scene
    # the default box's re-run snaps the gizmo to the box when it lands: let it land first (a
    # client's drag moves the gizmo only while dragging, when no snap applies; here the
    # position is set before the gesture's start)
    _wait(app, app.state.generation)
    # a narrow box over the left third of the bin, moved there through the gizmo callback
    left = box.T_camera_box[:3, 3] + (-0.18, 0.0, 0.0)  # on the floor, left of the centre
    gizmo = app.ws_view.gizmo
    gizmo.position = tuple(left)
    for phase in ("start", "update", "end"):  # what viser runs for a client's drag gesture
        event = viser.TransformControlsEvent(client=None, client_id=None, target=gizmo,
                                             phase=phase)
        for cb in gizmo._impl_aux.update_cb:
            cb(event)
        assert app.ws_view.dragging == (phase != "end")
    gen = app.resize_box(0.12, 0.0, 0.0, 0.0)
    _wait(app, gen)
    edited = app.state.workspace_edit.box
    np.testing.assert_allclose(edited.T_camera_box[:3, 3], left, atol=1e-6)
    assert edited.size_m[0] == pytest.approx(0.12)
    after = app.state.good.grasps
    assert after and _inside(edited, after).all()
    assert not _inside(edited, before).all()  # grasps outside the box are gone
    assert app.state.good.prepared.workspace.box.size_m[0] == pytest.approx(0.12)
    assert "edited" in app.ws_panel.text.content
    np.testing.assert_allclose(app.ws_view.gizmo.position, left, atol=1e-6)
    # another scene has its own workspace; coming back finds the edit again
    other = write_demo_scene(scene.parent / "other-bin", *SIZE, seed=4)
    i = app.state.add_scene(other)
    _wait(app, app.select_scene(i))
    assert app.state.good.prepared.workspace.empty and app.ws_view.gizmo is None
    _wait(app, app.select_scene(0))
    assert app.state.good.prepared.workspace.box.size_m[0] == pytest.approx(0.12)


def test_save_reload_and_failed_save(make_app, scene, monkeypatch):
    app = make_app([scene])
    assert app.current_workspace().source == "auto (empty-bin image)"
    _wait(app, app.set_workspace_mode("off"))  # no workspace at all: nothing to save
    with pytest.raises(StudioError, match="nothing to save"):
        app.save_workspace()
    with pytest.raises(StudioError, match="no workspace.json"):
        app.reload_workspace()
    app.set_box_editing(True)
    _wait(app, app.resize_box(0.2, 0.15, 0.1, 0.01))
    path = app.save_workspace()
    assert path == scene / "workspace.json"
    saved = read_workspace(path)
    assert saved.box.size_m == pytest.approx((0.2, 0.15, 0.1)) and saved.box.is_bin
    # edit the file on disk, reload: the dashboard shows and uses the file's box
    data = json.loads(path.read_text())
    data["bin"]["inner_size_m"] = [0.1, 0.1, 0.1]
    path.write_text(json.dumps(data))
    _wait(app, app.reload_workspace())
    assert app.state.good.prepared.workspace.box.size_m == pytest.approx((0.1, 0.1, 0.1))
    assert [n.value for n in app.ws_panel.sizes[:3]] == [100.0, 100.0, 100.0]
    # a failed save reports the error and keeps both the edit and the file
    _wait(app, app.resize_box(0.25, 0.0, 0.0, 0.01))

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("studio.app.workspace_actions.save_workspace", refuse)
    on_disk = path.read_text()
    app.gui_callback(lambda e: app.save_workspace())(None)
    assert "could not save" in app.state.error and "Permission denied" in app.state.error
    assert "could not save" in app.status.text.content
    assert path.read_text() == on_disk
    assert app.state.workspace_edit.box.size_m[0] == pytest.approx(0.25)
    # a real failure (root can write anywhere: a folder where the file should be)
    monkeypatch.undo()
    other = write_demo_scene(scene.parent / "blocked-bin", *SIZE, seed=5)
    (other / "workspace.json").mkdir()
    _wait(app, app.select_scene(app.state.add_scene(other)))
    app.set_box_editing(True)
    app.gui_callback(lambda e: app.save_workspace())(None)
    assert "could not save" in app.state.error and "edit is kept" in app.state.error
    assert (other / "workspace.json").is_dir() and app.state.workspace_edit is not None


@pytest.mark.parametrize("content, words", [
    ("{not json", "workspace.json"),
    (json.dumps({"format": "studio-workspace", "version": 1,
                 "support_plane": {"normal": [0, 0, -1], "d": 0.8},
                 "roi_box": {"T_camera_box": np.eye(4).tolist(), "size_m": [0.3, 0.3, 0.2]}}),
     "contradictory"),
])
def test_broken_workspace_file_is_an_error_in_the_status(make_app, scene, content, words):
    (scene / "workspace.json").write_text(content)
    app = make_app([scene], wait=False)
    assert app.state.wait_generation(1, 120.0)
    assert app.state.good is None and words in app.state.error
    assert words in app.status.text.content and "workspace.json" in app.status.text.content
    assert "Workspace mode 'off'" in app.status.text.content  # the way out is named
    app.gui_callback(lambda e: app.reload_workspace())(None)  # reload: the same clear error
    assert words in app.notices[-1][1]
    _wait(app, app.set_workspace_mode("off"))  # the way out: ignore the file
    assert app.state.good is not None and app.state.error is None


def test_ghosts_and_inspector_collision_rows(make_app, scene):
    app = make_app([scene])
    text = app.inspector.text.content
    assert "collision free | yes" in text and "mm |" in text.split("clearance")[1]
    _wait(app, app.set_params(margin_mm=20.0))  # a wide safety margin: candidates collide
    det = app.state.good.detection
    assert det.rejected and app.view._meshes.get("/ghosts/cups") is None
    app.set_ghosts(True)
    n = sum(len(app.view.instance_owners(k)) for k in ("/ghosts/cups", "/ghosts/boxes"))
    assert n >= len(det.rejected)
    assert f"{len(det.rejected)} colliding" in app.ws_panel.ghost_text.content
    app.set_ghosts(False)
    assert app.view._meshes.get("/ghosts/cups") is None


def test_default_box_stands_on_the_support_plane(make_app, scene):
    app = make_app([scene])
    _wait(app, app.set_workspace_mode("estimate"))
    prepared = app.state.good.prepared
    assert prepared.workspace.plane is not None
    box = default_box(prepared)
    np.testing.assert_allclose(box.T_camera_box[:3, 2], prepared.workspace.plane.normal,
                               atol=1e-6)
    assert prepared.workspace.plane.height(box.T_camera_box[:3, 3]) == pytest.approx(0, abs=1e-6)
    notes = prepared.workspace.notes
    assert any(n.startswith("support plane") for n in notes)
    edited = with_box(prepared.workspace, box)
    assert edited.plane == prepared.workspace.plane and edited.source == EDITED
    assert edited.notes == tuple(n for n in notes if not n.startswith(("region", "bin"))) + (
        "box edited in the dashboard",)


def test_preparation_cache_follows_the_workspace(scene):
    from studio.app.recompute import Recomputer
    from studio.pipeline import DetectParams
    from studio.workspace import Workspace

    rc = Recomputer()
    p = DetectParams(quality="analytic", max_side_px=120)
    a = rc.prepared(scene, p)
    assert rc.prepared(scene, p) is a
    assert rc.prepared(scene, p.replace(workspace="off")) is not a
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.8)
    ws = Workspace(box=Box(T, (0.2, 0.2, 0.1)), source="edited")
    b = rc.prepared(scene, p, ws)
    assert b is not a and b.workspace is ws
    same = Workspace(box=Box(T.copy(), (0.2, 0.2, 0.1)), source="elsewhere")
    assert rc.prepared(scene, p, same) is b  # keyed by content
    other = Workspace(box=Box(T, (0.3, 0.2, 0.1)))
    assert rc.prepared(scene, p, other) is not b

    # a workspace.json changed on disk misses the cache (mode auto reads it again)
    from studio.workspace import save_workspace
    f = save_workspace(ws, scene / "workspace.json")
    c = rc.prepared(scene, p)
    assert c is not a and c.workspace.box.size_m == (0.2, 0.2, 0.1)
    save_workspace(other, f)
    os.utime(f, ns=(1, 1))  # a different stamp even on a coarse clock
    d = rc.prepared(scene, p)
    assert d is not c and d.workspace.box.size_m == (0.3, 0.2, 0.1)
