"""The browser tests' serving helpers: :mod:`tools.browser` (``studio serve`` in a subprocess,
headless Chromium) with the tests' page timeout, a dashboard tab and a served generated bin."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator, Sequence

from tools.browser import ServeProcess, chromium, free_port, served

__all__ = ["ServeProcess", "chromium", "free_port", "served", "UI_TIMEOUT_MS", "open_dashboard",
           "served_demo"]

#: How long a browser test waits for any one page action or element (ms). Software WebGL keeps a
#: tab's renderer busy: a frame of a 43k-point cloud takes about 1 s of SwiftShader on 2 cores,
#: and input waits behind it (clicks took up to 12 s here); a slower CI machine doubles that.
UI_TIMEOUT_MS = 120_000


def open_dashboard(browser, url: str, viewport: dict[str, int]):
    """A new Chromium tab on the dashboard at ``url``, showing its first result (the status
    line's update #N); its actions and waits time out after ``UI_TIMEOUT_MS``."""
    page = browser.new_page(viewport=viewport)
    page.set_default_timeout(UI_TIMEOUT_MS)
    page.goto(url)
    page.wait_for_function("() => /update #\\d+/.test(document.body.innerText)")
    return page


@contextlib.contextmanager
def served_demo(root: Path, name: str, size_wh: tuple[int, int],
                extra: Sequence[str] = ()) -> Iterator[tuple[str, Path]]:
    """Serve a generated bin of ``size_wh`` with the tests' library: (url, library folder)."""
    from studio.app.demo_scene import write_demo_scene
    from tests.library_fixture import write_library

    scene = write_demo_scene(root / "scenes" / name, *size_wh)
    lib = write_library(root / "footprints")
    with served([str(scene), "--footprints", str(lib), "--upload-dir", str(root / "uploads"),
                 *extra]) as url:
        yield url, lib
