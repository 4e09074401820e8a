"""The dashboard soak: thousands of random GUI edits through the real handles, then figures.

Each edit sets the value of one of the dashboard's GUI handles (which fires its callback, as a
browser edit does): cup position, radius, shape and pad size, activation-group text, symmetry,
the matching parameters, grasp count, gripper and scope choice, add/remove/duplicate/save/
revert, colour mode, normals, grasp rank, debug mode, and scene switches. About one edit in five
is deliberately invalid (overlapping cups, an unknown cup id in a group, a negative radius,
NaN, out-of-range numbers); each must be refused with a notification and change nothing.
Every ``wait_every`` edits the soak waits for the worker to publish the latest request.

Figures: edits made, recomputes published, expected (validation) errors, unexpected/internal
errors, exceptions that escaped a callback, waits that timed out, the process's resident
memory after a warm-up, at every tenth of the run and at the end (each after a garbage
collection and malloc_trim, so freed buffers do not count), its growth, and the duration.
The footprint files written by the soak's saves are re-read at the end.

Run it from the checkout: ``.venv/bin/python -m tools.soak [SCENE ...] [--edits N] [--json]``
(:func:`main`); ``tests/app/test_app_soak.py`` runs :func:`run_soak` in CI.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import random
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from studio.app.state import COLOR_MODES, MATCH_SCOPES
from studio.errors import StudioError
from studio.footprints import load_gripper, scan_library

if TYPE_CHECKING:  # pragma: no cover
    from studio.app.server import StudioApp

__all__ = ["run_soak", "rss_mb", "bench_soak", "main"]

#: Most grippers the soak lets the library grow to (by duplicates and saves under new names).
MAX_LIBRARY = 6
#: Most cups of an edited gripper (add-cup edits stop there).
MAX_CUPS = 6
#: Names tried by saves: sanitised into the footprint folder, never outside it.
SAVE_NAMES = ("", "soak-a", "Soak B!", "../../escape", "/abs/path", "x" * 80)
BAD_GROUPS = ("", "all:", "no colon here", "all: zz", "all: a a", "Bad Name: a",
              "all: a\nall: a", "all: " + " ".join(["a"] * 3))
BAD_NUMBERS = (-5.0, 0.0, float("nan"), float("inf"), 1e9)


def rss_mb() -> float:
    """Resident memory of this process now (MB; /proc on Linux, else the peak so far)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _settled_rss_mb() -> float:
    """RSS after a garbage collection and, with glibc, after returning freed heap to the OS
    (malloc_trim): what stays allocated, without the noise of recently freed buffers."""
    gc.collect()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
    return rss_mb()


class _Counter:
    """Counts the notifications the app sends, by kind, while listening (``with`` block)."""

    def __init__(self, app: "StudioApp") -> None:
        self.app = app
        self.expected = 0
        self.internal = 0
        self.info = 0
        self.internal_messages: list[str] = []

    def _heard(self, title: str, body: str, error: bool) -> None:
        """One notification: an internal error, an expected (validation) error, or information."""
        if error and body.startswith("internal error"):
            self.internal += 1
            self.internal_messages.append(body)
        elif error:
            self.expected += 1
        else:
            self.info += 1

    def __enter__(self) -> "_Counter":
        self.app.notice_listeners.append(self._heard)
        return self

    def __exit__(self, *exc: object) -> None:
        self.app.notice_listeners.remove(self._heard)


