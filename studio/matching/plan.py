"""Matching plan: parameters, the (footprint, yaw) channels, input checks, result maps."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..errors import StudioError
from ..footprints import Footprint, RasterCup, rasterise_cup
from ..params.stages import MatchParams

__all__ = ["MatchParams", "MatchResult", "Channel", "rotations_deg", "footprint_weights",
           "plan_channels"]


@dataclass(frozen=True, eq=False)
class Channel:
    """One (footprint, yaw) channel of the matching."""

    index: int
    footprint: int
    rotation: int
    yaw_deg: float
    cups: tuple[RasterCup, ...]
    weight: float
    duplicate_of: int | None
    """Index of an earlier channel of the same footprint with identical rasterisation."""

    @property
    def area_px(self) -> int:
        """Contact pixels of the footprint at this yaw."""
        return sum(c.area_px for c in self.cups)

    @property
    def key(self) -> tuple:
        """Identity of the rasterised footprint (equal keys give equal channels)."""
        return tuple(sorted((c.key, c.dy, c.dx) for c in self.cups))


@dataclass
class MatchResult:
    """Matching output maps (H, W) and the channel table that decodes them."""

    o_q: np.ndarray
    """Best score per pixel (float32, 0..1)."""
    o_type: np.ndarray
    """Index of the best footprint per pixel (int16)."""
    o_rot: np.ndarray
    """Rotation index of the best channel per pixel (int16); yaw = yaws_deg[o_type][o_rot]."""
    footprints: list[Footprint]
    channels: list[Channel]
    params: MatchParams
    timings_ms: dict[str, float] = field(default_factory=dict)
    backend: str = ""

    def yaw_deg_at(self, v: int, u: int) -> float:
        """Yaw (degrees) of the best channel at pixel (v, u)."""
        return self.channel_at(v, u).yaw_deg

    def channel_at(self, v: int, u: int) -> Channel:
        """The best channel at pixel (v, u)."""
        f, r = int(self.o_type[v, u]), int(self.o_rot[v, u])
        return self._table[(f, r)]

    @functools.cached_property
    def _table(self) -> dict[tuple[int, int], Channel]:
        """(footprint, rotation) -> channel, built once (a grasp asks for one per candidate)."""
        return {(c.footprint, c.rotation): c for c in self.channels}


def rotations_deg(symmetry_deg: float, step_deg: float) -> np.ndarray:
    """Yaws searched for a gripper: k * step for k = 0.. while < symmetry_deg (degrees)."""
    n = max(1, int(math.ceil(symmetry_deg / step_deg - 1e-9)))
    return np.arange(n, dtype=np.float64) * step_deg


def footprint_weights(footprints: Sequence[Footprint], preference: float) -> np.ndarray:
    """Preference weight per footprint: (area / largest area)^preference, in (0, 1]."""
    areas = np.array([f.area_mm2 for f in footprints], np.float64)
    return (areas / areas.max()) ** preference


def plan_channels(footprints: Sequence[Footprint], params: MatchParams,
                  shape: tuple[int, int] | None = None) -> list[Channel]:
    """All (footprint, yaw) channels, footprint-major, with rasterised cups and duplicates marked.

    With the image ``shape`` (H, W), a footprint larger than the image is refused at its first
    channel, before the masks of all its yaws are built.
    """
    params.validate()
    params.scale  # noqa: B018 - StudioError while the scale is still automatic (None)
    if not footprints:
        raise StudioError("no footprints to match", field="footprints")
    weights = footprint_weights(footprints, params.footprint_preference)
    channels: list[Channel] = []
    for fi, fp in enumerate(footprints):
        seen: dict[tuple, int] = {}
        for ri, yaw in enumerate(rotations_deg(fp.gripper.symmetry_deg, params.rotation_step_deg)):
            cups = tuple(rasterise_cup(c, params.scale, math.radians(yaw)) for c in fp.cups)
            ch = Channel(len(channels), fi, ri, float(yaw), cups, float(weights[fi]), None)
            if shape is not None:
                _check_reach([ch], shape)
            dup = seen.get(ch.key)
            if dup is not None:
                ch = Channel(ch.index, fi, ri, float(yaw), cups, ch.weight, dup)
            else:
                seen[ch.key] = ch.index
            channels.append(ch)
    return channels


def _reach_px(channels: Sequence[Channel]) -> int:
    """Largest offset of any contact pixel from the tool origin over all channels (pixels)."""
    return max(max(abs(c.dy) + c.half[0], abs(c.dx) + c.half[1]) for ch in channels for c in ch.cups)


def _check_reach(channels: Sequence[Channel], shape: tuple[int, int]) -> int:
    """Footprint reach in pixels; refuse footprints larger than the image at this scale."""
    reach = _reach_px(channels)
    if 2 * reach + 1 > 2 * max(shape):
        raise StudioError("footprint larger than the image at this scale (check px_per_mm)",
                          field="px_per_mm", expected=f"footprint <= {2 * max(shape)} px across",
                          actual=f"{2 * reach + 1} px")
    return reach


def _plan(quality: np.ndarray, normals: np.ndarray, footprints: Sequence[Footprint],
          params: MatchParams) -> tuple[np.ndarray, np.ndarray, list[Channel], int]:
    """Both paths' first step: checked float32 Q and N, the channels, their reach (pixels)."""
    q, n = _check_inputs(quality, normals)
    channels = plan_channels(footprints, params, q.shape)
    return q, n, channels, _check_reach(channels, q.shape)


def _check_inputs(quality: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate shapes and values: Q (H, W) in [0, 1], N (H, W, 3) finite."""
    q = np.asarray(quality, dtype=np.float32)
    n = np.asarray(normals, dtype=np.float32)
    if q.ndim != 2:
        raise StudioError("quality map must be (H, W)", field="quality", actual=f"shape {q.shape}")
    if n.shape != (*q.shape, 3):
        raise StudioError("normals must be (H, W, 3) like the quality map", field="normals",
                          expected=(*q.shape, 3), actual=n.shape)
    if not _all_finite(q):
        raise StudioError("quality map contains NaN or inf", field="quality")
    if not _all_finite(n):
        raise StudioError("normals contain NaN or inf", field="normals")
    return np.clip(q, 0.0, 1.0), n


def _all_finite(a: np.ndarray) -> bool:
    """No NaN or inf in ``a``: its min and max are finite (NaN propagates; no temporary)."""
    return a.size == 0 or bool(np.isfinite(a.min()) and np.isfinite(a.max()))


def _decode(best: np.ndarray, arg: np.ndarray, channels: Sequence[Channel]):
    """Channel index map -> (O_Q, O_Type, O_Rot)."""
    f_of = np.array([c.footprint for c in channels], np.int16)
    r_of = np.array([c.rotation for c in channels], np.int16)
    return np.maximum(best, 0.0).astype(np.float32), f_of[arg], r_of[arg]
