"""``studio eval``: the paper's Table I metrics for several methods on scenes with ground truth."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from ..params import DetectParams
from ._flags import add_param_flags, param_values

#: DetectParams fields that are flags of ``studio eval`` (the quality source is that of 'ours'
#: and of the baselines built on it; the workspace that of each scene).
PARAM_FLAGS = ("quality", "checkpoint", "adapt_norm", "top_k", "max_side_px", "workspace")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``eval`` subcommand."""
    from ..eval_methods import METHODS

    p = sub.add_parser(
        "eval",
        help="evaluate grasp methods on scenes with ground truth",
        description="Run each method on every scene (folders with quality_gt.png and "
        "instances.png, e.g. from `studio synth`) and report, per category, the paper's metrics "
        "over the top-k grasps: Quality, Success, Objects, Multi, None, On obj (grasps on an "
        "object) and, on synthetic scenes, Collide (the swept gripper of the collision check "
        "intersects the exact bin, table, room or object meshes, regenerated from scene.json); "
        "with the collision check on and off; plus, for multi-cup grasps, the feasibility and "
        "edge-wrapping rates. Scene types other than the original bin (tote, tabletop, shelf) "
        "are categories of their own, e.g. tabletop:typical. Methods: "
        + "; ".join(f"{k} = {v}" for k, v in METHODS.items()) + ".",
    )
    p.add_argument("scenes", nargs="+",
                   help="scene folders, or folders searched for scene folders at any depth")
    p.add_argument("--methods", default=",".join(METHODS),
                   help=f"comma-separated methods (default: all: {','.join(METHODS)})")
    add_param_flags(p, DetectParams, PARAM_FLAGS, metavars={"checkpoint": "PT"})
    p.add_argument("--footprints", default=None, help="gripper library (default footprints/)")
    p.add_argument("--collision", choices=["on", "off", "both"], default="both",
                   help="run the methods with the collision check on, off or both (rows "
                   "'METHOD' and 'METHOD, no check'; default both)")
    p.add_argument("--no-gt-collision", action="store_true",
                   help="skip the Collide %% column (the swept gripper against the exact meshes "
                   "of synthetic scenes, regenerated from scene.json)")
    p.add_argument("--no-background", action="store_true",
                   help="ignore the scenes' background_depth.png (the analytic Q then uses the "
                   "workspace or plane fits for its foreground)")
    p.add_argument("--out", default=None, help="write the Markdown report here")
    p.add_argument("--chart", default=None, help="write a bar chart PNG here (default: beside --out)")
    p.add_argument("--json", default=None, help="write per-scene metrics as JSON here")
    p.add_argument("--by-gripper", action="store_true",
                   help="instead of the methods: the coverage table of every library gripper "
                   "and activation group (Objects = %% of objects reached, Score, Multi), as the "
                   "dashboard's Coverage tab; scenes need no ground truth (graspable areas are "
                   "counted where instances.png is missing)")
    p.add_argument("--csv", default=None, help="with --by-gripper: also write the table as CSV")
    p.add_argument("--payload-kg", type=float, default=None, metavar="KG",
                   help="with --by-gripper: the mass the grasps must hold, as for studio detect "
                   "(grasps re-selected and ranked by their estimated payload); the Lifts %% "
                   "column then counts the objects reached by a grasp that holds it by its "
                   "estimate (scenes with true masses are judged by those instead)")
    p.add_argument("--real", action="store_true",
                   help="instead of the methods: the real-scene table of the default detection "
                   "on scenes with instances.png and no ground-truth quality (real cameras): "
                   "grasps, %% on objects, objects reached, Multi, and the shares of measured "
                   "object and other pixels the workspace keeps, per scene and by camera; "
                   "chosen by itself when no scene has quality_gt.png")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``studio eval``."""
    if args.by_gripper:
        return run_by_gripper(args)
    if args.payload_kg is not None:
        from ..errors import StudioError

        raise StudioError("--payload-kg needs --by-gripper (the methods' Payload tables run "
                          "each object's mass class)", field="--payload-kg")
    if args.real or _only_real(args.scenes):
        return run_real(args)
    from tqdm import tqdm

    from ..evaluation import aggregate, bar_chart, evaluate, markdown_report, results_to_json
    from ..footprints import load_library
    from ..quality import get_quality_source

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    params = DetectParams().replace(**param_values(args, PARAM_FLAGS))
    modes = {"on": (True,), "off": (False,), "both": (True, False)}[args.collision]
    params.validate()  # before the progress bar: an error is then one clean line
    _, msg = get_quality_source(args.quality, args.checkpoint, args.adapt_norm)
    bar = tqdm(total=0, unit="scene", file=sys.stderr)

    def progress(i: int, n: int, name: str) -> None:
        bar.total = n
        bar.n = i
        bar.set_postfix_str(name)
        bar.refresh()

    try:
        results = evaluate(args.scenes, methods, grippers=load_library(args.footprints),
                           params=params, progress=progress, collision_modes=modes,
                           gt_collision=not args.no_gt_collision,
                           background=not args.no_background)
    finally:
        bar.close()
    table = aggregate(results)
    # one result per scene and (method, check mode); scene names repeat across sets
    n_scenes = max(Counter((r.method, r.collision_check) for r in results).values(), default=0)
    report = markdown_report(table, title="Grasp evaluation", notes=[
        f"{n_scenes} scenes, top {args.top_k} grasps per scene, {msg}, workspace {args.workspace}"
        + (", background images ignored" if args.no_background else "") + ".",
        "Quality: mean GT quality of feasible grasps; Success: % feasible; Objects: % of "
        "graspable objects (<= 20 per scene) with a feasible grasp; Multi: feasible grasps per "
        "grasped object; None: % scenes without a feasible grasp; On obj: % grasps on an object "
        "(instance > 0); Collide: % grasps whose swept gripper intersects an exact scene mesh "
        "(synthetic scenes); 'METHOD, no check': without the collision check (top-k-pixels has "
        "none).",
    ])
    print(report)
    _write(args.out, report)
    chart = args.chart or (str(Path(args.out).with_suffix(".png")) if args.out else None)
    if chart:
        bar_chart(table, chart)
        print(f"chart: {chart}", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(results_to_json(results), indent=1))
    return 0


def run_by_gripper(args: argparse.Namespace) -> int:
    """``studio eval --by-gripper``: the coverage table of the library over the scenes."""
    from ..coverage import coverage, lifts_note, rows_to_csv, rows_to_markdown
    from ..errors import StudioError
    from ..footprints import load_library
    from ..pipeline import prepare
    from ..quality import get_quality_source
    from ..scene_io import find_scenes, load_scene

    params = DetectParams().replace(**param_values(args, PARAM_FLAGS)).replace(
        collision_check=args.collision != "off", payload_kg=args.payload_kg)
    params.validate()
    dirs = find_scenes(args.scenes)
    if not dirs:
        raise StudioError("no scene folders found", file=args.scenes[0])
    grippers = load_library(args.footprints)
    source, msg = get_quality_source(args.quality, args.checkpoint, args.adapt_norm)
    preps = []
    for i, d in enumerate(dirs):
        print(f"eval --by-gripper: preparing {i + 1}/{len(dirs)} {d.name}", file=sys.stderr)
        preps.append(prepare(load_scene(d), params, source))
    rows = coverage(preps, grippers, params)
    report = (f"## Coverage by gripper\n\n{len(preps)} scenes, top {params.poses.top_k} grasps "
              f"per scene, {msg}, collision check {'off' if args.collision == 'off' else 'on'}.\n"
              "Objects: % of the objects (instances with graspable surface, else graspable "
              "areas) reached by a grasp; Score: mean O_Q; Multi: grasps per reached object. "
              f"{lifts_note(params.payload_kg)} Group rows match that activation group alone."
              "\n\n" + rows_to_markdown(rows))
    print(report)
    _write(args.out, report)
    _write(args.csv, rows_to_csv(rows))
    return 0


def _write(path: str | None, text: str) -> None:
    """Write ``text`` to ``path`` (its folder made as needed); nothing when ``path`` is unset."""
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text)


def _only_real(paths: list[str]) -> bool:
    """True when the scenes have object masks but none has ground-truth quality."""
    from ..scene_io import find_scenes

    dirs = find_scenes(paths, recursive=True)
    return bool(dirs) and not any((d / "quality_gt.png").is_file() for d in dirs) and any(
        (d / "instances.png").is_file() for d in dirs)


def run_real(args: argparse.Namespace) -> int:
    """``studio eval --real``: the real-scene table (studio.real_scenes) of the detection."""
    from tqdm import tqdm

    from ..errors import StudioError
    from ..footprints import load_library
    from ..quality import get_quality_source
    from ..real_scenes import evaluate_real, real_table

    params = DetectParams().replace(**param_values(args, PARAM_FLAGS)).replace(
        collision_check=args.collision != "off")
    params.validate()
    source, msg = get_quality_source(args.quality, args.checkpoint, args.adapt_norm)
    bar = tqdm(total=0, unit="scene", file=sys.stderr)

    def progress(i: int, n: int, name: str) -> None:
        bar.total, bar.n = n, i
        bar.set_postfix_str(name)
        bar.refresh()

    try:
        results = evaluate_real(args.scenes, params, source, load_library(args.footprints),
                                progress, background=not args.no_background)
    finally:
        bar.close()
    if not results:
        raise StudioError("no scene with instances.png found", file=args.scenes[0])
    report = real_table(results, title=f"Real scenes ({msg}, workspace {args.workspace}"
                        + (", background images ignored" if args.no_background else "") + ")")
    print(report)
    _write(args.out, report)
    _write(args.json, json.dumps([r.to_dict() for r in results], indent=1))
    return 0
