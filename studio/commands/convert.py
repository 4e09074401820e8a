"""``studio convert SRC OUT``: ROS bags, point clouds and datasets -> scene folders
(:mod:`studio.convert`; README: Convert recordings and datasets)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

_FROM = ("auto", "bag", "cloud", "arc", "graspnet", "bop")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``convert`` subcommand."""
    p = sub.add_parser(
        "convert", help="import ROS bags, PLY/PCD clouds and datasets as scene folders",
        description="Convert a recording or dataset into scene folders. One scene: OUT is the "
        "scene folder; several: OUT/<name>/ each (written under a hidden name, then renamed).")
    p.add_argument("src", help="a .bag, ROS 2 bag folder, .mcap/.db3, .ply/.pcd, or a dataset "
                               "folder (ARC, GraspNet/SuctionNet, BOP)")
    p.add_argument("out", nargs="?", default=None, help="output scene folder or folder of scenes")
    p.add_argument("--from", dest="fmt", choices=_FROM, default="auto",
                   help="source format (default: from the suffix, magic bytes or folder layout)")
    p.add_argument("--list", action="store_true",
                   help="bags: list the image and CameraInfo topics and exit")
    g = p.add_argument_group("ROS bags")
    g.add_argument("--depth-topic", metavar="T", help="depth image topic (default: the only "
                   "16UC1/32FC1/mono16 Image or 16-bit CompressedImage topic)")
    g.add_argument("--color-topic", metavar="T|none", help="colour topic, or none (default: the "
                   "colour topic of the depth's size, same frame_id first, if unambiguous)")
    g.add_argument("--info-topic", metavar="T", help="CameraInfo topic (default: the one beside "
                   "the depth topic: same frame_id, else same namespace, else the only one)")
    g.add_argument("--start", type=float, default=None, metavar="S",
                   help="first frame: seconds after the first depth frame")
    g.add_argument("--end", type=float, default=None, metavar="S",
                   help="last frame: seconds after the first depth frame")
    g.add_argument("--sync-tol", type=float, default=0.05, metavar="S",
                   help="pair colour with depth within this many seconds (default 0.05)")
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="keep every Nth frame / sample (default 1)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="stop after N scenes")
    p.add_argument("--intrinsics", metavar="fx,fy,cx,cy[,w,h]|FILE",
                   help="camera intrinsics in pixels (JSON/YAML incl. ROS camera_calibration, "
                        "3x3 text or .npy); required to project unorganised clouds, overrides "
                        "CameraInfo and dataset files")
    p.add_argument("--depth-unit", metavar="U", default=None,
                   help="metres per raw depth unit (mm, 0.1mm, m, um or a number), overriding "
                        "the format's own (16UC1 = mm, ARC = 0.1 mm, clouds = m)")
    p.add_argument("--camera", choices=["realsense", "kinect"], default=None,
                   help="GraspNet/SuctionNet: which camera (default realsense, else kinect)")
    p.add_argument("--folders", action="store_true",
                   help="always write OUT/<name>/, even for a single scene")
    p.add_argument("--overwrite", action="store_true", help="replace existing output folders")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace):
    """ConvertOptions from the parsed arguments."""
    from ..convert.common import ConvertOptions, parse_depth_unit, parse_intrinsics
    from ..errors import StudioError

    intr, size = parse_intrinsics(args.intrinsics) if args.intrinsics else (None, None)
    for flag, value, low in (("--every", args.every, 1), ("--max-frames", args.max_frames, 1)):
        if value is not None and value < low:
            raise StudioError(f"must be >= {low}", field=flag, actual=value)
    if args.sync_tol < 0:
        raise StudioError("must be >= 0", field="--sync-tol", actual=args.sync_tol)
    return ConvertOptions(
        depth_topic=args.depth_topic, color_topic=args.color_topic, info_topic=args.info_topic,
        start_s=args.start, end_s=args.end, every=args.every, max_frames=args.max_frames,
        sync_tol_s=args.sync_tol, intrinsics=intr, size=size, camera=args.camera,
        depth_unit_m=parse_depth_unit(args.depth_unit) if args.depth_unit else None,
        progress=not args.quiet)


def run(args: argparse.Namespace) -> int:
    """Execute ``studio convert``."""
    from ..convert import detect_format, open_source
    from ..convert.output import write_source
    from ..errors import StudioError

    src = Path(args.src)
    if args.list:
        from ..convert.rosbag import list_topics

        if (detect_format(src) if args.fmt == "auto" else args.fmt) != "bag":
            raise StudioError("--list is for ROS bags", file=src)
        print("\n".join(list_topics(src)))
        return 0
    if args.out is None:
        raise StudioError("missing OUT (the scene folder to write)", field="out")
    source = open_source(src, _options(args), args.fmt)
    written = write_source(source, args.out, folders=args.folders, overwrite=args.overwrite,
                           progress=not args.quiet)
    if not args.quiet:
        for note in source.messages:
            print(f"{source.kind}: {note}", file=sys.stderr)
        where = written[0] if len(written) == 1 else Path(args.out)
        print(f"{len(written)} scene{'s' * (len(written) != 1)} -> {where}", file=sys.stderr)
    return 0
