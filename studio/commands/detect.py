"""``studio detect``: grasps for scene folders, as JSON, with an optional overlay image.

One scene prints (or writes) its grasp list; several scenes, a folder of scenes or a glob run in
one process (:mod:`studio.batch`); ``--watch IN`` detects folders as they arrive
(:mod:`studio.watch`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path
from typing import Any, Callable, Iterator

from ..errors import StudioError
from ..params import DetectParams
from ._flags import add_param_flags, param_values

#: DetectParams fields that are flags of ``studio detect`` (declared in studio.params).
PARAM_FLAGS = ("top_k", "quality", "checkpoint", "adapt_norm", "px_per_mm", "rotation_step_deg",
               "edge_sigma", "footprint_preference", "per_cup", "max_side_px", "workspace",
               "workspace_file", "approach_mm", "collision_check", "ray_check", "adapt_to_noise",
               "own_depth_scale", "payload_kg", "payload_strict")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``detect`` subcommand."""
    p = sub.add_parser(
        "detect",
        help="detect grasps in a scene folder",
        description="Run the whole pipeline on one scene folder (README: Scene folders) and write the "
        "grasp list as JSON (sorted by score), optionally an overlay image of the matched "
        "footprints.",
    )
    p.add_argument("scene", nargs="*",
                   help="scene folder (scene.json + depth.png [+ color.png ...]); several, a "
                        "folder of scenes or a quoted glob detect each in one process")
    p.add_argument("--footprints", metavar="PATH", default=None,
                   help="footprint folder or file (default: the shipped library in footprints/)")
    p.add_argument("--out", metavar="FILE|DIR", default=None,
                   help="write the grasp JSON here (default: print it to stdout); with several "
                        "scenes or --watch a folder: <scene>.json each plus summary.json")
    p.add_argument("--overlay", metavar="PNG|DIR", default=None,
                   help="write an overlay image of the grasps' footprints here (a folder of "
                        "<scene>.png with several scenes or --watch)")
    p.add_argument("--watch", metavar="IN", default=None,
                   help="detect each new scene folder of IN once complete (a .done file, or "
                        "scene.json + depth.png unchanged for --settle-s), until Ctrl-C/SIGTERM")
    p.add_argument("--settle-s", type=float, default=2.0,
                   help="--watch: seconds a folder must stay unchanged without .done (default 2)")
    p.add_argument("--require-done", action="store_true",
                   help="--watch: only take folders that hold a .done file")
    add_param_flags(p, DetectParams, PARAM_FLAGS,
                    metavars={"checkpoint": "PT", "workspace_file": "JSON"})
    # -- robot frame outputs (studio.frames) --
    p.add_argument("--camera-pose", metavar="FILE", default=None,
                   help="T_base_camera (4x4 matrix, or {\"xyz\", \"quaternion_xyzw\"}; metres) as "
                        "JSON or text: adds position_base / quaternion_base to every grasp "
                        "(default: scene.json's T_base_camera, if any)")
    p.add_argument("--out-bag", metavar="BAG", default=None,
                   help="also write the grasps as PoseArray + MarkerArray messages for RViz / "
                        "Foxglove: X.bag = ROS 1, X.mcap = ROS 2 MCAP, else a ROS 2 sqlite3 "
                        "bag folder; one message set per scene, at its stamp_ns")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``studio detect``: one scene, several, or --watch (optionally into a bag)."""
    if not args.out_bag:
        return run_detect_command(args, detect_one)
    from ..grasp_bag import write_grasp_bag

    if args.watch:
        raise StudioError("--out-bag is for scenes given at start, not --watch", field="--out-bag")
    if Path(args.out_bag).exists():
        raise StudioError("output bag exists already (bags are never overwritten)",
                          file=args.out_bag)
    results: list = []

    def collect(a: argparse.Namespace):
        det = detect_one(a)
        results.append((det.prepared.scene.meta, det.grasps))
        return det

    rc = run_detect_command(args, collect)
    results.sort(key=lambda r: int(r[0].get("stamp_ns") or 0))
    write_grasp_bag(args.out_bag, results)
    return rc


def detect_one(args: argparse.Namespace):
    """Detect ``args.scene`` (one folder), write or print the outputs; returns the Detection."""
    import cv2

    from ..footprints import load_library
    from ..overlay import base_image, draw_grasps
    from ..pipeline import detect
    from ..scene_io import load_scene

    from ..frames import load_pose_file

    pose = load_pose_file(args.camera_pose) if args.camera_pose else None
    scene = load_scene(args.scene)
    grippers = load_library(args.footprints)
    params = DetectParams().replace(**param_values(args, PARAM_FLAGS), T_base_camera=pose)
    det = detect(scene, grippers, params)
    text = json.dumps(det.to_json(), indent=2)
    if args.out:
        det.write_json(args.out)
    else:
        print(text)
    if args.overlay:
        prep = det.prepared
        img = draw_grasps(base_image(prep.scene.color, prep.prep.depth_m), det.grasps,
                          det.match.params.px_per_mm)
        Path(args.overlay).parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(args.overlay), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
            raise StudioError("cannot write overlay image", file=args.overlay)
    if not args.quiet:
        for m in det.messages:
            print(m, file=sys.stderr)
        t = det.timings_ms
        print(f"{scene.name}: {len(det.grasps)} grasps in {t['total']:.0f} ms "
              f"(matching {t['matching']:.0f} ms, {det.match.backend}), "
              f"{det.match.params.px_per_mm:.2f} px/mm", file=sys.stderr)
    return det


def _is_single(args: list[str]) -> bool:
    """One argument naming one scene folder (or a missing path: the single-scene error)."""
    from ..batch import has_glob
    from ..scene_io import is_scene_dir

    if len(args) != 1:
        return False
    p = Path(args[0])
    return is_scene_dir(p) or not (p.is_dir() or (has_glob(args[0]) and not p.exists()))


def _per_scene(args: Any, detect_one: Callable[[Any], Any]) -> Callable[[Path, Path], Any]:
    """``detect_one`` on a copy of the CLI arguments naming one scene and its output files."""

    def one(scene: Path, out_json: Path) -> Any:
        ns = argparse.Namespace(**vars(args))
        ns.scene, ns.out, ns.quiet = str(scene), str(out_json), True
        ns.overlay = str(Path(args.overlay) / f"{out_json.stem}.png") if args.overlay else None
        return detect_one(ns)

    return one


def _out_dir(args: Any, what: str) -> Path:
    """The --out folder of a many-scene run (required; must not be a file)."""
    if not args.out:
        raise StudioError(f"{what} needs --out DIR (one JSON per scene + summary.json)",
                          field="--out")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise StudioError(f"--out must be a folder with {what}", file=out)
    return out


@contextlib.contextmanager
def network_prefetched(args: Any) -> Iterator[None]:
    """Within the block, the quality network that the run's detections will use loads on a
    background thread from the start (:func:`~studio.quality.base.prefetch_quality_source`),
    while the first scene is read, pre-processed and its geometry and workspace computed. Bad
    flag values start nothing (the detection reports them); a load still running when the
    block ends (an error before the network was needed) is waited for, so that the process
    never exits with torch busy on another thread."""
    from ..quality.base import prefetch_quality_source

    try:
        params = DetectParams().replace(**param_values(args, PARAM_FLAGS))
    except (StudioError, TypeError, ValueError):
        thread = None
    else:
        thread = prefetch_quality_source(params.quality, params.checkpoint, params.adapt_norm)
    try:
        yield
    finally:
        if thread is not None:
            thread.join()


def run_detect_command(args: Any, detect_one: Callable[[Any], Any]) -> int:
    """``studio detect``: one scene (as before), several / a folder / a glob, or --watch."""
    from ..batch import expand_scenes, run_scenes
    from ..matching.kernels import set_long_running

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if args.watch:
        if args.scene:
            raise StudioError("--watch takes no scene arguments", field="scene",
                              actual=" ".join(args.scene))
        from ..watch import Watcher

        set_long_running()
        out = _out_dir(args, "--watch")
        with network_prefetched(args):
            Watcher(Path(args.watch), out, _per_scene(args, detect_one), args.settle_s,
                    args.require_done, say=say).run()
        return 0
    if not args.scene:
        raise StudioError("no scene given (a scene folder, several, a folder of scenes, a glob, "
                          "or --watch IN)", field="scene")
    if _is_single(args.scene):
        args.scene = args.scene[0]
        with network_prefetched(args):
            detect_one(args)
        return 0
    scenes = expand_scenes(args.scene)
    out = _out_dir(args, "several scenes")
    if len(scenes) > 1:
        set_long_running()
    with network_prefetched(args):
        summary = run_scenes(scenes, out, _per_scene(args, detect_one),
                             progress=not args.quiet)
    if not args.quiet:
        info = summary.to_json()
        say(f"{info['count']} scenes, {info['failed']} failed, {info['grasps']} grasps, "
            f"{info['wall_s']:.1f} s -> {summary.path}")
    return 1 if summary.failed else 0
