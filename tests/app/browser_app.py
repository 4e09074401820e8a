"""Browser-test helpers: the dashboard in this process on a generated bin, a Chromium tab on it,
the update counter, and where a point of the 3D scene is on the page."""

from __future__ import annotations

import contextlib
import re
from pathlib import Path
from typing import Iterator

from studio.app.demo_scene import write_demo_scene
from studio.params import VIEW_MAX_POINTS
from tests import serving
from tools.browser import screen_point

__all__ = ["app_on_bin", "tab_on", "update_number", "wait_update", "screen_point", "set_number"]

VIEWPORT = {"width": 1100, "height": 720}
UPDATE_RE = re.compile(r"update #(\d+)")


@contextlib.contextmanager
def app_on_bin(root: Path, max_points: int = VIEW_MAX_POINTS) -> Iterator[object]:
    """A started StudioApp on a generated 240x180 bin (analytic Q, 240 px) and a copy of the
    shipped library, first result published, at most ``max_points`` of its 43k points drawn;
    stopped afterwards."""
    import viser

    from studio.app.server import StudioApp
    from studio.app.state import AppConfig
    from tests.library_fixture import write_library

    scene = write_demo_scene(root / "scenes" / "bin", 240, 180, seed=0)
    lib = write_library(root / "footprints")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = StudioApp(server, AppConfig((scene,), lib, root / "uploads", max_side_px=240,
                                      quality="analytic", max_points=max_points)).start()
    assert app.wait_ready(120.0, warm=False)
    try:
        yield app
    finally:
        app.stop()
        server.stop()


@contextlib.contextmanager
def tab_on(app) -> Iterator[object]:
    """One Chromium tab on the app, showing the first result (shaders compile once per tab)."""
    with serving.chromium() as browser:
        pg = serving.open_dashboard(browser, f"http://127.0.0.1:{app.server.get_port()}", VIEWPORT)
        try:
            yield pg
        finally:
            pg.close()


def update_number(page) -> int:
    """The status line's update counter."""
    return int(UPDATE_RE.search(page.inner_text("body")).group(1))


def wait_update(page, after: int) -> None:
    """Wait until the page shows an update newer than ``after``."""
    page.wait_for_function(
        f"() => {{ const m = /update #(\\d+)/.exec(document.body.innerText);"
        f" return m && Number(m[1]) > {after}; }}")


def set_number(page, label: str, value: str) -> None:
    """Type a value into a number field and commit it (no waiting for animation frames: pages
    rendering software WebGL make Playwright's actionability checks take seconds)."""
    field = page.get_by_label(label)
    field.fill(value, force=True)
    field.press("Enter")
