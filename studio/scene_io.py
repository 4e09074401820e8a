"""Scene I/O: read and write the scene folder format (README: Scene folders).

A scene folder holds ``scene.json`` and ``depth.png`` (uint16, metres = value * depth_scale_m,
0 = no measurement), and optionally ``color.png``, ``background_depth.png``, ``instances.png`` and
``quality_gt.png``. Arrays in memory are in SI units: depth in metres (float32, 0 = missing).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .errors import StudioError
from .fileio import atomic_write_bytes, read_json_object
from .params.spec import is_finite

__all__ = [
    "Intrinsics",
    "Scene",
    "load_scene",
    "save_scene",
    "validate_scene",
    "read_png",
    "is_scene_dir",
    "find_scenes",
    "SCENE_FORMAT",
    "SCENE_VERSION",
]

SCENE_FORMAT = "studio-scene"
SCENE_VERSION = 1
#: Largest image side accepted (pixels); larger files are refused rather than exhausting memory.
MAX_SIDE_PX = 8192
#: Largest file accepted for any image in a scene folder (bytes).
MAX_FILE_BYTES = 256 * 1024 * 1024
_DEPTH_SCALE_RANGE_M = (1e-6, 1e-2)  # 1 um .. 1 cm per unit: covers every sensor convention


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics in pixels (OpenCV convention: x right, y down, z forward)."""

    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix, float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, sx: float, sy: float | None = None) -> "Intrinsics":
        """Intrinsics of the image resized by (sx, sy) (pixel-centre convention)."""
        sy = sx if sy is None else sy
        return Intrinsics(
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def to_dict(self) -> dict[str, float]:
        """The ``intrinsics`` object of scene.json."""
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}


