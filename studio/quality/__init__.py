"""Grasp quality Q (paper Sec. IV): the pixel-wise, gripper-agnostic suction graspability map.

Two sources share one interface, ``predict(inputs) -> Q (H, W) float32 in [0, 1]``:

- :mod:`studio.quality.analytic`: Q = (1 - S_Std) on the foreground (no training needed);
- :mod:`studio.quality.network`: the U-Net / ResNet-34 of the paper (when a checkpoint exists).

:func:`get_quality_source` picks one by name ("auto" = network if a checkpoint is found).
"""

from __future__ import annotations

from .base import QualityInputs, QualitySource, get_quality_source, available_sources

__all__ = ["QualityInputs", "QualitySource", "get_quality_source", "available_sources"]
