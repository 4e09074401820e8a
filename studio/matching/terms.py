"""Inspection: every term of one channel's score at one pixel, by the matching's formula."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..footprints import Footprint, place_cups
from .plan import MatchParams

__all__ = ["CupTerms", "ScoreTerms", "score_terms"]


@dataclass(frozen=True)
class CupTerms:
    """The quality under one cup of a footprint placed at a pixel."""

    id: str
    pixel: tuple[int, int]
    """(u, v) of the cup centre."""
    radius_px: int
    quality: float
    """Mean Q under the cup (pixels outside the image count as 0)."""
    inside: float
    """Share of the cup's contact pixels inside the image (0..1)."""


@dataclass(frozen=True)
class ScoreTerms:
    """Every term of the score of one footprint at one yaw and pixel (matching's formula)."""

    weight: float
    """Footprint preference w_f."""
    mean_quality: float
    """Mean Q under all active cups."""
    a: float
    """A: the mean quality, or in per-cup mode the worst cup's mean quality."""
    f_std: float
    """Spread of the normals under the footprint, sqrt(1 - |mean normal|^2) (0..1)."""
    penalty: float
    """Edge-wrapping penalty g(F_Std) (0..1]."""
    mean_normal: tuple[float, float, float]
    """Mean of the normals under the footprint (camera frame, not normalised)."""
    cups: tuple[CupTerms, ...]

    @property
    def score(self) -> float:
        """O_Q of this channel: w_f * A * g(F_Std)."""
        return self.weight * self.a * self.penalty

    @property
    def score_no_penalty(self) -> float:
        """The score without the edge-wrapping penalty: w_f * A."""
        return self.weight * self.a

    def to_dict(self) -> dict[str, float]:
        """The scalar terms, JSON-ready."""
        return {"weight": self.weight, "a": self.a, "mean_quality": self.mean_quality,
                "f_std": self.f_std, "penalty": self.penalty}


def score_terms(
    quality: np.ndarray, normals: np.ndarray, footprint: Footprint, params: MatchParams,
    yaw_deg: float, v: int, u: int, weight: float = 1.0,
) -> ScoreTerms:
    """Every term of the score of ``footprint`` at ``yaw_deg`` and pixel (v, u), by the matching's
    own formula (pixels outside the image count as Q = 0, N = 0)."""
    placed = place_cups(footprint.cups, params.scale, yaw_deg, v, u, quality.shape)
    cups = []
    q_sum, n_sum, area = 0.0, np.zeros(3), 0
    for pc in placed:
        qv = float(quality[pc.rows, pc.cols].sum())
        n_sum += normals[pc.rows, pc.cols].sum(0).astype(np.float64)
        cups.append(CupTerms(pc.cup.id, pc.centre, pc.radius_px, qv / pc.area_px, pc.inside))
        q_sum += qv
        area += pc.area_px
    mean_q = q_sum / area
    a = min(c.quality for c in cups) if params.per_cup else mean_q
    m = n_sum / area
    f_std = math.sqrt(max(0.0, 1.0 - float(m @ m)))
    g = 1.0 / (1.0 + f_std * f_std * params.inv_sigma2)
    return ScoreTerms(float(weight), mean_q, a, f_std, g, (float(m[0]), float(m[1]), float(m[2])),
                      tuple(cups))
