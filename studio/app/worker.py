"""One background thread that runs the latest submitted job: older pending jobs are dropped.

GUI callbacks fire every ~50 ms while a slider is dragged, and a recompute takes longer than
that: queueing every event would pile up. :class:`LatestWorker` keeps at most one pending job;
a new submission replaces it. Jobs run one at a time, in submission order, so a result is never
published after a newer one. When nothing is pending the worker runs ``idle`` steps (used to
compile the matching kernels in the background).
"""

from __future__ import annotations

import logging
import threading
from typing import Callable, Generic, TypeVar

__all__ = ["LatestWorker"]

log = logging.getLogger(__name__)
T = TypeVar("T")


class LatestWorker(Generic[T]):
    """Run ``fn(job)`` for the most recently submitted job, on one daemon thread."""

    def __init__(self, fn: Callable[[T], None], *, idle: Callable[[], bool] | None = None,
                 name: str = "studio-worker") -> None:
        self._fn = fn
        self._idle = idle
        self._cond = threading.Condition()
        self._pending: T | None = None
        self._has_pending = False
        self._busy = False
        self._stop = False
        self._idle_done = idle is None
        self.submitted = 0
        """Jobs submitted so far."""
        self.dropped = 0
        """Jobs replaced by a newer one before they ran."""
        self.completed = 0
        """Jobs that ran (successfully or not)."""
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self) -> "LatestWorker[T]":
        """Start the thread (once)."""
        self._thread.start()
        return self

    def submit(self, job: T) -> None:
        """Make ``job`` the next one to run, replacing any job that has not started yet."""
        with self._cond:
            if self._has_pending:
                self.dropped += 1
            self._pending, self._has_pending = job, True
            self.submitted += 1
            self._cond.notify_all()

    def wait_idle(self, timeout_s: float = 30.0) -> bool:
        """Block until no job is pending or running; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._has_pending and not self._busy,
                                       timeout=timeout_s)

    @property
    def pending(self) -> bool:
        """True while a newer job waits (a long job may stop early: it would be dropped)."""
        return self._has_pending

    @property
    def idle_work_done(self) -> bool:
        """True once every idle step has run (background warm-up finished)."""
        return self._idle_done

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the thread to finish after its current job and wait for it."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def _next(self) -> tuple[str, T | None]:
        """Wait for ("job", job), ("idle", None) or ("stop", None)."""
        with self._cond:
            while not self._stop:
                if self._has_pending:
                    job, self._pending, self._has_pending = self._pending, None, False
                    self._busy = True
                    return "job", job
                if not self._idle_done:
                    self._busy = True
                    return "idle", None
                self._cond.wait()
            return "stop", None

    def _loop(self) -> None:
        """Thread body: jobs first, idle steps when nothing is pending."""
        while True:
            kind, job = self._next()
            if kind == "stop":
                break
            is_job = kind == "job"
            try:
                if is_job:
                    self._fn(job)  # type: ignore[arg-type]
                elif self._idle is not None and not self._idle():
                    self._idle_done = True
            except Exception:  # the job reports its own errors; this only guards the thread
                log.exception("background job failed")
                if not is_job:
                    self._idle_done = True
            finally:
                with self._cond:
                    if is_job:
                        self.completed += 1
                    self._busy = False
                    self._cond.notify_all()
