"""``studio serve``: the viser dashboard (3D scene, heatmaps, footprint editor, grasp inspector)."""

from __future__ import annotations

import argparse

from ..params import VIEW_MAX_POINTS, WORKING_SIDE_PX, DetectParams
from ._flags import add_param_flags


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``serve`` subcommand."""
    p = sub.add_parser(
        "serve",
        help="open the dashboard in the browser",
        description="Serve the interactive dashboard: the scene's point cloud with the matched "
        "grippers, Q / O_Q heatmaps, a footprint editor that rematches on every change, and a "
        "grasp inspector. Opens the bundled sample_scenes/ when no scene is given.",
    )
    p.add_argument("scenes", nargs="*", metavar="SCENE_OR_DIR",
                   help="scene folders or folders of scenes (default: sample_scenes/)")
    p.add_argument("--footprints", metavar="DIR", default=None,
                   help="footprint folder: loaded at start, the editor saves here "
                        "(default: the shipped library in footprints/)")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080,
                   help="port (default 8080; the next free one is used if it is taken)")
    # the working resolution (longer image side) and the initial quality source
    add_param_flags(p, DetectParams, ("max_side_px", "quality", "adapt_norm"),
                    defaults={"max_side_px": WORKING_SIDE_PX})
    p.add_argument("--upload-dir", metavar="DIR", default=None,
                   help="where uploaded scenes are extracted (default: a new temporary folder)")
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads for the matching (default: half the CPU cores)")
    p.add_argument("--max-points", type=int, default=VIEW_MAX_POINTS, metavar="N",
                   help="most points of the cloud sent to the browser, every k-th pixel kept "
                        f"(default {VIEW_MAX_POINTS:,}, about a whole 640x480 working image); "
                        "a browser without a GPU (software WebGL) spent 0.9 s of a core per frame "
                        "on 136,512 points, 0.3 s on 27,303: use 20000-50000 there")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``studio serve`` (runs until Ctrl-C)."""
    from ..app.launch import serve
    from ..matching import set_long_running
    from ..resources import default_scenes

    set_long_running()  # without the native kernel: torch.compile pays off here
    return serve(args.scenes or default_scenes(), footprints=args.footprints, host=args.host,
                 port=args.port,
                 max_side_px=args.max_side_px, quality=args.quality, adapt_norm=args.adapt_norm,
                 upload_dir=args.upload_dir,
                 threads=args.threads, max_points=args.max_points)
