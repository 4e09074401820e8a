"""Write docs/dashboard.png: `studio serve` on the sample scenes, shot by headless Chromium.

Usage: .venv/bin/python scripts/dashboard_screenshot.py [OUT.png]  (needs /usr/bin/chromium and
playwright, i.e. `scripts/bootstrap.sh --test`). Waits for the first result of the network Q.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port that was free a moment ago on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main(out: Path) -> int:
    """Serve, wait for the grasps, close the software-WebGL notice, save a 1280x800 screenshot."""
    from playwright.sync_api import sync_playwright

    port = free_port()
    env = dict(os.environ, STUDIO_MATCH_BACKEND="eager")  # first result without compiling
    proc = subprocess.Popen([sys.executable, "-m", "studio", "serve", "--port", str(port)],
                            cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium",
                                        args=["--no-sandbox", "--enable-unsafe-swiftshader"])
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            deadline = time.monotonic() + 180
            while True:
                try:
                    page.goto(f"http://127.0.0.1:{port}/")
                    break
                except Exception:  # server not listening yet
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(1)
            while not re.search(r"\d+ grasps", page.inner_text("body")):
                if time.monotonic() > deadline:
                    print("no result within 180 s", file=sys.stderr)
                    return 1
                time.sleep(1)
            time.sleep(4)  # let the 3D view settle
            close = page.locator("button.mantine-Notification-closeButton")
            for i in range(close.count()):
                close.nth(i).click()
            time.sleep(1)
            out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(out))
            browser.close()
    finally:
        proc.terminate()
        proc.wait(10)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "dashboard.png"))