@dataclass
class Scene:
    """One RGB-D scene in memory. Shapes: depth (H, W); color (H, W, 3) RGB uint8."""

    depth_m: np.ndarray
    intrinsics: Intrinsics
    color: np.ndarray | None = None
    background_depth_m: np.ndarray | None = None
    instances: np.ndarray | None = None
    quality_gt: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """Image size (H, W) in pixels."""
        return (int(self.depth_m.shape[0]), int(self.depth_m.shape[1]))

    @property
    def name(self) -> str:
        """Folder name, or the ``name`` key of the metadata, or "scene"."""
        if self.path is not None:
            return self.path.name
        return str(self.meta.get("name", "scene"))

    @property
    def gray(self) -> np.ndarray | None:
        """Grayscale image (H, W) float32 in [0, 1], or None for depth-only scenes."""
        if self.color is None:
            return None
        return cv2.cvtColor(self.color, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0

    def resized(self, width: int, height: int) -> "Scene":
        """The scene resampled to (width, height): nearest for depth/ids, area for colour."""
        h, w = self.shape
        if (w, h) == (width, height):
            return self
        nearest = cv2.INTER_NEAREST

        def rs(a: np.ndarray | None, interp: int) -> np.ndarray | None:
            return None if a is None else cv2.resize(a, (width, height), interpolation=interp)

        return replace(
            self,
            depth_m=rs(self.depth_m, nearest),
            color=rs(self.color, cv2.INTER_AREA),
            background_depth_m=rs(self.background_depth_m, nearest),
            instances=rs(self.instances, nearest),
            quality_gt=rs(self.quality_gt, nearest),
            intrinsics=self.intrinsics.scaled(width / w, height / h),
        )


# ----------------------------------------------------------------------------------------------
# reading


def is_scene_dir(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` is a folder holding a scene.json."""
    return (Path(path) / "scene.json").is_file()


def find_scenes(paths: list[str | os.PathLike[str]] | str | os.PathLike[str], *,
                recursive: bool = False) -> list[Path]:
    """Scene folders named by ``paths``: each a scene folder or a folder of them (sorted).

    With ``recursive`` the folders of scenes are searched at any depth (e.g. ``DIR/simple/x``);
    a scene folder's own subfolders and hidden folders are not searched.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    found: list[Path] = []
    for p in map(Path, paths):
        if is_scene_dir(p):
            found.append(p)
        elif p.is_dir():
            found.extend(_scenes_below(p) if recursive else
                         sorted(q for q in p.iterdir() if is_scene_dir(q)))
        else:
            raise StudioError("not a scene folder or a folder of scenes", file=p)
    return found


def _scenes_below(root: Path) -> list[Path]:
    """Scene folders at any depth below ``root`` (sorted by path; symlinked folders not followed)."""
    found: list[Path] = []
    for here, dirs, _ in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        scenes = {d for d in dirs if is_scene_dir(Path(here) / d)}
        found.extend(Path(here) / d for d in scenes)
        dirs[:] = [d for d in dirs if d not in scenes]  # a scene folder is a leaf
    return sorted(found)


def _read_json(path: Path) -> dict[str, Any]:
    """Parse scene.json, turning every failure into a StudioError that names the file."""
    return read_json_object(path, 1024 * 1024, "a scene description")


def _finite_number(data: dict[str, Any], key: str, path: Path, prefix: str = "") -> float:
    """Fetch ``data[key]`` as a finite float or raise naming the field."""
    name = f"{prefix}{key}"
    if key not in data:
        raise StudioError("missing required key", file=path, field=name)
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudioError("must be a number", file=path, field=name, actual=value)
    if not is_finite(value):
        raise StudioError("must be finite", file=path, field=name, actual=value)
    return float(value)


def _parse_meta(data: dict[str, Any], path: Path) -> tuple[Intrinsics, float]:
    """Validate scene.json's required keys; return (intrinsics, depth_scale_m)."""
    fmt = data.get("format")
    if fmt is None:
        raise StudioError("missing required key", file=path, field="format",
                          expected=SCENE_FORMAT)
    if fmt != SCENE_FORMAT:
        raise StudioError("unknown format", file=path, field="format",
                          expected=SCENE_FORMAT, actual=fmt)
    version = data.get("version")
    if version is None:
        raise StudioError("missing required key", file=path, field="version",
                          expected=SCENE_VERSION)
    if version != SCENE_VERSION:
        raise StudioError("unsupported version", file=path, field="version",
                          expected=SCENE_VERSION, actual=version)
    intr = data.get("intrinsics")
    if intr is None:
        raise StudioError("missing required key", file=path, field="intrinsics")
    if not isinstance(intr, dict):
        raise StudioError("must be an object with fx, fy, cx, cy", file=path,
                          field="intrinsics", actual=intr)
    fx, fy, cx, cy = (_finite_number(intr, k, path, "intrinsics.") for k in ("fx", "fy", "cx", "cy"))
    _check_focal(fx, fy, path)
    scale = _finite_number(data, "depth_scale_m", path)
    lo, hi = _DEPTH_SCALE_RANGE_M
    if not lo <= scale <= hi:
        raise StudioError("unknown depth units", file=path, field="depth_scale_m",
                          expected=f"metres per unit in [{lo:g}, {hi:g}] (e.g. 0.001 for mm, 0.0001)",
                          actual=scale)
    return Intrinsics(fx, fy, cx, cy), scale


def _check_focal(fx: float, fy: float, path: Path | None) -> None:
    """Focal lengths must be plausible pixel values."""
    for key, value in (("fx", fx), ("fy", fy)):
        if not 1.0 <= value <= 1e5:
            raise StudioError("focal length out of range", file=path, field=f"intrinsics.{key}",
                              expected="1..100000 pixels", actual=value)


def _check_principal_point(intr: Intrinsics, w: int, h: int, path: Path | None) -> None:
    """The principal point must lie within (or near) the w x h image."""
    if not (-w <= intr.cx <= 2 * w and -h <= intr.cy <= 2 * h):
        raise StudioError("principal point far outside the image", file=path,
                          field="intrinsics.cx/cy", expected=f"within the {w}x{h} image",
                          actual=(intr.cx, intr.cy))


def read_png(path: Path, *, flags: int, max_side_px: int = MAX_SIDE_PX) -> np.ndarray:
    """Decode a PNG strictly: missing, empty, corrupt, truncated or oversized files raise.

    The size in the header is checked before decoding, so a small file that would expand to
    gigabytes (a decompression bomb) is refused without allocating it.
    """
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise StudioError(f"cannot read file: {exc.strerror}", file=path) from exc
    if size == 0:
        raise StudioError("file is empty", file=path)
    if size > MAX_FILE_BYTES:
        raise StudioError("file too large", file=path, expected=f"<= {MAX_FILE_BYTES} bytes",
                          actual=f"{size} bytes")
    raw = np.fromfile(str(path), dtype=np.uint8)
    if raw[:8].tobytes() != b"\x89PNG\r\n\x1a\n":
        raise StudioError("not a PNG file", file=path)
    if raw[12:16].tobytes() != b"IHDR":
        raise StudioError("corrupt PNG: no IHDR header chunk", file=path)
    # A PNG ends with an IEND chunk; a truncated file lacks it (OpenCV may decode it partially).
    if b"IEND" not in raw[-32:].tobytes():
        raise StudioError("truncated PNG (no IEND chunk)", file=path)
    width = int.from_bytes(raw[16:20].tobytes(), "big")
    height = int.from_bytes(raw[20:24].tobytes(), "big")
    if width > max_side_px or height > max_side_px or width == 0 or height == 0:
        raise StudioError("image size out of range", file=path,
                          expected=f"1..{max_side_px} pixels a side", actual=f"{width}x{height}")
    img = cv2.imdecode(raw, flags)
    if img is None:
        raise StudioError("corrupt PNG: cannot be decoded", file=path)
    return img


def _read_depth_png(path: Path, scale: float, shape: tuple[int, int] | None) -> np.ndarray:
    """Read a uint16 depth PNG and convert to metres (float32, 0 = missing)."""
    img = read_png(path, flags=cv2.IMREAD_UNCHANGED)
    if img.ndim != 2:
        raise StudioError("depth must be a single-channel image", file=path,
                          expected="1 channel", actual=f"{img.shape[2]} channels")
    if img.dtype != np.uint16:
        raise StudioError("depth must be 16-bit", file=path, expected="uint16", actual=str(img.dtype))
    if shape is not None and img.shape != shape:
        raise StudioError("size differs from depth.png", file=path,
                          expected=f"{shape[1]}x{shape[0]}", actual=f"{img.shape[1]}x{img.shape[0]}")
    return img.astype(np.float32) * np.float32(scale)


def color_to_rgb(img: np.ndarray, path: Path | None = None) -> np.ndarray:
    """An image as read by OpenCV (gray, BGR or BGRA; 8 or 16 bit) -> RGB uint8 (H, W, 3)."""
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise StudioError("colour must be 8- or 16-bit", file=path, actual=str(img.dtype))
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    if img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    raise StudioError("colour must have 1, 3 or 4 channels", file=path,
                      actual=f"{img.shape[2]} channels")


def _read_color_png(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """Read colour (RGB, gray, RGBA, 8 or 16 bit) as RGB uint8 of the depth's size."""
    img = color_to_rgb(read_png(path, flags=cv2.IMREAD_UNCHANGED), path)
    if img.shape[:2] != shape:
        raise StudioError("colour is not pixel-aligned with depth: sizes differ", file=path,
                          expected=f"{shape[1]}x{shape[0]} (depth.png)",
                          actual=f"{img.shape[1]}x{img.shape[0]}")
    return np.ascontiguousarray(img)


def _read_label_png(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """Read a single-channel 8/16-bit label image of the depth's size."""
    img = read_png(path, flags=cv2.IMREAD_UNCHANGED)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise StudioError("must be a single-channel 8- or 16-bit image", file=path,
                          actual=f"{img.dtype}, shape {img.shape}")
    if img.shape != shape:
        raise StudioError("size differs from depth.png", file=path,
                          expected=f"{shape[1]}x{shape[0]}", actual=f"{img.shape[1]}x{img.shape[0]}")
    return img


def _read_quality_png(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """Read ground-truth quality (uint16 0..65535 or uint8 0..255) as float32 in [0, 1]."""
    img = _read_label_png(path, shape)
    full = 65535.0 if img.dtype == np.uint16 else 255.0
    return img.astype(np.float32) / np.float32(full)


#: Scene array -> (file it is stored in, dtype kinds accepted, description, channels).
_ARRAYS = {
    "depth_m": ("depth.png", "f", "float metres (not raw sensor units)", None),
    "color": ("color.png", "u1", "uint8 RGB", 3),
    "background_depth_m": ("background_depth.png", "f", "float metres", None),
    "instances": ("instances.png", "ui", "integer ids", None),
    "quality_gt": ("quality_gt.png", "f", "float in [0, 1]", None),
}


def _check_array(scene: Scene, attr: str) -> None:
    """``scene.<attr>`` is None (optional arrays) or an array of the depth's size and a valid
    dtype; raise StudioError naming the array."""
    a = getattr(scene, attr)
    if a is None and attr != "depth_m":
        return
    fname, kinds, what, channels = _ARRAYS[attr]
    file = scene.path / fname if scene.path is not None else None
    field = f"Scene.{attr}"
    if not isinstance(a, np.ndarray):
        raise StudioError("must be a numpy array", file=file, field=field, expected=what,
                          actual=type(a).__name__)
    ok_dtype = a.dtype == np.uint8 if kinds == "u1" else a.dtype.kind in kinds
    if not ok_dtype:
        raise StudioError("wrong dtype", file=file, field=field, expected=what,
                          actual=str(a.dtype))
    if attr == "depth_m":
        if a.ndim != 2 or min(a.shape) < 1 or max(a.shape) > MAX_SIDE_PX:
            raise StudioError("depth must be a 2-D image (H, W)", file=file, field=field,
                              expected=f"1..{MAX_SIDE_PX} pixels a side", actual=f"shape {a.shape}")
        return
    want = scene.depth_m.shape + ((channels,) if channels else ())
    if a.shape != want:
        raise StudioError("not pixel-aligned with depth: shapes differ", file=file, field=field,
                          expected=f"shape {want}", actual=f"shape {a.shape}")


def validate_scene(scene: Scene) -> Scene:
    """Check a Scene built in memory as :func:`load_scene` checks files; return it unchanged.

    Depth (H, W) float metres (NaN, inf and 0 count as missing); colour (H, W, 3) uint8;
    background depth (H, W) float; instances (H, W) integer; quality_gt (H, W) float;
    intrinsics finite, with plausible focal lengths and principal point.
    """
    for attr in _ARRAYS:
        _check_array(scene, attr)
    meta = scene.path / "scene.json" if scene.path is not None else None
    intr = scene.intrinsics
    if not isinstance(intr, Intrinsics):
        raise StudioError("must be Intrinsics(fx, fy, cx, cy)", file=meta,
                          field="Scene.intrinsics", actual=type(intr).__name__)
    for key in ("fx", "fy", "cx", "cy"):
        value = getattr(intr, key)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                or not is_finite(value):
            raise StudioError("must be a finite number", file=meta, field=f"intrinsics.{key}",
                              actual=value)
    _check_focal(intr.fx, intr.fy, meta)
    h, w = scene.shape
    _check_principal_point(intr, w, h, meta)
    return scene


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Load a scene folder; raise StudioError naming the file and the problem on bad input."""
    root = Path(path)
    if not root.is_dir():
        raise StudioError("scene folder not found", file=root)
    meta_path = root / "scene.json"
    meta = _read_json(meta_path)
    intrinsics, scale = _parse_meta(meta, meta_path)
    depth_path = root / "depth.png"
    if not depth_path.is_file():
        raise StudioError("missing required file", file=depth_path)
    depth = _read_depth_png(depth_path, scale, None)
    h, w = depth.shape
    if not np.any(depth > 0):
        raise StudioError("depth has no valid measurement (all pixels are 0)", file=depth_path)
    _check_principal_point(intrinsics, w, h, meta_path)
    scene = Scene(depth_m=depth, intrinsics=intrinsics, meta=meta, path=root)
    optional = {
        "color.png": lambda p: _read_color_png(p, (h, w)),
        "background_depth.png": lambda p: _read_depth_png(p, scale, (h, w)),
        "instances.png": lambda p: _read_label_png(p, (h, w)).astype(np.int32),
        "quality_gt.png": lambda p: _read_quality_png(p, (h, w)),
    }
    attrs = {
        "color.png": "color",
        "background_depth.png": "background_depth_m",
        "instances.png": "instances",
        "quality_gt.png": "quality_gt",
    }
    for fname, reader in optional.items():
        p = root / fname
        if p.exists():
            setattr(scene, attrs[fname], reader(p))
    return scene


# ----------------------------------------------------------------------------------------------
# writing


def _encode_png(img: np.ndarray, path: Path) -> bytes:
    """Encode an array as PNG bytes."""
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise StudioError("cannot encode image", file=path)
    return buf.tobytes()


def _depth_to_u16(depth_m: np.ndarray, scale: float, path: Path) -> np.ndarray:
    """Metres -> uint16 units of ``scale``; NaN/inf/negative become 0 (no measurement)."""
    d = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0)
    units = np.rint(d / scale)
    if units.max(initial=0) > 65535:
        raise StudioError("depth exceeds the uint16 range at this depth_scale_m", file=path,
                          expected=f"<= {65535 * scale:.3f} m", actual=f"{float(d.max()):.3f} m")
    return units.astype(np.uint16)


def save_scene(scene: Scene, path: str | os.PathLike[str], *, depth_scale_m: float = 1e-4) -> Path:
    """Write ``scene`` as a scene folder at ``path`` (files written atomically); return the path."""
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    meta = dict(scene.meta)
    meta.update(
        {
            "format": SCENE_FORMAT,
            "version": SCENE_VERSION,
            "intrinsics": scene.intrinsics.to_dict(),
            "depth_scale_m": depth_scale_m,
        }
    )
    for key in ("camera", "description", "source", "license"):
        meta.setdefault(key, "")
    files: dict[str, np.ndarray] = {
        "depth.png": _depth_to_u16(scene.depth_m, depth_scale_m, root / "depth.png")
    }
    if scene.color is not None:
        files["color.png"] = cv2.cvtColor(np.ascontiguousarray(scene.color), cv2.COLOR_RGB2BGR)
    if scene.background_depth_m is not None:
        files["background_depth.png"] = _depth_to_u16(
            scene.background_depth_m, depth_scale_m, root / "background_depth.png"
        )
    if scene.instances is not None:
        if scene.instances.max(initial=0) > 65535 or scene.instances.min(initial=0) < 0:
            raise StudioError("instance ids must be in 0..65535", file=root / "instances.png")
        files["instances.png"] = scene.instances.astype(np.uint16)
    if scene.quality_gt is not None:
        q = np.clip(np.nan_to_num(scene.quality_gt, nan=0.0), 0.0, 1.0)
        files["quality_gt.png"] = np.rint(q * 65535.0).astype(np.uint16)
    for fname, img in files.items():
        atomic_write_bytes(root / fname, _encode_png(img, root / fname))
    atomic_write_bytes(root / "scene.json", (json.dumps(meta, indent=2) + "\n").encode())
    return root
