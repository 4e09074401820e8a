"""Parameters of the automatic training labels (paper Eq. 1), declared like the stages' ones.

:mod:`studio.quality.labels` re-exports :class:`LabelParams`; it lives here so that ``studio
label`` builds its flags without importing numpy or cv2.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import StudioError
from .spec import Params, param

__all__ = ["LabelParams"]


@dataclass(frozen=True)
class LabelParams(Params):
    """Parameters of the automatic labels (Eq. 1)."""

    w_std: float = param(0.5, "weight of L_Std = 1 - S_Std (the paper uses equal weights)",
                         lo=0.0, hi=1e3)
    w_dist: float = param(0.5, "weight of L_Dist, the closeness to the cluster centre",
                          lo=0.0, hi=1e3)
    graspable_l_std: float = param(0.5, "pixels with L_Std at or above this are graspable surface "
                                        "and get clustered", lo=0.0, hi=1.0, flag="--graspable")
    min_cluster_px: int = param(4, "clusters smaller than this (pixels) get no L_Dist",
                                lo=0, hi=10**7, unit="px")
    background_threshold_m: float = param(
        0.015, "background subtraction: object pixels are this much nearer than the empty bin "
               "(metres)", lo=0.0, hi=1.0, unit="m")
    background_margin_px: int = param(3, "background subtraction: min-filter radius of the "
                                         "empty-bin depth (pixels)", lo=0, hi=100, unit="px")
    depth_step_mm: float = param(4.0, "without instances, clusters are cut where neighbouring "
                                      "depths differ by more (mm)", above=0.0, hi=1000.0, unit="mm")
    exclude_occluded: bool = param(True, "with instances: objects partly under a neighbour are not "
                                         "pickable (M = 0 on them); beyond the paper, see "
                                         "studio.quality.labels.occluded_instances")
    occlusion_truth: str = param(
        "scene", "with exclude_occluded: 'scene' takes each instance's 'buried' flag from "
                 "scene.json 'objects' where every instance has one (synthetic scenes: the "
                 "generator's physical record), else the border rule; 'border' always uses the "
                 "border rule", choices=("scene", "border"))
    occlusion_step_mm: float = param(5.0, "a neighbouring instance this much nearer across the "
                                          "mask border lies on top (mm)",
                                     above=0.0, hi=1000.0, unit="mm")
    occluded_border_fraction: float = param(0.03, "an object is occluded when more than this "
                                                  "fraction of its border pixels has one",
                                            lo=0.0, hi=1.0)
    max_unmeasured_fraction: float = param(
        0.3, "with instances: objects with more unmeasured pixels than this (transparent, black) "
             "are not pickable; 1 disables the test. Beyond the paper", lo=0.0, hi=1.0)

    truth_weight: float = param(
        0.0, "weight w of the synthetic ground truth (quality_gt.png, from exact geometry) in "
             "the label: L = max(L_Eq1, w * GT) on M; 0 = the paper's automatic labels. Beyond "
             "the paper: the truth does not see the sensor's noise, so where noise hid a flat "
             "surface from S_Std the network still learns it as flat", lo=0.0, hi=1.0)

    def check(self) -> None:
        """The two label weights must not both be zero."""
        if self.w_std + self.w_dist <= 0:
            raise StudioError("label weights must not both be zero", field="w_std/w_dist",
                              actual=(self.w_std, self.w_dist))
