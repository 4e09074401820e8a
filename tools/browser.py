"""``studio serve`` in a subprocess, headless Chromium, and where a point of the 3D scene is on
a page: the browser helpers of the tests (``tests/serving.py``) and of ``scripts/``."""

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

import numpy as np

__all__ = ["CHROMIUM", "CHROMIUM_ARGS", "free_port", "ServeProcess", "served", "chromium",
           "screen_point"]

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path(os.environ.get("STUDIO_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
URL_RE = re.compile(r"Suction Studio dashboard: (http://\S+)")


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
        raise TimeoutError("studio serve printed no URL:\n" + "".join(self.seen))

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


def screen_point(app, page, p_world: np.ndarray) -> tuple[float, float]:
    """Where a point of the 3D scene is on the page (pinhole of the tab's viser camera)."""
    from viser import transforms as vtf

    for _ in range(100):  # the tab has reported its camera
        if app.server.get_clients():
            break
        time.sleep(0.1)
    cam = next(iter(app.server.get_clients().values())).camera
    pc = vtf.SO3(cam.wxyz).as_matrix().T @ (np.asarray(p_world) - cam.position)
    f = 0.5 * cam.image_height / np.tan(0.5 * cam.fov)
    rect = page.locator("canvas").first.bounding_box()
    u = 0.5 * cam.image_width + f * pc[0] / pc[2]
    v = 0.5 * cam.image_height + f * pc[1] / pc[2]
    return (rect["x"] + u * rect["width"] / cam.image_width,
            rect["y"] + v * rect["height"] / cam.image_height)
