"""PLY / PCD point clouds (read with open3d) -> one scene folder.

Points are in the camera's optical frame (x right, y down, z forward), in metres unless
``--depth-unit`` says otherwise. An **organised** cloud (one point per pixel, row by row, NaN
where there was no measurement: a PCD with HEIGHT > 1, a PLY with ``comment width W`` /
``comment height H``, or any cloud of exactly w*h points when ``--intrinsics`` gives the size)
becomes a depth image directly: depth = z; its intrinsics are ``--intrinsics``, else fitted to
the points (u = fx x / z + cx), refused if the cloud is not a pinhole image. An **unorganised**
cloud is projected with ``--intrinsics fx,fy,cx,cy,w,h``: the nearest point wins each pixel.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import StudioError
from ..scene_io import MAX_FILE_BYTES, MAX_SIDE_PX, Intrinsics, Scene
from .common import ConvertOptions, SceneSource, check_depth

__all__ = ["open_cloud_source", "read_cloud", "organised_size", "fit_intrinsics", "project"]

#: RMS pixel residual above which an organised cloud is not a pinhole image.
MAX_FIT_RESIDUAL_PX = 0.05


def _header(path: Path) -> str:
    """The text header of a PLY or PCD file (up to its end_header / DATA line)."""
    with open(path, "rb") as f:
        head = f.read(4096)
    end = re.search(rb"end_header\r?\n|\nDATA [^\n]*\n", head)
    return head[: end.end() if end else len(head)].decode("ascii", "replace")


def organised_size(path: Path, count: int, size: tuple[int, int] | None) -> tuple[int, int] | None:
    """(w, h) of an organised cloud, or None: PCD WIDTH/HEIGHT, PLY comments, or ``size``."""
    text = _header(path)
    if path.suffix.lower() == ".pcd":
        w = re.search(r"^WIDTH\s+(\d+)", text, re.M)
        h = re.search(r"^HEIGHT\s+(\d+)", text, re.M)
        if w and h and int(h.group(1)) > 1:
            return int(w.group(1)), int(h.group(1))
    else:
        w = re.search(r"^(?:comment|obj_info)\s+width\s+(\d+)", text, re.M | re.I)
        h = re.search(r"^(?:comment|obj_info)\s+height\s+(\d+)", text, re.M | re.I)
        if w and h:
            return int(w.group(1)), int(h.group(1))
    if size is not None and size[0] * size[1] == count:
        return size
    return None


def read_cloud(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (N, 3) float64 in file order (NaN kept) and colours (N, 3) uint8 or None."""
    import open3d as o3d

    if path.stat().st_size > 4 * MAX_FILE_BYTES:
        raise StudioError("file too large", file=path, expected=f"<= {4 * MAX_FILE_BYTES} bytes")
    cloud = o3d.io.read_point_cloud(str(path), remove_nan_points=False,
                                    remove_infinite_points=False)
    pts = np.asarray(cloud.points, dtype=np.float64)
    if pts.size == 0:
        raise StudioError("no points could be read (not a PLY/PCD point cloud, or empty)",
                          file=path)
    colors = None
    if cloud.has_colors():
        colors = np.clip(np.rint(np.asarray(cloud.colors) * 255.0), 0, 255).astype(np.uint8)
    return pts, colors


def fit_intrinsics(pts: np.ndarray, w: int, h: int, path: Path) -> Intrinsics:
    """Least-squares pinhole intrinsics of an organised cloud (u = fx x/z + cx, v likewise)."""
    grid = pts.reshape(h, w, 3)
    v, u = np.mgrid[0:h, 0:w]
    z = grid[..., 2]
    ok = np.isfinite(grid).all(axis=2) & (z > 0)
    if ok.sum() < 3:
        raise StudioError("organised cloud has too few valid points to fit intrinsics", file=path)
    out = []
    for coord, pix in ((grid[..., 0], u), (grid[..., 1], v)):
        a = np.stack([coord[ok] / z[ok], np.ones(int(ok.sum()))], axis=1)
        sol, *_ = np.linalg.lstsq(a, pix[ok].astype(np.float64), rcond=None)
        rms = float(np.sqrt(np.mean((a @ sol - pix[ok]) ** 2)))
        if rms > MAX_FIT_RESIDUAL_PX or sol[0] <= 0:
            raise StudioError("organised cloud is not a pinhole depth image (give --intrinsics)",
                              file=path, field="fit residual",
                              expected=f"<= {MAX_FIT_RESIDUAL_PX} px", actual=f"{rms:.3g} px")
        out.append(sol)
    (fx, cx), (fy, cy) = out
    return Intrinsics(float(fx), float(fy), float(cx), float(cy))


def project(pts: np.ndarray, colors: np.ndarray | None, intr: Intrinsics,
            w: int, h: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Z-buffer an unorganised cloud into a (h, w) depth (metres) and colour image."""
    ok = np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0)
    p = pts[ok]
    u = np.rint(intr.fx * p[:, 0] / p[:, 2] + intr.cx).astype(np.int64)
    v = np.rint(intr.fy * p[:, 1] / p[:, 2] + intr.cy).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    u, v, z = u[inside], v[inside], p[inside, 2]
    flat = v * w + u
    depth = np.full(h * w, np.inf)
    np.minimum.at(depth, flat, z)
    color = None
    if colors is not None:
        c = colors[ok][inside]
        win = z == depth[flat]
        color = np.zeros((h * w, 3), np.uint8)
        color[flat[win]] = c[win]
        color = color.reshape(h, w, 3)
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(h, w).astype(np.float32), color


def _cloud_scene(path: Path, opts: ConvertOptions) -> Scene:
    """Read and convert one cloud file."""
    pts, colors = read_cloud(path)
    if opts.depth_unit_m is not None:
        pts = pts * opts.depth_unit_m
    size = organised_size(path, len(pts), opts.size)
    if size is not None:
        w, h = size
        if w * h != len(pts):
            raise StudioError("organised cloud size does not match its point count", file=path,
                              expected=f"{w}x{h} = {w * h} points", actual=f"{len(pts)} points")
        intr = opts.intrinsics or fit_intrinsics(pts, w, h, path)
        z = pts[:, 2].reshape(h, w)
        depth = np.where(np.isfinite(z) & (z > 0), z, 0.0).astype(np.float32)
        color = None if colors is None else colors.reshape(h, w, 3)
        how = "organised"
    else:
        if opts.intrinsics is None or opts.size is None:
            raise StudioError("unorganised cloud: give the camera to project it with",
                              file=path, field="--intrinsics", expected="fx,fy,cx,cy,width,height")
        intr, (w, h) = opts.intrinsics, opts.size
        depth, color = project(pts, colors, intr, w, h)
        how = "projected"
    if max(w, h) > MAX_SIDE_PX:
        raise StudioError("image size out of range", file=path, actual=f"{w}x{h}")
    check_depth(depth, file=path, field="z")
    meta = {"camera": "point cloud", "license": "", "source": path.name,
            "description": f"{how} {path.suffix.lstrip('.').upper()} cloud, {len(pts)} points"}
    return Scene(depth_m=depth, intrinsics=intr, color=color, meta=meta)


def open_cloud_source(path: Path, opts: ConvertOptions) -> SceneSource:
    """One scene from one PLY/PCD file (read when iterated)."""
    if not path.is_file():
        raise StudioError("not a file", file=path, expected="a .ply or .pcd file")
    name = path.stem
    return SceneSource("cloud", [name], lambda: iter([(name, _cloud_scene(path, opts))]), [])
