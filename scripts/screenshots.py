"""Write the dashboard's screenshots for docs/dashboard.md with headless Chromium, one per tab:
docs/tab-scene.png, tab-gripper.png, tab-grasps.png, tab-workspace.png, probe.png (a probe
click on the cloud), coverage.png (the Coverage tab after a cup edit: the edit beside its file
over the 6 sample scenes) and tab-compare.png (that edit against its file).

Usage: .venv/bin/python scripts/screenshots.py [OUT_DIR]  (needs /usr/bin/chromium and
playwright, i.e. `scripts/bootstrap.sh --test`). The dashboard runs in this process on the
bundled sample scenes (network Q, at their 512x320) with a copy of the shipped
library, so nothing in footprints/ changes. Uses the browser helpers of
:mod:`tools.browser`.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tools.browser import chromium, screen_point  # noqa: E402

VIEWPORT = {"width": 1400, "height": 860}


def _start(tmp: Path):
    """The dashboard on the sample scenes, first result published: (server, app)."""
    import viser

    from studio.app.server import StudioApp
    from studio.app.state import AppConfig
    from studio.footprints import default_library_dir
    from studio.scene_io import find_scenes

    lib = tmp / "footprints"
    shutil.copytree(default_library_dir(), lib)
    scenes = tuple(find_scenes([REPO / "sample_scenes"]))
    typical = next(i for i, p in enumerate(scenes) if p.name == "typical_0000")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = StudioApp(server, AppConfig(scenes, lib, tmp / "uploads", max_side_px=512)).start()
    if not app.wait_ready(300.0, warm=False):
        raise SystemExit("no first result within 300 s")
    app.state.wait_generation(app.select_scene(typical), 120.0)
    return server, app


def _open(browser, app):
    """A connected tab with the scene drawn and the notices closed."""
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(f"http://127.0.0.1:{app.server.get_port()}")
    page.wait_for_function("() => /update #\\d+/.test(document.body.innerText)", timeout=60_000)
    time.sleep(4)
    close = page.locator("button.mantine-Notification-closeButton")
    for i in range(close.count()):
        close.nth(i).click()
    return page


def _probe_target(app) -> np.ndarray:
    """A surface point 8-16 px from the best grasp in its graspable area, the best scoring
    there (not chosen: the reasons say why)."""
    from studio.probe import cluster_labels

    det = app.state.good.detection
    g = det.grasps[0]
    labels = cluster_labels(det)
    vv, uu = np.mgrid[0:labels.shape[0], 0:labels.shape[1]]
    d = np.hypot(uu - g.pixel[0], vv - g.pixel[1])
    ok = (labels == g.cluster) & det.prepared.prep.measured & (d >= 8) & (d <= 16)
    if not ok.any():
        return np.asarray(g.position)
    v, u = np.unravel_index(int(np.argmax(np.where(ok, det.match.o_q, -1))), ok.shape)
    return det.prepared.geometry.points_m[v, u]


#: Tabs shot as they open on typical_0000 (tab name, file, a text to wait for).
PLAIN_TABS = (("Scene", "tab-scene.png", "2D views"),
              ("Gripper", "tab-gripper.png", "Cup radius (mm)"),
              ("Grasps", "tab-grasps.png", "Edge-wrapping debug"),
              ("Workspace", "tab-workspace.png", "Save workspace"))


def tab_shot(page, tab: str, out: Path, wait_text: str) -> None:
    """Open ``tab`` and shoot the window once ``wait_text`` shows."""
    page.get_by_role("tab", name=tab).click()
    page.locator(f"text={wait_text} >> visible=true").first.wait_for(timeout=30_000)
    time.sleep(3)
    page.screenshot(path=str(out))


def probe_shot(app, page, out: Path) -> None:
    """Click the cloud in probe mode; shoot the breakdown and the footprint at the point."""
    page.get_by_role("tab", name="Probe").click()
    page.get_by_label("Probe on click").check()
    time.sleep(1)
    x, y = screen_point(app, page, _probe_target(app))
    page.mouse.click(x, y)
    page.get_by_text("Q under cups").first.wait_for(timeout=30_000)
    time.sleep(3)
    page.screenshot(path=str(out))


def coverage_shot(app, page, out: Path) -> None:
    """Drag cup c of linear-3cup outwards by 12 mm; shoot the Coverage tab once refreshed."""
    cup = app.state.edited.cup("c")
    view = app.design.view
    view.drag_to("c", (cup.x_mm, cup.y_mm), "start")
    view.drag_to("c", (cup.x_mm + 12.0, cup.y_mm), "end")
    if not app.coverage.wait(app.state.generation, 300.0):
        raise SystemExit("coverage not refreshed within 300 s")
    page.get_by_role("tab", name="Coverage").click()
    page.get_by_text("(file)").first.wait_for(timeout=30_000)
    time.sleep(3)
    page.screenshot(path=str(out))


def main(out_dir: Path) -> int:
    """Every screenshot into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="studio-shots-") as tmp:
        server, app = _start(Path(tmp))
        try:
            with chromium(["--enable-unsafe-swiftshader"]) as browser:
                page = _open(browser, app)
                for tab, name, text in PLAIN_TABS:
                    tab_shot(page, tab, out_dir / name, text)
                probe_shot(app, page, out_dir / "probe.png")
                coverage_shot(app, page, out_dir / "coverage.png")
                tab_shot(page, "Compare", out_dir / "tab-compare.png", "Show in 3D")
        finally:
            app.stop()
            server.stop()
    print(f"wrote {len(PLAIN_TABS) + 3} screenshots into {out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs"))
