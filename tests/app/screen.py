"""Browser-test helpers: where a point of the 3D scene is on the page."""

from __future__ import annotations

import numpy as np


def screen_point(app, page, p_world: np.ndarray) -> tuple[float, float]:
    """Where a point of the 3D scene is on the page (pinhole of the tab's viser camera)."""
    from viser import transforms as vtf

    cam = next(iter(app.server.get_clients().values())).camera
    pc = vtf.SO3(cam.wxyz).as_matrix().T @ (np.asarray(p_world) - cam.position)
    f = 0.5 * cam.image_height / np.tan(0.5 * cam.fov)
    rect = page.locator("canvas").first.bounding_box()
    u = 0.5 * cam.image_width + f * pc[0] / pc[2]
    v = 0.5 * cam.image_height + f * pc[1] / pc[2]
    return (rect["x"] + u * rect["width"] / cam.image_width,
            rect["y"] + v * rect["height"] / cam.image_height)
