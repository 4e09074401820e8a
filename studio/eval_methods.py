"""The evaluation's method names (light: ``studio --help`` reads them without importing torch)."""

from __future__ import annotations

__all__ = ["METHODS", "UNCHECKED_METHODS"]

#: Method name -> description (what runs).
METHODS = {
    "ours": "multi-cup footprints of the library, clustering, quality source as chosen",
    "single-cup": "the same, restricted to the single-cup gripper",
    "analytic": "multi-cup footprints with the analytic Q (1 - S_Std on the foreground)",
    "top-k-pixels": "single cup, the k best O_Q pixels without clustering (Dex-Net / Zeng style)",
    "ours-no-penalty": "ours without the F_Std edge-wrapping penalty (edge_sigma = 0)",
}

#: Methods without a collision stage: run once, unchecked, whatever the collision modes.
UNCHECKED_METHODS = frozenset({"top-k-pixels"})
