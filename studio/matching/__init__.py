"""Footprint matching (paper Sec. V-A), exact and fast.

For every footprint f (a gripper with one activation group) and yaw r, with the footprint
kernel F normalised to sum 1 (the sum of its rasterised cup masks, divided by their area):

    A      = F * Q                        mean grasp quality under the contact area
    M      = F * N                        mean normal (3 channels)
    F_Std  = sqrt(max(0, 1 - |M|^2))      spread of the normals under the footprint
    score  = w_f * A * g(F_Std),   g(s) = 1 / (1 + (s / edge_sigma)^2)

``*`` is correlation (the footprint centred on the pixel), pixels outside the image count as
Q = 0 and N = 0 (unknown surface: they lower A and raise F_Std). g is the bounded, decreasing
edge-wrapping penalty that replaces the paper's 1 / F_Std (which diverges on a plane): g = 1 on
a plane, 1/2 at F_Std = edge_sigma. w_f = (area_f / max_f area_f)^footprint_preference makes
larger footprints win where they fit fully. In per-cup mode A is the minimum over the active
cups of the mean quality under each cup (one leaking cup loses a shared vacuum line).

O_Q = max over all channels, O_Type / O_Rot = the argmax (ties go to the lowest channel index,
channels ordered footprint-major). The fast path never materialises the channels: each cup
shape is correlated once with (Q, N), each channel is a sum of shifted copies of those maps,
and a fused kernel (the native C kernel, else ``torch.compile`` or eager torch; see
:mod:`studio.matching.kernels`) keeps a running max/argmax. :func:`match_reference`
builds the full kernel of every channel and correlates it by FFT in float64.
"""

from __future__ import annotations

from .fast import match_footprints
from .kernels import BACKENDS, backend_override, match_backend, quick_backend, set_long_running
from .plan import Channel, MatchParams, MatchResult, footprint_weights, plan_channels, rotations_deg
from .reference import match_reference
from .terms import CupTerms, ScoreTerms, score_terms

__all__ = [
    "MatchParams",
    "MatchResult",
    "Channel",
    "rotations_deg",
    "footprint_weights",
    "plan_channels",
    "match_footprints",
    "match_reference",
    "CupTerms",
    "ScoreTerms",
    "score_terms",
    "match_backend",
    "backend_override",
    "quick_backend",
    "set_long_running",
    "BACKENDS",
]
