"""The quality-source interface: what a source gets (:class:`QualityInputs`) and does."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..geometry import Geometry
from ..preprocessing import Preprocessed
from ..scene_io import Scene
from ..workspace.model import Plane

__all__ = ["QualityInputs", "QualitySource"]


@dataclass(frozen=True)
class QualityInputs:
    """Everything a quality source may use, computed once per scene. Shapes (H, W[, 3])."""

    scene: Scene
    prep: Preprocessed
    geometry: Geometry
    workspace_mask: np.ndarray | None = None
    """Pixels inside the workspace and off the support surface (bool), if one is known."""
    support_plane: Plane | None = None
    """The workspace's support plane (camera frame), if one is known."""

    @property
    def gray(self) -> np.ndarray | None:
        """Grayscale image in [0, 1], or None for depth-only scenes."""
        return self.scene.gray


@runtime_checkable
class QualitySource(Protocol):
    """Anything that maps a scene's inputs to a pixel-wise grasp quality Q in [0, 1]."""

    name: str

    def predict(self, inputs: QualityInputs) -> np.ndarray:
        """Q (H, W) float32 in [0, 1]."""
        ...