class _Editor:
    """Random edits, valid and invalid, through the app's GUI handles."""

    def __init__(self, app: "StudioApp", rng: random.Random) -> None:
        self.app = app
        self.rng = rng
        self.ed = app.editor
        self.counts: dict[str, int] = {}
        self.invalid = 0
        r = rng
        self.actions: list[tuple[float, str, Callable[[], None]]] = [
            (14, "cup position", self.cup_position), (10, "cup radius", self.cup_radius),
            (3, "overlap cups", self.overlap), (3, "cup shape", self.cup_shape),
            (3, "pad size", self.pad_size), (5, "groups", self.groups),
            (3, "symmetry", self.symmetry), (2, "add cup", self.add_cup),
            (2, "remove cup", self.remove_cup), (3, "gripper", self.gripper),
            (2, "scope", lambda: self._set(self.ed.scope, r.choice(MATCH_SCOPES))),
            (4, "rotation step", self.step), (5, "edge sigma", self.sigma),
            (3, "preference", self.preference), (2, "per-cup", self.toggle(self.ed.per_cup)),
            (2, "automatic scale", self.toggle(self.ed.auto_scale)), (4, "scale", self.scale),
            (3, "grasps shown", self.top_k), (4, "scene", self.scene),
            (4, "colour", lambda: self._set(self.app.scene_panel.color, r.choice(COLOR_MODES))),
            (2, "normals", self.toggle(self.app.scene_panel.normals)),
            (4, "grasp rank", self.rank), (0.5, "debug", self.toggle(self.app.inspector.debug)),
            (2, "preview group", self.preview_group), (0.6, "save", self.save),
            (0.4, "duplicate", self.duplicate), (0.4, "revert", self.click(self.ed.revert)),
            (0.5, "download", self.click(self.ed.download)),
        ]
        self._weights = [w for w, _, _ in self.actions]

    # -- helpers ------------------------------------------------------------------------------

    def _set(self, handle: Any, value: Any) -> None:
        """Set a handle's value (fires its callback)."""
        handle.value = value

    def _bad(self) -> bool:
        """Decide to make this edit invalid (one in five)."""
        bad = self.rng.random() < 0.2
        self.invalid += bad
        return bad

    def toggle(self, handle: Any) -> Callable[[], None]:
        """An action that flips a checkbox."""
        return lambda: self._set(handle, not bool(handle.value))

    def click(self, button: Any) -> Callable[[], None]:
        """An action that clicks a button."""
        return lambda: self._set(button, True)

    def _cups(self) -> list[str]:
        """Cup ids of the edited gripper."""
        return [c.id for c in self.app.state.edited.cups]

    def _pick_cup(self) -> str:
        """Choose a cup in the editor (its fields then show that cup)."""
        cup = self.rng.choice(self._cups())
        self._set(self.ed.cup, cup)
        return cup

    def step_once(self) -> str:
        """One random edit; returns its name."""
        _, name, fn = self.rng.choices(self.actions, weights=self._weights)[0]
        fn()
        self.counts[name] = self.counts.get(name, 0) + 1
        return name

    # -- actions ------------------------------------------------------------------------------

    def cup_position(self) -> None:
        """Move a cup by a few mm (or to NaN / inf)."""
        self._pick_cup()
        h = self.rng.choice((self.ed.x, self.ed.y))
        value = self.rng.choice(BAD_NUMBERS[2:]) if self._bad() else \
            round(float(h.value) + self.rng.uniform(-4.0, 4.0), 2)
        self._set(h, value)

    def cup_radius(self) -> None:
        """Scale a cup's radius by +-15 % (or set it negative, zero, NaN, inf, 1e9)."""
        self._pick_cup()
        r = float(self.ed.radius.value) * self.rng.uniform(0.85, 1.15)
        value = self.rng.choice(BAD_NUMBERS) if self._bad() else round(min(max(r, 3.0), 25.0), 2)
        self._set(self.ed.radius, value)

    def overlap(self) -> None:
        """Move a cup onto another one (always invalid)."""
        cups = self.app.state.edited.cups
        if len(cups) < 2:
            return
        a, b = self.rng.sample(list(cups), 2)
        self.invalid += 1
        self._set(self.ed.cup, a.id)
        self._set(self.ed.x, round(b.x_mm + 0.5, 2))
        self._set(self.ed.y, round(b.y_mm, 2))

    def cup_shape(self) -> None:
        """Switch a cup between round cup and rectangular pad."""
        self._pick_cup()
        self._set(self.ed.shape, "rect" if self.ed.shape.value == "circle" else "circle")

    def pad_size(self) -> None:
        """Resize a rectangular pad (or set a side to an invalid number)."""
        self._pick_cup()
        if self.ed.shape.value != "rect":
            return
        h = self.rng.choice((self.ed.width, self.ed.height))
        value = self.rng.choice(BAD_NUMBERS) if self._bad() else \
            round(min(max(float(h.value) * self.rng.uniform(0.85, 1.15), 5.0), 40.0), 2)
        self._set(h, value)

    def groups(self) -> None:
        """Rewrite the activation groups: random subsets of the cups, or invalid text."""
        if self._bad():
            self._set(self.ed.groups, self.rng.choice(BAD_GROUPS))
            return
        ids = self._cups()
        lines = [f"all: {' '.join(ids)}"]
        for k in range(self.rng.randint(0, 2)):
            members = self.rng.sample(ids, self.rng.randint(1, len(ids)))
            lines.append(f"g{k}: {' '.join(members)}")
        self._set(self.ed.groups, "\n".join(lines))

    def symmetry(self) -> None:
        """Set the rotational symmetry (or 0, negative, 720, NaN)."""
        value = self.rng.choice((0.0, -5.0, 720.0, float("nan"))) if self._bad() else \
            self.rng.choice((90.0, 180.0, 360.0, 120.0))
        self._set(self.ed.symmetry, value)

    def add_cup(self) -> None:
        """Click 'Add cup' (up to MAX_CUPS cups)."""
        if len(self._cups()) < MAX_CUPS and editable(self.app):
            self._set(self.ed.add, True)

    def remove_cup(self) -> None:
        """Remove a chosen cup (never the last one)."""
        if len(self._cups()) > 1 and editable(self.app):
            self._pick_cup()
            self._set(self.ed.remove, True)

    def gripper(self) -> None:
        """Edit another library gripper."""
        self._set(self.ed.gripper, self.rng.choice(self.app.state.gripper_names()))

    def step(self) -> None:
        """Set the rotation step (or 0, negative, 1000)."""
        value = self.rng.choice((0.0, -5.0, 1000.0)) if self._bad() else \
            self.rng.choice((5.0, 7.5, 10.0, 15.0, 30.0, 45.0))
        self._set(self.ed.step, value)

    def sigma(self) -> None:
        """Set the edge-wrapping sigma (or negative, NaN)."""
        value = self.rng.choice((-1.0, float("nan"))) if self._bad() else \
            round(self.rng.uniform(0.0, 0.5), 2)
        self._set(self.ed.sigma, value)

    def preference(self) -> None:
        """Set the footprint preference (or -1, 50)."""
        value = self.rng.choice((-1.0, 50.0)) if self._bad() else round(self.rng.uniform(0, 1), 2)
        self._set(self.ed.preference, value)

    def scale(self) -> None:
        """Set a hand scale (or 0, negative, 1e6, 100 px/mm where kernels are too large)."""
        if self.ed.auto_scale.value:
            self._set(self.ed.auto_scale, False)
        value = self.rng.choice((0.0, -1.0, 1e6, 100.0)) if self._bad() else \
            round(self.rng.uniform(0.25, 1.2), 3)
        self._set(self.ed.scale, value)

    def top_k(self) -> None:
        """Set the number of grasps shown (or 0, negative)."""
        value = self.rng.choice((0, -3)) if self._bad() else self.rng.randint(1, 50)
        self._set(self.app.scene_panel.top_k, value)

    def scene(self) -> None:
        """Switch to a random scene."""
        labels = [s.label for s in self.app.state.scenes]
        self._set(self.app.scene_panel.scene, self.rng.choice(labels))

    def rank(self) -> None:
        """Inspect a random grasp."""
        good = self.app.state.good
        n = len(good.grasps) if good is not None else 1
        self._set(self.app.inspector.rank, self.rng.randint(1, max(n, 1)))

    def preview_group(self) -> None:
        """Show another activation group in the preview."""
        self._set(self.ed.preview_group, self.rng.choice(list(self.ed.preview_group.options)))

    def save(self) -> None:
        """Save the edited gripper, sometimes under a new or hostile name."""
        name = self.rng.choice(SAVE_NAMES)
        if len(self.app.state.library) >= MAX_LIBRARY:
            name = ""  # the current name: no new file
        self._set(self.ed.name, name or self.app.state.edited.name)
        self._set(self.ed.save, True)

    def duplicate(self) -> None:
        """Duplicate the edited gripper (up to MAX_LIBRARY grippers)."""
        if len(self.app.state.library) < MAX_LIBRARY:
            self._set(self.ed.duplicate, True)


