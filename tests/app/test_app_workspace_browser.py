"""The Workspace tab in headless Chromium against the real app on a real viser server.

The app runs in this process (so the tests can read its state and the workspace file), the
browser drives the real GUI: the collision-ghost checkbox, the box size fields, the transform
controls' arrow (dragged with the mouse), Save and Reload.
The scene is a generated 240x180 bin, 11k of its 43k points drawn: software WebGL draws a frame of
the whole cloud in about a second, and the tab's input waits behind it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from studio.workspace import read_workspace
from tests.app.browser_app import app_on_bin, screen_point, tab_on, update_number, wait_update

pytestmark = [pytest.mark.browser, pytest.mark.slow]


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory):
    """The dashboard on one generated bin (analytic Q, 240 px), first result published."""
    with app_on_bin(tmp_path_factory.mktemp("ws-browser"), max_points=12_000) as a:
        yield a


@pytest.fixture(scope="module")
def page(app):
    """One Chromium tab on the app (shaders compile once per tab), on the Workspace tab."""
    with tab_on(app) as pg:
        pg.get_by_role("tab", name="Workspace").click()
        yield pg


def _reddened(before: bytes, after: bytes) -> int:
    """Pixels of the 3D view part of two screenshots that turned markedly redder."""
    a, b = (cv2.imdecode(np.frombuffer(x, np.uint8), cv2.IMREAD_COLOR).astype(np.int32)
            for x in (before, after))
    w = int(a.shape[1] * 0.6)
    red = lambda img: img[:, :w, 2] - np.maximum(img[:, :w, 0], img[:, :w, 1])  # noqa: E731
    return int((red(b) - red(a) > 40).sum())


def _settled_screenshot(page, tmp_path: Path, name: str) -> bytes:
    """A screenshot once two in a row agree (the scene has finished drawing)."""
    last = b""
    for _ in range(10):
        time.sleep(1.0)
        png = page.screenshot()
        if png == last:
            break
        last = png
    (tmp_path / name).write_bytes(last)
    return last


#: A fixed footprint scale at which the generated bin has several colliding candidates beside
#: the kept grasps (at the automatic scale its only one lies under the grasp that replaced it).
GHOST_SCALE_PX_PER_MM = 0.3


def test_ghost_toggle_draws_red_ghosts(app, page, tmp_path: Path) -> None:
    n = update_number(page)
    app.set_params(px_per_mm=GHOST_SCALE_PX_PER_MM)
    wait_update(page, n)
    try:
        _ghosts_turn_red(app, page, tmp_path)
    finally:
        n = update_number(page)
        app.set_params(px_per_mm=None)
        wait_update(page, n)


def _ghosts_turn_red(app, page, tmp_path: Path) -> None:
    """The colliding candidates are counted, drawn in red on the toggle, and hidden again."""
    rejected = app.state.good.detection.rejected
    assert len(rejected) >= 3, "the generated bin should have colliding candidates"
    page.get_by_text(f"{len(rejected)} colliding candidate(s).").wait_for()
    before = _settled_screenshot(page, tmp_path, "before.png")
    page.get_by_label("Show colliding candidates").check()
    page.get_by_text(f"{len(rejected)} colliding candidate(s) shown in red.").wait_for()
    assert app.state.show_ghosts and app.view.instance_owners("/ghosts/cups").size > 0
    after = _settled_screenshot(page, tmp_path, "after.png")
    n_red = _reddened(before, after)
    assert n_red > 300, f"only {n_red} pixels turned red (screenshots in {tmp_path})"
    page.get_by_label("Show colliding candidates").uncheck()
    page.get_by_text(f"{len(rejected)} colliding candidate(s).").wait_for()


def test_shrinking_the_box_in_the_size_fields_drops_the_grasps_outside(app, page,
                                                                       tmp_path: Path) -> None:
    before = list(app.state.good.grasps)
    page.get_by_label("Edit box").check()
    for _ in range(600):  # the gizmo appears on the bin estimated from the empty-bin image
        if app.ws_view.gizmo is not None:
            break
        time.sleep(0.1)
    box = app.current_workspace().box
    assert box.contains(np.array([g.position for g in before])).all()
    length = page.get_by_label("Box length (mm)")
    assert float(length.input_value()) == pytest.approx(1000 * box.size_m[0], abs=0.1)
    n = update_number(page)
    length.fill("120")
    length.press("Enter")
    wait_update(page, n)
    page.wait_for_function("() => document.body.innerText.includes('120 x')")
    for _ in range(200):  # the latest edit is published
        if app.state.good.prepared.workspace.box.size_m[0] == pytest.approx(0.12):
            break
        time.sleep(0.1)
    edited = app.state.good.prepared.workspace.box
    assert edited.size_m[0] == pytest.approx(0.12)
    after = app.state.good.grasps
    assert after, "the middle of the bin still has grasps"
    assert edited.contains(np.array([g.position for g in after])).all()
    outside = ~edited.contains(np.array([g.position for g in before]))
    assert outside.any(), "some grasps were outside the narrow box"
    _settled_screenshot(page, tmp_path, "narrow-box.png")  # for a look when it fails


def test_dragging_the_gizmo_arrow_moves_the_box_and_the_grasps(app, page) -> None:
    box = app.current_workspace().box
    before = list(app.state.good.grasps)
    T, gizmo = box.T_camera_box, app.ws_view.gizmo
    x, y = screen_point(app, page, T[:3, 3] + T[:3, 0] * 0.85 * gizmo.scale)  # the x arrow
    x2, y2 = screen_point(app, page, T[:3, 3] + T[:3, 0] * 1.2 * gizmo.scale)
    dx, dy = np.array([x2 - x, y2 - y]) / max(float(np.hypot(x2 - x, y2 - y)), 1e-6)  # +x
    n = update_number(page)
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, 11):  # drag the box along its +x axis (the estimated box's x may point
        page.mouse.move(x + 8 * k * dx, y + 8 * k * dy, steps=2)  # anywhere on the screen)
        time.sleep(0.1)
    page.mouse.up()
    wait_update(page, n)
    moved = app.state.workspace_edit.box
    shift = (moved.T_camera_box[:3, 3] - T[:3, 3]) @ T[:3, 0]
    assert shift > 0.02, f"the box moved {1000 * shift:.0f} mm along x"
    np.testing.assert_allclose(moved.T_camera_box[:3, 2], T[:3, 2], atol=1e-6)  # still upright
    for _ in range(200):  # the latest drag position is published
        shown = app.state.good.prepared.workspace.box
        if np.allclose(shown.T_camera_box, moved.T_camera_box) and not app.ws_view.dragging:
            break
        time.sleep(0.1)
    assert np.allclose(app.state.good.prepared.workspace.box.T_camera_box, moved.T_camera_box)
    after = app.state.good.grasps
    assert after and moved.contains(np.array([g.position for g in after])).all()
    assert {tuple(g.pixel) for g in after} != {tuple(g.pixel) for g in before}


def test_save_then_reload_round_trips_the_file(app, page) -> None:
    path = app.state.scene.path / "workspace.json"
    assert not path.exists()
    page.get_by_role("button", name="Save workspace").click()
    for _ in range(100):
        if path.exists():
            break
        time.sleep(0.1)
    saved = read_workspace(path)
    assert saved.box.size_m[0] == pytest.approx(0.12)
    page.get_by_text(str(path)).first.wait_for()  # the source is the file now
    data = json.loads(path.read_text())
    data["roi_box"]["size_m"][1] = 0.2  # another width, written by someone else
    path.write_text(json.dumps(data))
    n = update_number(page)
    page.get_by_role("button", name="Reload").click()
    wait_update(page, n)
    width = page.get_by_label("Box width (mm)")
    page.wait_for_function("() => document.body.innerText.includes('120 x 200')")
    assert float(width.input_value()) == pytest.approx(200.0)
    page.get_by_role("button", name="Save workspace").click()  # saving again keeps a .bak
    for _ in range(100):
        if Path(f"{path}.bak").exists():
            break
        time.sleep(0.1)
    assert read_workspace(f"{path}.bak").box.size_m[1] == pytest.approx(0.2)


def _choose(page, label: str, option: str) -> None:
    """Pick an option of a viser dropdown (a Mantine combobox, not a <select>)."""
    page.get_by_label(label).click()
    page.get_by_role("option", name=option, exact=True).click()


def test_workspace_mode_dropdown_reprepares_the_scene(app, page) -> None:
    path = app.state.scene.path / "workspace.json"
    assert path.is_file()  # saved by the test before
    n = update_number(page)
    _choose(page, "Workspace mode", "off")
    wait_update(page, n)
    page.wait_for_function("() => document.body.innerText.includes('(off): off')")
    assert app.state.params.workspace == "off" and app.state.workspace_edit is None
    assert app.state.good.prepared.workspace.empty and app.ws_view.gizmo is None
    n = update_number(page)
    _choose(page, "Workspace mode", "auto")  # the saved file again
    wait_update(page, n)
    page.get_by_text(str(path)).first.wait_for()
    assert app.state.good.prepared.workspace.source == str(path)
