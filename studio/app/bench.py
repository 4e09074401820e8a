"""``studio bench dashboard``: time from a GUI edit to the finished scene update.

A real viser server (127.0.0.1, free port) runs the real app with the default gripper library
at the dashboard's working resolution. After the first result and the background kernel
compilation, each edit sets the 'Cup radius (mm)' GUI handle (as a browser edit does: the
handle's value, whose callback validates the edit and submits the recompute) and waits until
the worker has published the result, i.e. until its ``server.atomic()`` block has completed.
Edits alternate the radius of the edited gripper's first cup around its file value and cycle
over the scenes. A cup edit re-matches only the edited gripper (incremental matching); for
comparison the result also holds ``param_median_ms``, edits of the edge-wrapping sigma, which
re-match the whole library, and ``drag_median_ms``: moves of the first cup's handle on the design
plane (the transform control's update callback, as a browser drag sends it, 1 mm snapping),
each waited for like an edit.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from ..errors import StudioError
from ..footprints import default_library_dir
from ..params import WORKING_SIDE_PX

__all__ = ["bench_dashboard", "start_app"]

#: Radius offsets (mm) cycled through by the edits: every edit changes the value.
RADIUS_STEPS_MM = (-1.0, 0.0, 1.0, 0.5, -0.5, 0.0)


@contextlib.contextmanager
def start_app(scene_paths: Sequence[str | os.PathLike[str]] | None, root: Path,
              footprints_dir: Path, *, max_side_px: int, quality: str = "auto",
              threads: int | None = None, label: str = "bench") -> Iterator[tuple[Any, int]]:
    """(app, torch threads): the dashboard on a free 127.0.0.1 port, ready and warm; stopped after.

    Scenes are the given ones, else sample_scenes/, else a generated bin written under ``root``
    (uploads go there too). Waits for the first result and the kernel compilation (10 min at
    most), printing progress prefixed by ``label``.
    """
    import io

    import viser

    from .launch import matching_threads, resolve_scenes
    from .server import StudioApp
    from .state import AppConfig

    scenes = resolve_scenes(list(scene_paths or []), root, out=io.StringIO())
    config = AppConfig(tuple(scenes), footprints_dir, root / "uploads", max_side_px=max_side_px,
                       quality=quality)
    n_threads = matching_threads(threads)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = None
    try:
        t0 = time.perf_counter()
        app = StudioApp(server, config).start()
        print(f"{label}: {len(scenes)} scene(s) at max side {max_side_px} px; waiting for the "
              "first result and kernel compilation...", flush=True)
        if not app.wait_ready(600.0, warm=True):
            raise StudioError("the dashboard did not become ready within 10 minutes")
        print(f"{label}: ready after {time.perf_counter() - t0:.1f} s", flush=True)
        yield app, n_threads
    finally:
        if app is not None:
            app.stop()
        server.stop()


def bench_dashboard(scene_paths: Sequence[str | os.PathLike[str]] | None = None, edits: int = 50,
                    max_side_px: int | None = None, threads: int | None = None) -> dict:
    """Median / p90 edit-to-update latency (ms) over ``edits`` cup-radius edits; prints progress."""
    if edits < 1:
        raise StudioError("at least one edit is needed", field="--edits", actual=edits)
    side = int(max_side_px or WORKING_SIDE_PX)
    with tempfile.TemporaryDirectory(prefix="studio-bench-") as tmp:
        with start_app(scene_paths, Path(tmp), default_library_dir(), max_side_px=side,
                       threads=threads, label="bench dashboard") as (app, n_threads):
            scenes = list(app.config.scene_paths)
            res = {**_measure(app, scenes, edits, side), "threads": n_threads}
    print(f"bench dashboard: cup-radius edit to update median {res['median_ms']:.0f} ms, p90 "
          f"{res['p90_ms']:.0f} ms ({res['edits']} edits at {res['width']}x{res['height']}, "
          f"{res['backend']} matching, median {res['matching_median_ms']:.0f} ms); sigma edit "
          f"(whole library) median {res['param_median_ms']:.0f} ms; cup-handle drag median "
          f"{res['drag_median_ms']:.0f} ms; coverage of {len(scenes)} scene(s) refreshed at most "
          f"{res['coverage_refresh_max_s']:.1f} s after an edit; {n_threads} threads, load "
          f"average {res['loadavg_after'][0]:.1f}", flush=True)
    return res


def _timed(app, change) -> float:
    """Run ``change()`` (a GUI event) and wait for its published result: milliseconds."""
    t0 = time.perf_counter()
    change()
    if not app.state.wait_generation(app.state.generation, 60.0):
        raise StudioError("an edit was not published within 60 s")
    if app.state.error:
        raise StudioError(f"edit failed: {app.state.error}")
    return (time.perf_counter() - t0) * 1e3


def _timed_edit(app, handle, value: float) -> float:
    """Set a GUI handle (fires its callback, as a browser edit does) and wait: milliseconds."""
    return _timed(app, lambda: setattr(handle, "value", value))


def _param_edits(app, n: int) -> list[float]:
    """``n`` edits of the edge-wrapping sigma (whole-library re-match), restored after."""
    sigma = app.editor.sigma
    base = float(sigma.value)
    out = [_timed_edit(app, sigma, round(base + 0.01 * (1 + k % 2), 2)) for k in range(n)]
    _timed_edit(app, sigma, base)
    return out


#: Offsets (mm) of the dragged cup along x and y, cycled: every step moves the handle.
DRAG_STEPS_MM = ((-1.0, 0.0), (-2.0, 1.0), (-3.0, 2.0), (-2.0, 3.0), (-1.0, 2.0), (0.0, 1.0))


def _drag_edits(app, n: int) -> list[float]:
    """``n`` timed moves of the first cup's handle on the design plane, put back after."""
    view = app.design.view
    cup = app.state.edited.cups[0]
    x0, y0 = cup.x_mm, cup.y_mm
    out = [_timed(app, lambda dx=dx, dy=dy: view.drag_to(cup.id, (x0 + dx, y0 + dy)))
           for dx, dy in (DRAG_STEPS_MM[k % len(DRAG_STEPS_MM)] for k in range(n))]
    _timed(app, lambda: view.drag_to(cup.id, (x0, y0)))
    return out


