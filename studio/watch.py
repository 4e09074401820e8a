"""``studio detect --watch IN --out OUT``: detect each new scene folder of IN once it is complete.

The rule for "complete" (a cell without ROS writes folders into IN while this runs):

* a folder that holds a ``.done`` file is complete at once (the writer creates it last);
* otherwise (unless ``require_done``) it is complete once ``scene.json`` and ``depth.png``
  exist and no file in it changed (names, sizes, modification times) for ``settle_s``
  seconds of this process's own clock.

Folders whose names start with ``.`` or ``_`` are skipped (writers' temp folders), so a
writer can also build ``IN/.tmp-x`` and rename it to ``IN/x`` when done. Each folder is
detected once; a folder whose ``OUT/<name>.json`` exists at start is taken as done (restarts
resume, and continue ``OUT/summary.json``; a scene that failed before is tried again and its
entry replaced). A folder that fails is reported in ``OUT/summary.json`` and tried again only if its
files change. Results are written atomically. SIGINT / SIGTERM stop the loop after the scene
in progress (a second Ctrl-C interrupts at once).
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .batch import SUMMARY_NAME, Summary, detect_scene
from .errors import StudioError

__all__ = ["Watcher", "folder_signature", "DONE_MARKER"]

DONE_MARKER = ".done"
REQUIRED = ("scene.json", "depth.png")


def folder_signature(folder: Path) -> tuple | None:
    """(name, size, mtime_ns) of every file in ``folder``, sorted; None if it vanished."""
    try:
        entries = []
        for p in folder.iterdir():
            st = p.stat()
            entries.append((p.name, st.st_size, st.st_mtime_ns))
        return tuple(sorted(entries))
    except OSError:
        return None


@dataclass
class _Seen:
    """What the watcher knows of one folder: its signature, since when, and what was handled."""

    signature: tuple | None
    since: float
    handled: tuple | None = None
    """The signature detected last (None: not yet)."""
    failed: bool = False
    """Whether that detection failed (then a changed folder is tried again)."""


@dataclass
class Watcher:
    """Poll ``in_dir`` every ``poll_s`` and detect complete scene folders into ``out_dir``."""

    in_dir: Path
    out_dir: Path
    detect_one: Callable[[Path, Path], Any]
    settle_s: float = 2.0
    require_done: bool = False
    poll_s: float = 0.5
    say: Callable[[str], None] = print
    stop: threading.Event = field(default_factory=threading.Event)
    seen: dict[str, _Seen] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check the folders and the timing values."""
        if not self.in_dir.is_dir():
            raise StudioError("watch folder not found", file=self.in_dir)
        if not (0 <= self.settle_s <= 3600):
            raise StudioError("out of range", field="--settle-s", expected="0..3600 s",
                              actual=self.settle_s)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.summary = Summary.resume(self.out_dir / SUMMARY_NAME)

    def ready(self, folder: Path, now: float) -> tuple | None:
        """The folder's signature if it is complete and still to be detected, else None."""
        sig = folder_signature(folder)
        s = self.seen.get(folder.name)
        if s is None:
            done = (self.out_dir / f"{folder.name}.json").exists()
            s = self.seen[folder.name] = _Seen(sig, now, sig if done else None)
        elif sig != s.signature:
            s.signature, s.since = sig, now
        if sig is None or (s.handled is not None and (not s.failed or sig == s.handled)):
            return None
        names = {e[0] for e in sig}
        if DONE_MARKER in names:
            return sig
        if self.require_done or not all(r in names for r in REQUIRED):
            return None
        return sig if now - s.since >= self.settle_s else None

    def poll_once(self) -> int:
        """Detect every folder that is ready now; returns how many were handled."""
        handled = 0
        try:
            folders = sorted(p for p in self.in_dir.iterdir()
                             if p.is_dir() and not p.name.startswith((".", "_")))
        except OSError as exc:
            raise StudioError(f"cannot list the watch folder ({exc.strerror})",
                              file=self.in_dir) from exc
        for folder in folders:
            if self.stop.is_set():
                break
            sig = self.ready(folder, time.monotonic())
            if sig is None:
                continue
            outcome = detect_scene(folder, self.out_dir / f"{folder.name}.json",
                                   self.detect_one, self.say)
            s = self.seen[folder.name]
            s.handled, s.failed = sig, not outcome.ok
            self.summary.record(outcome)
            self.summary.write()
            if outcome.ok:
                self.say(f"{folder.name}: {outcome.grasps} grasps in "
                         f"{outcome.times_ms.get('total', 0):.0f} ms -> {outcome.output}")
            handled += 1
        return handled

    def run(self) -> Summary:
        """Poll until stopped (SIGINT / SIGTERM in the main thread, or ``stop.set()``)."""
        restore = self._install_signals()
        try:
            self.say(f"watching {self.in_dir} -> {self.out_dir} (settle {self.settle_s:g} s"
                     f"{', .done required' if self.require_done else ''}); Ctrl-C stops")
            while not self.stop.is_set():
                self.poll_once()
                self.stop.wait(self.poll_s)
        finally:
            restore()
        self.say(f"stopped: {len(self.summary.scenes)} scenes, {self.summary.failed} failed")
        return self.summary

    def _install_signals(self) -> Callable[[], None]:
        """Make SIGINT / SIGTERM set the stop flag (a second SIGINT raises); returns an undo."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def on_signal(signum: int, _frame: Any) -> None:
            if signum == signal.SIGINT and self.stop.is_set():
                raise KeyboardInterrupt
            self.say(f"{signal.Signals(signum).name}: stopping after the scene in progress")
            self.stop.set()

        before = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        return lambda: [signal.signal(s, h) for s, h in before.items()] and None
