"""Write docs/dashboard.png: `studio serve` on the sample scenes, shot by headless Chromium.

Usage: .venv/bin/python scripts/dashboard_screenshot.py [OUT.png]  (needs /usr/bin/chromium and
playwright, i.e. `scripts/bootstrap.sh --test`). Waits for the first result of the network Q.
Serves and drives the browser with the helpers of tools/browser.py.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tools.browser import chromium, served  # noqa: E402


def main(out: Path) -> int:
    """Serve, wait for the grasps, close the software-WebGL notice, save a 1280x800 screenshot."""
    with served([], timeout_s=180) as url, chromium(["--enable-unsafe-swiftshader"]) as browser:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(url)
        deadline = time.monotonic() + 180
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
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "dashboard.png"))
