"""``studio synth``: generate synthetic bin scenes; ``studio synth-stats``: sensor statistics.

Examples::

    studio synth out/ --category typical --count 10 --seed 0 --size 1280x800
    studio synth out/ --category all --count 2 --stats
    studio synth out/ --camera realsense-d435 --scene tabletop --distance 0.5:0.8 --count 100
    studio synth out/ --camera random --scene random --pose random --count 2000 --workers 2 --resume
    studio synth out/ --category closerange --count 50     # the close-range RealSense slice
    studio synth sample_scenes --samples          # regenerate the bundled sample scenes
    studio synth-stats sample_scenes ../shared/real_scenes
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["register", "run", "run_stats"]

#: studio.synth.catalogue.PAPER_CATEGORIES, spelt here: the CLI parses without importing numpy.
_CATEGORIES = ("simple", "typical", "complex")
_PRESETS = ("zivid-two", "phoxi-s", "phoxi-m", "realsense-d415", "realsense-d435",
            "realsense-sr300", "kinect-v1", "azure-kinect")
#: Where a checkout's shared real scenes live, relative to the working directory.
_DEFAULT_REAL = Path("..") / "shared" / "real_scenes"


def _default_real() -> list[str]:
    """Real scene folders to compare with: $STUDIO_REAL_SCENES, else ../shared/real_scenes."""
    env = os.environ.get("STUDIO_REAL_SCENES")
    if env:
        return [env]
    return [str(_DEFAULT_REAL)] if _DEFAULT_REAL.is_dir() else []


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``synth`` and ``synth-stats`` subcommands."""
    p = subparsers.add_parser(
        "synth",
        help="generate synthetic RGB-D bin scenes with exact ground truth",
        description=(
            "Generate synthetic bin-picking scenes (by default a Zivid Two-like camera about 1.2 m "
            "above a 600x400x200 mm bin; --camera, --scene and --pose choose other cameras, "
            "totes, tabletops and shelves, see docs/synth.md) in the scene folder format: depth "
            "with the sensor model of the camera, colour, background depth of the empty scene, "
            "instance ids and ground-truth suction grasp quality from the exact geometry. Scenes "
            "are written as OUT/<category>_0000, OUT/<category>_0001, ... and are deterministic "
            "given (category, seed, size) and the options."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("out", metavar="OUT", help="output folder (created if missing)")
    p.add_argument("--category", default="simple", metavar="SPEC",
                   help="scene category as in the paper: simple = 2-6 boxes and cylinders; "
                        "typical = a heap of 10-25 mixed objects; complex = many challenging "
                        "objects (stacked texture-less boxes, blister packs, narrow cylinders, "
                        "wrinkled bags, transparent objects); heavy = 3-6 heavy goods (cartons, "
                        "full jugs, steel tools of about 0.5-5 kg; docs: Payload); all = each "
                        "of simple, typical, complex in turn; "
                        "closerange[:CATEGORY] = the close-range RealSense slice (D435 0.5-0.8 m "
                        "from a tabletop or tote, typical objects unless CATEGORY is given; "
                        "its own --camera/--scene/--pose settings)")
    p.add_argument("--count", type=int, default=1, help="number of scenes per category")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the first scene; scene i uses seed + i")
    p.add_argument("--size", default="1944x1200", metavar="WxH",
                   help="image size in pixels; the Zivid Two intrinsics (fx = fy = 1750 px at "
                        "1944x1200, principal point at the centre) are scaled to it")
    p.add_argument("--overwrite", action="store_true",
                   help="replace scene folders that already exist (otherwise refuse)")
    p.add_argument("--stats", action="store_true",
                   help="afterwards print the sensor statistics (holes, noise, spikes) of the "
                        "generated scenes next to those of the real scenes (see --real)")
    p.add_argument("--real", action="append", metavar="DIR", default=None,
                   help="real scene folder, or folder of them, to compare with under --stats "
                        "(repeatable; default: $STUDIO_REAL_SCENES, else ../shared/real_scenes "
                        "if it exists)")
    p.add_argument("--camera", default="zivid-two", metavar="NAME",
                   help="camera preset: " + " | ".join(_PRESETS) + " | random (a preset per "
                        "scene); sets intrinsics (scaled to --size), working range, baseline and "
                        "the sensor artefacts of its family (see docs/synth.md)")
    p.add_argument("--scene", default="bin", metavar="TYPE",
                   help="scene type: bin (the original 600x400x200 mm bin) | tote (random totes) "
                        "| tabletop (table, room and floor behind) | shelf (a shelf compartment "
                        "seen from the front) | random (tote, tabletop or shelf per scene)")
    p.add_argument("--pose", default=None, choices=("fixed", "random"),
                   help="camera pose: fixed = the preset's nominal distance with small jitter "
                        "(the original pose for zivid-two); random = distance from --distance, "
                        "tilt up to --max-tilt, any roll (default: random if --distance is given, "
                        "else fixed)")
    p.add_argument("--distance", default=None, metavar="LO:HI",
                   help="camera distance range in metres for random poses (default 0.4:1.6), "
                        "clamped to the preset's working range")
    p.add_argument("--max-tilt", type=float, default=40.0, metavar="DEG",
                   help="largest tilt of random poses away from the support normal, degrees")
    p.add_argument("--objects", default="auto", choices=("auto", "classic", "extended"),
                   help="object mix: classic = the original kinds; extended = plus bottles, "
                        "cups, bowls, cans, tools, books, bevelled boxes, soft bags; auto = "
                        "classic for --scene bin, extended otherwise")
    p.add_argument("--meshes", default="none", choices=("none", "pybullet"),
                   help="add the 1,000 pybullet_data random_urdfs meshes to the mix (needs the "
                        "optional pybullet package: pip install 'suction-studio[synth]')")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    p.add_argument("--resume", action="store_true",
                   help="keep scene folders that are already complete and write only the missing "
                        "ones (folders are written atomically, so an existing folder is complete)")
    p.add_argument("--samples", action="store_true",
                   help="write the bundled sample scenes into OUT instead (2 per category at "
                        "512x320, seeds 0 and 1; ignores --category/--count/--seed/--size)")
    p.set_defaults(func=run)

    s = subparsers.add_parser(
        "synth-stats",
        help="sensor statistics of scenes (synthetic or real), side by side",
        description=(
            "Print a Markdown table of depth sensor statistics per scene: median depth, hole "
            "fraction, noise (median std of the residual of a local 7x7 plane fit, mm, and "
            "divided by z^2), spike fraction, and the same for background_depth.png if present."
        ),
    )
    s.add_argument("scenes", nargs="+", metavar="SCENE",
                   help="scene folder or folder of scene folders")
    s.add_argument("--real", action="append", metavar="DIR", default=None,
                   help="further (real) scene folders to list after SCENE (repeatable)")
    s.set_defaults(func=run_stats)


def _print_table(groups: list[list[Path]]) -> None:
    """Print the statistics table of scene folders, one group after another, then the mean of
    each synthetic category with more than one scene."""
    from studio.synth.statistics import mean_statistics, scene_statistics, statistics_table

    rows = [scene_statistics(p) for paths in groups for p in paths]
    by_category: dict[str, list] = {}
    for row in rows:
        category = row.name.rsplit("_", 1)[0]
        if row.camera.startswith("synthetic") and category in _CATEGORIES:
            by_category.setdefault(category, []).append(row)
    means = [mean_statistics(r, f"mean of {len(r)} {c}") for c, r in by_category.items() if len(r) > 1]
    print(statistics_table(rows + means), end="")


def _options(args: argparse.Namespace):  # -> SynthOptions
    """SynthOptions from the command line (StudioError naming the bad flag)."""
    from studio.synth.options import SynthOptions
    from studio.synth.viewpoint import PoseSpec, parse_distance

    distance = parse_distance(args.distance) if args.distance is not None else None
    mode = args.pose or ("random" if distance is not None else "fixed")
    pose = PoseSpec(mode, distance, args.max_tilt)
    opts = SynthOptions(camera=args.camera, scene=args.scene, pose=pose, objects=args.objects,
                        meshes=args.meshes)
    if distance is not None and opts.camera != "random":
        from studio.synth.presets import get_preset
        from studio.synth.viewpoint import distance_range

        distance_range(get_preset(opts.camera), pose)  # fail now, not in every scene
    return opts


def _categories(spec: str) -> tuple[str, ...]:
    """The category specs of --category (all = the three paper categories)."""
    from studio.errors import StudioError
    from studio.synth.options import parse_category

    if spec == "all":
        return _CATEGORIES
    try:
        return (parse_category(spec)[0],)
    except StudioError as err:
        raise StudioError(err.problem, field="--category", expected=err.expected, actual=spec) from None


def run(args: argparse.Namespace) -> int:
    """Generate the scenes (and optionally print their statistics)."""
    from studio.errors import StudioError
    from studio.scene_io import find_scenes
    from studio.synth.generate import parse_size
    from studio.synth.parallel import check_workers, write_dataset
    from studio.synth.samples import write_samples

    out = Path(args.out)
    failed = []
    if args.samples:
        paths = write_samples(out, progress=True)
    else:
        size = parse_size(args.size)
        if args.count < 1:
            raise StudioError("must be at least 1", field="--count", actual=args.count)
        if args.seed < 0:
            raise StudioError("must be non-negative", field="--seed", actual=args.seed)
        workers = check_workers(args.workers)
        options = _options(args)
        categories = _categories(args.category)
        paths = []
        for category in categories:
            report = write_dataset(out, category, args.count, args.seed, size, options=options,
                                   overwrite=args.overwrite, resume=args.resume, workers=workers,
                                   progress=True)
            paths += report.written
            if report.skipped:
                print(f"kept {len(report.skipped)} complete scene(s) of {category} (--resume)")
            failed += report.failed
    print(f"wrote {len(paths)} scene(s) to {out}")
    for name, seed, err in failed:
        print(f"failed: {name} (seed {seed}): {err}", file=sys.stderr)
    if failed:
        return 1
    if args.stats:
        real = args.real if args.real is not None else _default_real()
        _print_table([paths] + [find_scenes(r) for r in real])
    return 0


def run_stats(args: argparse.Namespace) -> int:
    """Print the statistics table of the given scenes."""
    from studio.scene_io import find_scenes

    groups = [find_scenes(p) for p in args.scenes] + [find_scenes(r) for r in (args.real or [])]
    _print_table(groups)
    return 0
