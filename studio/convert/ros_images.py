"""ROS image messages -> arrays: ``sensor_msgs/Image`` (depth and colour encodings),
``sensor_msgs/CompressedImage`` (png/jpeg, and compressed_depth_image_transport's
``compressedDepth``) and ``sensor_msgs/CameraInfo`` (ROS 1 ``K`` or ROS 2 ``k``).

Depth comes back in metres (float32, 0 = none): 16UC1 / mono16 in millimetres (REP 118), 32FC1
in metres; ``unit_m`` overrides the integer unit. Colour comes back as RGB uint8.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ..errors import StudioError
from ..scene_io import Intrinsics

__all__ = ["DEPTH_ENCODINGS", "COLOR_ENCODINGS", "image_kind", "decode_depth", "decode_color",
           "CameraModel", "camera_model", "fit_to_image", "stamp_ns"]

#: encoding -> (dtype, channels); depth encodings are single-channel.
DEPTH_ENCODINGS = {"16uc1": ("u2", 1), "mono16": ("u2", 1), "32fc1": ("f4", 1),
                   "64fc1": ("f8", 1)}
#: encoding -> (dtype, channels, OpenCV conversion to RGB or None).
COLOR_ENCODINGS = {
    "rgb8": ("u1", 3, None), "bgr8": ("u1", 3, cv2.COLOR_BGR2RGB),
    "rgba8": ("u1", 4, cv2.COLOR_RGBA2RGB), "bgra8": ("u1", 4, cv2.COLOR_BGRA2RGB),
    "mono8": ("u1", 1, cv2.COLOR_GRAY2RGB), "8uc1": ("u1", 1, cv2.COLOR_GRAY2RGB),
    "8uc3": ("u1", 3, cv2.COLOR_BGR2RGB), "8uc4": ("u1", 4, cv2.COLOR_BGRA2RGB),
    "rgb16": ("u2", 3, None), "bgr16": ("u2", 3, cv2.COLOR_BGR2RGB),
}
_PNG = b"\x89PNG\r\n\x1a\n"


def stamp_ns(msg: Any) -> int:
    """The header stamp of a message in nanoseconds (0 if it has none)."""
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return 0
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", 0))


def _raw_array(msg: Any, dtype: str, channels: int, where: str) -> np.ndarray:
    """The pixels of a sensor_msgs/Image as (H, W[, C]), honouring ``step`` and endianness."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row = w * channels * dt.itemsize
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h <= 0 or w <= 0:
        raise StudioError("image has no pixels", field=where, actual=f"{w}x{h}")
    step = step or row
    if step < row or data.size < step * (h - 1) + row:
        raise StudioError("image data shorter than height x step", field=where,
                          expected=f"{h} rows of {row} bytes (step {step})",
                          actual=f"{data.size} bytes")
    if data.size < step * h:
        data = np.concatenate([data, np.zeros(step * h - data.size, np.uint8)])
    rows = data[: step * h].reshape(h, step)[:, :row]
    arr = np.ascontiguousarray(rows).view(dt).reshape((h, w, channels) if channels > 1 else (h, w))
    return arr.astype(dt.newbyteorder("="), copy=False)


def _decode_compressed(msg: Any, where: str) -> tuple[np.ndarray, str]:
    """A CompressedImage's pixels (as OpenCV decodes them) and its lower-case format string."""
    fmt = str(getattr(msg, "format", "")).lower()
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1).tobytes()
    at = data.find(_PNG, 0, 64) if "compresseddepth" in fmt else 0
    payload = data[at:] if at > 0 else data
    img = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise StudioError("compressed image cannot be decoded", field=where,
                          expected="png or jpeg data", actual=f"format {fmt!r}")
    if "compresseddepth" in fmt and "32fc1" in fmt:
        if at < 12:
            raise StudioError("compressedDepth 32FC1 without its quantisation header",
                              field=where)
        _, qa, qb = struct.unpack("<iff", data[at - 12:at])
        v = img.astype(np.float32)
        img = np.where(v > 0, qa / np.maximum(v - qb, 1e-6), 0.0).astype(np.float32)
    return img, fmt


def image_kind(msg: Any, compressed: bool) -> str:
    """"depth", "color" or "other" for the first message of an image topic."""
    if not compressed:
        enc = str(msg.encoding).lower()
        return "depth" if enc in DEPTH_ENCODINGS else "color" if enc in COLOR_ENCODINGS else "other"
    fmt = str(getattr(msg, "format", "")).lower()
    if "compresseddepth" in fmt or "16uc1" in fmt or "32fc1" in fmt or "mono16" in fmt:
        return "depth"
    try:
        img, _ = _decode_compressed(msg, "")
    except StudioError:
        return "other"
    return "depth" if img.dtype != np.uint8 and img.ndim == 2 else "color"


