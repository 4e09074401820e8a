"""The latest-wins worker: one job at a time, pending jobs replaced, idle steps when quiet."""

from __future__ import annotations

import threading
import time

from studio.app.worker import LatestWorker


def test_latest_wins_while_busy() -> None:
    ran: list[int] = []
    started, release = threading.Event(), threading.Event()

    def job(k: int) -> None:
        if k == 0:
            started.set()
            release.wait(5.0)
        ran.append(k)

    w = LatestWorker(job).start()
    w.submit(0)
    assert started.wait(5.0)  # job 0 is running and blocked
    for k in range(1, 6):
        w.submit(k)
    release.set()
    assert w.wait_idle(5.0)
    w.stop()
    assert ran == [0, 5]
    assert (w.submitted, w.completed, w.dropped) == (6, 2, 4)


def test_jobs_run_in_order_and_errors_do_not_kill_the_thread() -> None:
    ran: list[int] = []

    def job(k: int) -> None:
        if k == 1:
            raise RuntimeError("boom")
        ran.append(k)

    w = LatestWorker(job).start()
    for k in range(4):
        w.submit(k)
        assert w.wait_idle(5.0)
    w.stop()
    assert ran == [0, 2, 3]


def test_idle_steps_run_until_done_and_yield_to_jobs() -> None:
    steps = iter(range(3))
    log: list[str] = []

    def idle() -> bool:
        k = next(steps, None)
        if k is None:
            return False
        log.append(f"idle{k}")
        time.sleep(0.02)
        return True

    w = LatestWorker(lambda k: log.append(f"job{k}"), idle=idle)
    w.submit(7)  # pending before the thread starts: runs before any idle step
    w.start()
    deadline = time.monotonic() + 30  # a liveness bound
    while not w.idle_work_done and time.monotonic() < deadline:
        time.sleep(0.01)
    w.stop()
    assert w.idle_work_done
    assert log == ["job7", "idle0", "idle1", "idle2"]
