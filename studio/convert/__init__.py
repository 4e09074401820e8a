"""``studio convert``: recordings and datasets -> scene folders (README: Convert recordings and
datasets). One module per source format; each returns a :class:`~.common.SceneSource`.

>>> from studio.convert import convert, ConvertOptions
>>> convert("run.bag", "scenes/", ConvertOptions(every=10))   # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from ..errors import StudioError
from .common import ConvertOptions, SceneSource

__all__ = ["FORMATS", "ConvertOptions", "SceneSource", "detect_format", "open_source", "convert"]

#: format name -> what it reads (``--from``).
FORMATS = {
    "bag": "ROS 1 .bag, ROS 2 bag folder (sqlite3/MCAP), .mcap or .db3 file",
    "cloud": "PLY or PCD point cloud (organised, or unorganised with --intrinsics)",
    "arc": "ARC 2017 suction dataset (color-input/, depth-input/, camera-intrinsics/ ...)",
    "graspnet": "GraspNet-1Billion / SuctionNet (scenes/scene_XXXX/realsense|kinect/...)",
    "bop": "BOP scene(s) (scene_camera.json, depth/, rgb/ or gray/, mask_visib/)",
}


def detect_format(src: Path) -> str:
    """The format of ``src`` from its suffix, magic bytes or folder layout."""
    from . import arc, bop, graspnet, rosbag

    if not src.exists():
        raise StudioError("source not found", file=src)
    if src.is_file() and src.suffix.lower() in (".ply", ".pcd"):
        return "cloud"
    if rosbag.is_bag(src):
        return "bag"
    if (src / "scene.json").is_file():
        raise StudioError("already a scene folder: studio detect / serve read it as it is",
                          file=src)
    if src.is_dir():
        for name, module in (("arc", arc), ("graspnet", graspnet), ("bop", bop)):
            if module.looks_like(src):
                return name
    raise StudioError("unknown source format (use --from)", file=src,
                      expected="; ".join(f"{k}: {v}" for k, v in FORMATS.items()))


def open_source(src: str | os.PathLike[str], opts: ConvertOptions | None = None,
                fmt: str = "auto") -> SceneSource:
    """Plan the conversion of ``src`` (format ``fmt`` or detected)."""
    from . import arc, bop, graspnet, pointcloud, rosbag

    path = Path(src)
    opts = opts or ConvertOptions()
    fmt = detect_format(path) if fmt == "auto" else fmt
    if not path.exists():
        raise StudioError("source not found", file=path)
    openers: dict[str, Callable[[Path, ConvertOptions], SceneSource]] = {
        "bag": rosbag.open_bag_source, "cloud": pointcloud.open_cloud_source,
        "arc": arc.open_arc_source, "graspnet": graspnet.open_graspnet_source,
        "bop": bop.open_bop_source,
    }
    if fmt not in openers:
        raise StudioError("unknown format", field="--from", expected=list(openers), actual=fmt)
    return openers[fmt](path, opts)


def convert(src: str | os.PathLike[str], out: str | os.PathLike[str],
            opts: ConvertOptions | None = None, *, fmt: str = "auto", folders: bool = False,
            overwrite: bool = False) -> list[Path]:
    """Convert ``src`` into scene folders under ``out``; return the folders written."""
    from .output import write_source

    opts = opts or ConvertOptions()
    source = open_source(src, opts, fmt)
    return write_source(source, out, folders=folders, overwrite=overwrite,
                        progress=opts.progress)