def editable(app: "StudioApp") -> bool:
    """True if the edited gripper's cups are geometric (not from a footprint image)."""
    return app.state.edited.image_file is None


def _settle(app: "StudioApp", timeout_s: float) -> bool:
    """Wait for the latest request to be published or to fail; False on timeout."""
    return app.state.wait_generation(app.state.generation, timeout_s)


def _warm_up(app: "StudioApp", editor: _Editor, timeout_s: float) -> None:
    """Visit every scene, colour mode and code path once so caches are full before measuring."""
    sp = app.scene_panel
    for label in [s.label for s in app.state.scenes]:
        editor._set(sp.scene, label)
        _settle(app, timeout_s)
    for mode in COLOR_MODES:
        editor._set(sp.color, mode)
    for h in (app.inspector.debug, app.editor.per_cup):
        editor._set(h, True)
        _settle(app, timeout_s)
        editor._set(h, False)
    for _ in range(100):
        editor.step_once()
    _settle(app, timeout_s)


def _files_valid(folder: Path) -> tuple[bool, list[str]]:
    """Every footprint file and backup in ``folder`` loads, no temp file is left; (ok, problems)."""
    _, errors = scan_library(folder)
    problems = [str(e) for e in errors]
    for bak in sorted(folder.glob("*.yaml.bak")):
        try:
            load_gripper(bak)
        except StudioError as exc:
            problems.append(str(exc))
    problems += [f"{p}: left-over temp file" for p in sorted(folder.glob("*.tmp"))]
    return not problems, problems