def _coverage_refreshes(app, n: int) -> list[float]:
    """Seconds from ``n`` cup-radius edits to the Coverage tab's table of each (all scenes;
    every radius is new, so no figure comes from the coverage cache)."""
    cov = app.coverage
    if not cov.wait(app.state.generation, 600.0):  # the first table: every scene prepared
        raise StudioError("the first coverage table took over 10 minutes")
    radius = app.editor.radius
    base = float(radius.value)
    out = []
    for k in range(n):
        radius.value = base + (0.5 + 0.5 * (k // 2)) * (1 if k % 2 == 0 else -1)  # all new
        if not cov.wait(app.state.generation, 120.0):
            raise StudioError("a coverage refresh took over 2 minutes")
        out.append(float(cov.refresh_s))
    radius.value = base
    return out


def _measure(app, scenes: list[Path], edits: int, side: int) -> dict:
    """Run the timed edits; returns the figures."""
    load_before = os.getloadavg()
    radius = app.editor.radius
    base = float(radius.value)
    per_scene = max(1, -(-edits // len(scenes)))
    times_ms: list[float] = []
    matching_ms: list[float] = []
    sizes = set()
    for si in range(len(scenes)):
        if len(times_ms) >= edits:
            break
        if si:
            gen = app.select_scene(si)
            app.state.wait_generation(gen, 120.0)
        for k in range(per_scene):
            if len(times_ms) >= edits:
                break
            value = base + RADIUS_STEPS_MM[len(times_ms) % len(RADIUS_STEPS_MM)]
            if value == float(radius.value):
                value += 0.25
            dt = _timed_edit(app, radius, value)
            good = app.state.good
            times_ms.append(dt)
            matching_ms.append(good.detection.timings_ms["matching"])
            h, w = good.prepared.scene.shape
            sizes.add((w, h))
            if len(times_ms) % 10 == 0 or len(times_ms) == edits:
                print(f"bench dashboard: {len(times_ms)}/{edits} edits, median so far "
                      f"{statistics.median(times_ms):.0f} ms", flush=True)
    params_ms = _param_edits(app, max(5, edits // 5))
    drag_ms = _drag_edits(app, max(10, edits // 2))
    cov_s = _coverage_refreshes(app, 3)
    w, h = max(sizes)
    arr = np.array(times_ms)
    return {
        "median_ms": float(np.median(arr)), "p90_ms": float(np.percentile(arr, 90)),
        "mean_ms": float(arr.mean()), "min_ms": float(arr.min()), "max_ms": float(arr.max()),
        "matching_median_ms": float(np.median(matching_ms)), "edits": len(times_ms),
        "param_median_ms": float(np.median(params_ms)), "param_edits": len(params_ms),
        "drag_median_ms": float(np.median(drag_ms)),
        "drag_p90_ms": float(np.percentile(drag_ms, 90)), "drag_edits": len(drag_ms),
        "coverage_refresh_s": [round(x, 2) for x in cov_s],
        "coverage_refresh_max_s": round(max(cov_s), 2),
        "width": int(w), "height": int(h), "sizes": sorted(sizes),
        "scenes": [p.name for p in scenes],
        "grippers": [g.name for g in app.state.library],
        "footprints": sum(len(g.activation_groups) for g in app.state.library),
        "backend": app.state.good.detection.match.backend,
        "loadavg_before": [round(x, 2) for x in load_before],
        "loadavg_after": [round(x, 2) for x in os.getloadavg()],
        "cpu_count": os.cpu_count(),
    }
