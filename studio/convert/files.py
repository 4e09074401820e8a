"""Image files of dataset layouts -> arrays: depth PNGs in the dataset's units, colour PNG/JPEG
as RGB, label PNGs; each checked against the depth's size, errors naming the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import StudioError
from ..scene_io import MAX_FILE_BYTES, color_to_rgb, read_png
from .common import check_depth, to_metres

__all__ = ["read_depth_file", "read_color_file", "read_label_file", "first_existing"]


def _wxh(shape: tuple[int, ...]) -> str:
    """'W x H' of an array shape (h, w[, c])."""
    return f"{shape[1]}x{shape[0]}"


def _read_any(path: Path) -> np.ndarray:
    """A PNG (strictly checked) or JPEG/TIFF image, unchanged (BGR order for colour)."""
    if not path.is_file():
        raise StudioError("missing file", file=path)
    if path.suffix.lower() == ".png":
        return read_png(path, flags=cv2.IMREAD_UNCHANGED)
    if path.stat().st_size > MAX_FILE_BYTES:
        raise StudioError("file too large", file=path, expected=f"<= {MAX_FILE_BYTES} bytes")
    img = cv2.imdecode(np.fromfile(str(path), np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise StudioError("cannot decode image", file=path)
    return img


def read_depth_file(path: Path, unit_m: float, shape: tuple[int, int] | None = None,
                    *, check: bool = True) -> np.ndarray:
    """A single-channel 16-bit (or float) depth image -> float32 metres (0 = none)."""
    img = _read_any(path)
    if img.ndim != 2:
        raise StudioError("depth must be a single-channel image", file=path,
                          actual=f"{img.shape[2]} channels")
    if img.dtype == np.uint8:
        raise StudioError("depth must be 16-bit or float, not 8-bit", file=path,
                          expected="uint16", actual="uint8")
    if shape is not None and img.shape != shape:
        raise StudioError("size differs from the depth image", file=path,
                          expected=_wxh(shape), actual=_wxh(img.shape))
    depth = to_metres(img, unit_m)
    return check_depth(depth, file=path) if check else depth


def read_color_file(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """A colour or gray image -> RGB uint8 of the depth's (h, w)."""
    img = color_to_rgb(_read_any(path), path)
    if img.shape[:2] != shape:
        raise StudioError("colour is not pixel-aligned with depth: sizes differ", file=path,
                          expected=_wxh(shape), actual=_wxh(img.shape))
    return np.ascontiguousarray(img)


def read_label_file(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """A single-channel 8/16-bit label or mask image of the depth's (h, w), as int32."""
    img = _read_any(path)
    if img.ndim == 3:
        img = img[..., 0]
    if img.dtype not in (np.uint8, np.uint16) or img.shape != shape:
        raise StudioError("must be an 8/16-bit image of the depth's size", file=path,
                          expected=_wxh(shape), actual=f"{img.dtype} {_wxh(img.shape)}")
    return img.astype(np.int32)


def first_existing(*paths: Path) -> Path | None:
    """The first of ``paths`` that is a file, or None."""
    return next((p for p in paths if p.is_file()), None)