def run_soak(app: "StudioApp", edits: int = 3000, seed: int = 0, *, wait_every: int = 20,
             timeout_s: float = 120.0, progress: Callable[[str], None] | None = None) -> dict:
    """Make ``edits`` random GUI edits on a started app; return the figures (see module doc)."""
    if edits < 1:
        raise StudioError("at least one edit is needed", field="--edits", actual=edits)
    rng = random.Random(seed)
    editor = _Editor(app, rng)
    with _Counter(app) as counter:
        _warm_up(app, editor, timeout_s)
        rss_start, published0 = _settled_rss_mb(), app.updates
        samples = [rss_start]
        every = max(1, edits // 10)
        expected0, internal0, invalid0 = counter.expected, counter.internal, editor.invalid
        editor.counts.clear()
        escaped: list[str] = []
        stalls = 0
        peak = rss_start
        t0 = time.perf_counter()
        for i in range(1, edits + 1):
            try:
                editor.step_once()
            except Exception as exc:  # a callback must never let one through
                escaped.append(f"{type(exc).__name__}: {exc}")
            if i % wait_every == 0 or i == edits:
                stalls += not _settle(app, timeout_s)
                peak = max(peak, rss_mb())
            if i % every == 0:
                samples.append(_settled_rss_mb())
            if progress and i % 500 == 0:
                progress(f"soak: {i}/{edits} edits, {app.updates - published0} published, "
                         f"{counter.internal - internal0} internal errors, "
                         f"RSS {rss_mb():.0f} MB")
        duration = time.perf_counter() - t0
        final_ok = _final_edit(app, editor, timeout_s)
        rss_end = _settled_rss_mb()
    files_ok, problems = _files_valid(app.config.footprints_dir)
    return {
        "edits": edits, "seed": seed, "duration_s": round(duration, 2),
        "edits_per_s": round(edits / duration, 1),
        "recomputes_published": app.updates - published0,
        "invalid_edits_made": editor.invalid - invalid0,
        "expected_errors": counter.expected - expected0,
        "internal_errors": counter.internal - internal0,
        "internal_messages": counter.internal_messages[:5],
        "escaped_exceptions": len(escaped), "escaped_messages": escaped[:5],
        "stalled_waits": stalls, "final_published": final_ok,
        "files_valid": files_ok, "file_problems": problems[:5],
        "rss_start_mb": round(rss_start, 1), "rss_end_mb": round(rss_end, 1),
        "rss_growth_mb": round(rss_end - rss_start, 1), "rss_peak_mb": round(peak, 1),
        "rss_growth_second_half_mb": round(rss_end - samples[len(samples) // 2], 1),
        "rss_samples_mb": [round(x, 1) for x in samples],
        "scene_switches": editor.counts.get("scene", 0),
        "actions": dict(sorted(editor.counts.items())),
        "library_size": len(app.state.library),
        "loadavg": [round(x, 2) for x in os.getloadavg()], "cpu_count": os.cpu_count(),
    }


def _final_edit(app: "StudioApp", editor: _Editor, timeout_s: float) -> bool:
    """Back to the automatic scale, then a last valid edit: True if it was published."""
    if not app.editor.auto_scale.value:  # a hand-set 100 px/mm fails every match (expected)
        editor._set(app.editor.auto_scale, True)
    sigma = app.editor.sigma
    current = float(sigma.value)
    value = 0.2 if not math.isfinite(current) or abs(current - 0.2) > 1e-9 else 0.25
    editor._set(sigma, value)
    return _settle(app, timeout_s) and app.state.error is None and \
        app.state.published_generation == app.state.generation


def bench_soak(scene_paths: list[str] | None = None, edits: int = 3000, seed: int = 0,
               max_side_px: int | None = None, quality: str = "analytic",
               threads: int | None = None) -> dict:
    """The soak on the dashboard on a free port with a copy of the gripper library."""
    import shutil
    import tempfile

    from studio.app.bench import start_app
    from studio.footprints import default_library_dir

    side = max_side_px or 320
    with tempfile.TemporaryDirectory(prefix="studio-soak-") as tmp:
        root = Path(tmp)
        lib = root / "footprints"
        lib.mkdir()
        for f in default_library_dir().glob("*.yaml"):
            shutil.copy2(f, lib / f.name)
        with start_app(scene_paths, root, lib, max_side_px=side, quality=quality,
                       threads=threads, label="soak") as (app, n_threads):
            res = run_soak(app, edits, seed, progress=lambda m: print(m, flush=True))
            return {**res, "threads": n_threads,
                    "scenes": [p.name for p in app.config.scene_paths],
                    "max_side_px": side, "quality": quality,
                    "backend": app.state.good.detection.match.backend}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The soak's command line (what ``studio bench soak`` took)."""
    from studio.quality import available_sources

    p = argparse.ArgumentParser(
        prog="python -m tools.soak",
        description="Run the dashboard on a free 127.0.0.1 port (a temporary copy of the gripper "
        "library, so saves never touch footprints/) and make random edits through the real GUI "
        "handles, a fifth of them invalid, with scene switches; then report recomputes "
        "published, expected and internal errors, memory growth after a warm-up, and whether "
        "the files saved on the way are valid. Exit status 1 on any internal error.")
    p.add_argument("scenes", nargs="*", help="scene folders (default: the sample scenes)")
    p.add_argument("--edits", type=int, default=3000, help="number of edits (default 3000)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the edits (default 0)")
    p.add_argument("--max-side", type=int, default=None,
                   help="working resolution, longer side in pixels (default 320)")
    p.add_argument("--quality", choices=available_sources(), default="analytic",
                   help="grasp quality source (default analytic)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON on the last line")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the soak from the command line: a summary line, the JSON figures with ``--json``."""
    from studio.matching import set_long_running
    from studio.resources import default_scenes

    args = parse_args(argv)
    set_long_running()
    res = bench_soak(args.scenes or default_scenes() or None, args.edits, args.seed,
                     args.max_side, args.quality)
    print(f"soak: {res['edits']} edits in {res['duration_s']:.0f} s, "
          f"{res['recomputes_published']} recomputes published, {res['expected_errors']} "
          f"expected errors, {res['internal_errors']} internal errors, "
          f"{res['escaped_exceptions']} escaped exceptions; RSS {res['rss_start_mb']:.0f} -> "
          f"{res['rss_end_mb']:.0f} MB ({res['rss_growth_mb']:+.0f} MB); files valid: "
          f"{res['files_valid']}")
    if args.json:
        print(json.dumps(res))
    bad = res["internal_errors"] or res["escaped_exceptions"] or not res["files_valid"] \
        or not res["final_published"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
