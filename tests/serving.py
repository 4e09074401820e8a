"""``studio serve`` in a subprocess and headless Chromium, shared by the tests that need them."""

from __future__ import annotations

import contextlib
import os
import queue
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Iterator, Sequence

import pytest

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path(os.environ.get("STUDIO_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
URL_RE = re.compile(r"Suction Studio dashboard: (http://\S+)")
#: How long a browser test waits for any one page action or element (ms). Software WebGL keeps a
#: tab's renderer busy: a frame of a 43k-point cloud takes about 1 s of SwiftShader on 2 cores,
#: and input waits behind it (clicks took up to 12 s here); a slower CI machine doubles that.
UI_TIMEOUT_MS = 120_000


def free_port() -> int:
    """A TCP port that was free a moment ago on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ServeProcess:
    """``python -m studio serve ARGS --port <free>``, eager matching; output lines in a queue."""

    def __init__(self, args: Sequence[str]) -> None:
        env = dict(os.environ, STUDIO_MATCH_BACKEND="eager",
                   PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "studio", "serve", *args, "--port", str(free_port())],
            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=lambda: [self.lines.put(x) for x in self.proc.stdout],
                         daemon=True).start()

    def wait_url(self, timeout_s: float) -> str:
        """Read the output until the dashboard URL line; fail the test if none comes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                self.seen.append(self.lines.get(timeout=0.5))
            except queue.Empty:
                continue
            m = URL_RE.search(self.seen[-1])
            if m:
                return m.group(1)
        pytest.fail("studio serve printed no URL:\n" + "".join(self.seen))

    def drain(self) -> list[str]:
        """Every output line so far."""
        while not self.lines.empty():
            self.seen.append(self.lines.get())
        return self.seen

    def stop(self) -> None:
        """Terminate, and kill if it does not end within 10 s."""
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:  # pragma: no cover
            self.proc.kill()
            self.proc.wait(5)


@contextlib.contextmanager
def served(args: Sequence[str], timeout_s: float = 60) -> Iterator[str]:
    """The URL of a ``studio serve ARGS`` that is stopped when the block ends."""
    server = ServeProcess(args)
    try:
        yield server.wait_url(timeout_s)
    finally:
        server.stop()


@contextlib.contextmanager
def chromium(extra_args: Sequence[str] = ()) -> Iterator[object]:
    """Headless Debian Chromium through playwright (``playwright install`` is never needed)."""
    from playwright.sync_api import sync_playwright

    assert CHROMIUM.is_file(), f"{CHROMIUM} missing: .ci/run installs Debian's chromium"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                              args=[*CHROMIUM_ARGS, *extra_args])
        yield b
        b.close()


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