def decode_depth(msg: Any, compressed: bool, where: str, unit_m: float | None) -> np.ndarray:
    """A depth image message -> float32 metres (0 = none); ``where`` names the topic."""
    if compressed:
        img, fmt = _decode_compressed(msg, where)
        if img.ndim != 2 or img.dtype == np.uint8:
            raise StudioError("not a depth image: expected 16-bit or float single-channel",
                              field=where, actual=f"format {fmt!r}, {img.dtype} {img.shape}")
        scale = 1.0 if img.dtype.kind == "f" else 1e-3
    else:
        enc = str(msg.encoding).lower()
        if enc not in DEPTH_ENCODINGS:
            raise StudioError("not a depth encoding", field=f"{where}.encoding",
                              expected="16UC1 (mm), mono16 (mm) or 32FC1 (m)", actual=msg.encoding)
        dtype, ch = DEPTH_ENCODINGS[enc]
        img = _raw_array(msg, dtype, ch, where)
        scale = 1.0 if dtype.startswith("f") else 1e-3
    if unit_m is not None:
        scale = unit_m
    d = img.astype(np.float32) * np.float32(scale)
    return np.where(np.isfinite(d) & (d > 0), d, np.float32(0)).astype(np.float32)


def decode_color(msg: Any, compressed: bool, where: str) -> np.ndarray:
    """A colour image message -> RGB uint8 (H, W, 3); ``where`` names the topic."""
    if compressed:
        img, fmt = _decode_compressed(msg, where)
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        if img.ndim == 2:
            return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
    enc = str(msg.encoding).lower()
    if enc not in COLOR_ENCODINGS:
        raise StudioError("not a colour encoding", field=f"{where}.encoding",
                          expected=", ".join(k for k in COLOR_ENCODINGS if not k.startswith("8u")),
                          actual=msg.encoding)
    dtype, ch, conv = COLOR_ENCODINGS[enc]
    img = _raw_array(msg, dtype, ch, where)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    return np.ascontiguousarray(img if conv is None else cv2.cvtColor(img, conv))


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of a CameraInfo, the image size it was calibrated at (w, h; 0 = unknown),
    and whether it carries lens distortion."""

    intrinsics: Intrinsics
    size: tuple[int, int]
    distorted: bool


def _field(msg: Any, *names: str) -> Any:
    """The first of ``names`` that ``msg`` has (ROS 1 ``K`` vs ROS 2 ``k``)."""
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    return None


def camera_model(msg: Any, where: str) -> CameraModel:
    """A sensor_msgs/CameraInfo -> CameraModel; an all-zero K falls back to P, else raises."""
    K = np.asarray(_field(msg, "k", "K"), dtype=np.float64).reshape(-1)
    if K.size < 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        P = np.asarray(_field(msg, "p", "P"), dtype=np.float64).reshape(-1)
        if P.size == 12 and np.all(np.isfinite(P)) and P[0] > 0 and P[5] > 0:
            K = np.array([P[0], 0, P[2], 0, P[5], P[6], 0, 0, 1])
        else:
            raise StudioError("CameraInfo is not calibrated (K and P are zero)",
                              field=f"{where}.k", actual=K.round(3).tolist())
    bx = int(_field(msg, "binning_x") or 0) or 1
    by = int(_field(msg, "binning_y") or 0) or 1
    intr = Intrinsics(K[0] / bx, K[4] / by, (K[2] + 0.5) / bx - 0.5, (K[5] + 0.5) / by - 0.5)
    D = np.asarray(_field(msg, "d", "D") if _field(msg, "d", "D") is not None else [])
    size = (int(msg.width) // bx, int(msg.height) // by)
    return CameraModel(intr, size, bool(D.size and np.any(np.abs(D) > 1e-9)))


def fit_to_image(model: CameraModel, w: int, h: int, where: str) -> Intrinsics:
    """The CameraInfo's intrinsics for a w x h image: scaled if it was calibrated at another
    size with the same aspect ratio; a different aspect ratio raises naming the topic."""
    cw, ch = model.size
    if (cw, ch) in ((0, 0), (w, h)):
        return model.intrinsics
    if abs(cw * h - ch * w) > max(cw, ch):
        raise StudioError("CameraInfo size does not match the depth image", field=where,
                          expected=f"{w}x{h} (the depth image)", actual=f"{cw}x{ch}")
    return model.intrinsics.scaled(w / cw, h / ch)
