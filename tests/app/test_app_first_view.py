"""The first look at a real scene (issue 30, item 6): the initial 3D view is the camera's own, and
the footprint design plane stands beside the cloud, never in front of it.

The viewer's world frame is the scene's OpenCV camera frame, so a point (x, y, z) is seen by the
camera at image-plane coordinates (x / z, y / z). The plane is fronto-parallel: its projection is
the rectangle of its corners. It is in front of the cloud if that rectangle overlaps the
cloud's (the shelf of ``apc_shelf_frame00``, read in place from ../shared/real_scenes).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from studio.app.design_view import CloudBounds, beside
from tests.conftest import REAL_SCENES

SHELF = REAL_SCENES / "apc_shelf_frame00"
#: tan of half the viewer's 75 degree vertical field of view.
HALF_TAN = math.tan(math.radians(37.5))


def _projected(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the image-plane coordinates (x / z, y / z) of camera-frame points (N, 3)."""
    uv = points[:, :2] / points[:, 2:3]
    return uv.min(0), uv.max(0)


def _plane_corners(anchor: np.ndarray, size: tuple[float, float]) -> np.ndarray:
    """The four corners (camera frame, m) of the design plane centred at ``anchor``."""
    w, h = size
    return np.array([anchor + [sx * w / 2, sy * h / 2, 0.0] for sx in (-1, 1) for sy in (-1, 1)])


def _disjoint(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether two image-plane rectangles (lo, hi) do not overlap."""
    return bool(np.any(a[1] < b[0]) or np.any(b[1] < a[0]))


@pytest.fixture
def shelf_app(make_app):
    """The dashboard on the real shelf scene, its first result published and the plane placed."""
    if not (SHELF / "scene.json").is_file():
        pytest.skip(f"{SHELF} missing (../shared/real_scenes)")
    app = make_app([SHELF])
    for _ in range(200):  # the design plane follows the result in a hook after the publish
        if app.design.view._bounds is not None:  # noqa: SLF001
            break
        time.sleep(0.05)
    return app


def test_the_initial_view_is_the_cameras_own(shelf_app) -> None:
    cam = shelf_app.server.initial_camera
    np.testing.assert_allclose(cam.position, (0.0, 0.0, 0.0), atol=1e-9)
    look = np.asarray(cam.look_at)
    assert abs(look[0]) < 1e-9 and abs(look[1]) < 1e-9 and 0.2 < look[2] < 2.0  # along +z
    np.testing.assert_allclose(cam.up, (0.0, -1.0, 0.0))


def test_the_design_plane_stands_beside_the_shelf_not_in_front(shelf_app) -> None:
    prep = shelf_app.state.good.prepared
    cloud = _projected(prep.geometry.points_m[prep.prep.measured])
    view = shelf_app.design.view
    plane = _projected(_plane_corners(view.anchor, view.plane_size))
    assert _disjoint(plane, cloud), f"plane {plane} overlaps the cloud {cloud}"
    assert plane[1][0] < cloud[0][0]  # on the left (the control panel is on the right)
    g = shelf_app.state.edited
    cups = np.array([view.anchor + [c.x_mm / 1000, c.y_mm / 1000, 0.0] for c in g.cups])
    assert np.all(_projected(cups)[1][0] < cloud[0][0])  # no cup stands in front of the shelf
    assert plane[0][0] > -HALF_TAN and -HALF_TAN < plane[0][1] and plane[1][1] < HALF_TAN
    assert view.anchor[2] >= np.median(prep.geometry.points_m[prep.prep.measured][:, 2]) - 1e-6


def test_the_plane_holds_still_under_a_dragged_cup_and_stays_beside_after(shelf_app) -> None:
    """A cup dragged outwards grows the plane; it is re-placed at the release, not under the
    held handle (which would then run away from the mouse)."""
    prep = shelf_app.state.good.prepared
    cloud = _projected(prep.geometry.points_m[prep.prep.measured])
    view = shelf_app.design.view
    cup, before = shelf_app.state.edited.cup("c"), view.anchor.copy()
    view.drag_to("c", (cup.x_mm, cup.y_mm), "start")
    view.drag_to("c", (cup.x_mm + 80.0, cup.y_mm), "update")
    assert shelf_app.state.edited.cup("c").x_mm == cup.x_mm + 80.0
    np.testing.assert_array_equal(view.anchor, before)
    view.drag_to("c", (cup.x_mm + 80.0, cup.y_mm), "end")
    assert not np.array_equal(view.anchor, before)
    assert _disjoint(_projected(_plane_corners(view.anchor, view.plane_size)), cloud)


@pytest.mark.parametrize("width_m", [0.05, 0.15, 0.4, 1.5])
def test_a_plane_of_any_size_stays_beside_the_cloud(width_m: float) -> None:
    bounds = CloudBounds((-0.48, -0.40), (0.55, 0.37), 0.54)
    size = (width_m, 0.8 * width_m)
    lo, hi = _projected(_plane_corners(beside(bounds, size), size))
    assert hi[0] < bounds.lo[0]
    assert math.isclose(0.5 * (lo[1] + hi[1]), 0.5 * (bounds.lo[1] + bounds.hi[1]))
