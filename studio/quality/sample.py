"""One labelled training scene (:class:`Sample`), below the dataset and its on-disk cache."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import StudioError

__all__ = ["Sample"]


@dataclass
class Sample:
    """One labelled scene: input I (3, H, W), label L (H, W), object mask M (H, W), float16/bool;
    optionally the pixels that count in the loss (H, W) bool (None = all)."""

    name: str
    image: np.ndarray
    label: np.ndarray
    mask: np.ndarray
    px_per_mm: float
    has_color: bool
    loss_mask: np.ndarray | None = None

    def __post_init__(self) -> None:
        h, w = self.label.shape
        if self.image.shape != (3, h, w) or self.mask.shape != (h, w) or (
                self.loss_mask is not None and self.loss_mask.shape != (h, w)):
            raise StudioError("sample arrays disagree in shape", field=self.name,
                              expected=f"(3, {h}, {w}), ({h}, {w})",
                              actual=(self.image.shape, self.mask.shape,
                                      None if self.loss_mask is None else self.loss_mask.shape))
