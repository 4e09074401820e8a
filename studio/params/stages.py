"""Parameters of the detection stages, each field declared once (:func:`~.spec.param`).

The stage modules re-export their class (``studio.geometry.GeometryParams`` ...); they live
here so that the CLI can build its flags without importing numpy, cv2 or torch.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import StudioError
from .spec import Params, param

__all__ = ["CUP_HEIGHT_MM", "PreprocessParams", "GeometryParams", "MatchParams", "PoseParams",
           "WorkspaceParams", "EstimateParams", "CollisionParams"]

#: Cup length from the flange to the contact (mm), as drawn in the dashboard.
CUP_HEIGHT_MM = 20.0


@dataclass(frozen=True)
class PreprocessParams(Params):
    """Parameters of depth pre-processing."""

    min_depth_m: float = param(0.05, "depths nearer than this are sensor artefacts (metres)",
                               lo=0.0, hi=100.0, unit="m")
    max_depth_m: float = param(10.0, "depths farther than this are spikes (metres)",
                               above=0.0, hi=1000.0, unit="m")
    max_depth_over_median: float = param(
        3.0, "depths above this multiple of the median valid depth are spikes", lo=1.0, hi=1000.0)
    outlier_window_px: int = param(5, "side of the median window that finds outlier pixels "
                                      "(pixels)", choices=(3, 5), unit="px")
    outlier_abs_m: float = param(0.015, "a pixel farther than this from its neighbourhood median "
                                        "is an outlier (metres) ...", lo=0.0, hi=10.0, unit="m")
    outlier_rel: float = param(0.02, "... or farther than this fraction of its depth, whichever "
                                     "is larger", lo=0.0, hi=10.0)
    large_hole_px: int = param(
        3, "holes that survive an opening with a disc of this radius are 'large' (pixels): their "
           "filled depth is an interpolation, not a measurement, and gets no grasp quality",
        lo=0, hi=100, unit="px")

    def check(self) -> None:
        """The depth range must not be empty."""
        if self.min_depth_m >= self.max_depth_m:
            raise StudioError("must be below max_depth_m", field="min_depth_m",
                              expected=f"< {self.max_depth_m:g} m", actual=self.min_depth_m)


@dataclass(frozen=True)
class GeometryParams(Params):
    """Scales of normal estimation, in mm on the surface at the working depth."""

    smooth_mm: float = param(1.5, "Gaussian sigma of the depth smoothing before differentiation "
                                  "(mm; 0 = none)", lo=0.0, hi=50.0, unit="mm")
    normal_step_mm: float = param(2.5, "half baseline of the central differences that give the "
                                       "tangents (mm)", above=0.0, hi=100.0, unit="mm")
    std_window_mm: float = param(8.0, "side of the square neighbourhood over which S_Std is taken "
                                      "(mm)", above=0.0, hi=500.0, unit="mm")
    std_saturation: float = param(0.5, "spread of normals that maps to S_Std = 1; S_Std = min(1, "
                                       "spread / this)", above=0.0, hi=1.0)
    adapt_to_noise: bool = param(True, "widen the smoothing, tangent baseline and S_Std window "
                                       "with the measured depth noise (1x, 2x, 3x its robust "
                                       "sigma), so that a noisy camera's flat surfaces keep a "
                                       "low S_Std", flag="--fixed-geometry-scales")


#: Smallest edge_sigma other than 0 (off).
MIN_EDGE_SIGMA = 1e-4


@dataclass(frozen=True)
class MatchParams(Params):
    """Parameters of footprint matching."""

    px_per_mm: float | None = param(
        None, "footprint scale override (pixels per mm at the captured resolution); unset = "
              "f / median depth of the graspable pixels, each grasp then scored at its own "
              "depth", lo=0.01, hi=100.0, unit="px/mm", flag="--px-per-mm")
    rotation_step_deg: float = param(
        5.0, "yaw resolution of the footprint search (degrees); yaws 0, step, ... below the "
             "gripper's symmetry are searched", lo=0.1, hi=360.0, unit="deg",
        flag="--rotation-step")
    edge_sigma: float = param(0.15, "F_Std at which the edge-wrapping penalty halves a score; 0 "
                                    "disables the penalty", lo=0.0, hi=100.0)
    footprint_preference: float = param(
        0.1, "exponent gamma of the weight (area / largest area)^gamma: larger footprints win "
             "ties (0 = no preference)", lo=0.0, hi=10.0, flag="--preference")
    per_cup: bool = param(False, "score a footprint by its worst cup (the minimum over the active "
                                 "cups of the mean Q under each) instead of the mean")

    def check(self) -> None:
        """An edge_sigma is 0 (penalty off) or at least 1e-4: smaller ones overflow 1/sigma^2."""
        if 0 < self.edge_sigma < MIN_EDGE_SIGMA:
            raise StudioError("too small (0 turns the penalty off)", field="edge_sigma",
                              expected=f"0 or {MIN_EDGE_SIGMA:g}..100", actual=self.edge_sigma)

    @property
    def inv_sigma2(self) -> float:
        """1 / edge_sigma^2, or 0 when the penalty is off."""
        return 0.0 if self.edge_sigma <= 0 else 1.0 / (self.edge_sigma**2)

    @property
    def scale(self) -> float:
        """``px_per_mm``, which matching needs (StudioError while it is None = automatic)."""
        if self.px_per_mm is None:
            raise StudioError("matching needs an image scale", field="px_per_mm",
                              expected="0.01..100 px/mm")
        return self.px_per_mm


@dataclass(frozen=True)
class PoseParams(Params):
    """Parameters of clustering and grasp selection."""

    top_k: int = param(20, "number of grasps returned (best first)", lo=1, hi=1000, flag="--top")
    cluster_quality: float = param(0.5, "pixels with Q at or above this form the graspable areas "
                                        "that are clustered", lo=0.0, hi=1.0)
    min_cluster_area_mm2: float = param(150.0, "graspable areas smaller than this are ignored "
                                               "(mm^2 at the working depth)",
                                        lo=0.0, hi=1e6, unit="mm^2")
    centre_fraction: float = param(0.35, "candidates lie within this fraction of the cluster's "
                                         "equivalent radius of its centre", lo=0.0, hi=1.0)
    min_score: float = param(0.05, "grasps with O_Q below this are dropped", lo=0.0, hi=1.0)
    own_depth_scale: bool = param(True, "score each candidate with its footprint at its own depth "
                                        "(f / z px per mm) rather than at the matching's one "
                                        "scale (f / median depth of the graspable pixels); an "
                                        "explicit px_per_mm keeps that scale",
                                  flag="--fixed-footprint-scale")
    split_mm: float = param(1.5, "radius of the opening that cuts thin bridges between clusters "
                                 "(mm; 0 = none)", lo=0.0, hi=100.0, unit="mm")
    depth_step_mm: float = param(4.0, "depth steps above this split clusters: cuts between "
                                      "stacked or touching objects (mm)",
                                 above=0.0, hi=1000.0, unit="mm")


@dataclass(frozen=True)
class WorkspaceParams(Params):
    """How the workspace restricts Q (metres)."""

    support_margin_m: float = param(0.006, "points less than this above the support plane are on "
                                           "the support surface (Q = 0; metres)",
                                    lo=0.0, hi=0.2, unit="m")
    background_margin_m: float = param(
        0.003, "with an empty-bin image, points less than this nearer than the empty bin are "
               "on its surface (metres; the difference's noise may raise it)",
        lo=0.0, hi=0.2, unit="m")
    wall_margin_m: float = param(0.01, "points less than this inside a bin's walls count as the "
                                       "wall (Q = 0; metres)", lo=0.0, hi=0.2, unit="m")
    max_tilt_deg: float = param(65.0, "surfaces tilted more than this from the support plane "
                                      "(bin walls, the sides of objects) are not graspable: Q = 0 "
                                      "there; 90 keeps every surface", above=0.0, hi=90.0,
                                unit="deg")
    camera_approach: bool = param(False, "a surface steeper than max_tilt_deg to the support "
                                        "but facing the camera within max_tilt_deg stays "
                                        "graspable: the camera's line of sight is an open path "
                                        "(front faces in a shelf, boxes leaning over); the "
                                        "collision check judges the gripper on it")
    min_width_mm: float = param(12.0, "parts of the workspace narrower than this are dropped "
                                      "(bin rims, wall tops, thin dividers): no suction cup seals "
                                      "on them; 0 keeps them", lo=0.0, hi=200.0, unit="mm")
    rim_width_mm: float = param(30.0, "long thin parts (at most this wide and rim_length_mm "
                                      "long) are bin rims, wall tops or dividers, not objects: "
                                      "Q = 0 there; 0 keeps them", lo=0.0, hi=500.0, unit="mm")
    rim_length_mm: float = param(200.0, "shortest length of a rim (mm)", lo=0.0, hi=5000.0,
                                 unit="mm")
    support_noise_factor: float = param(2.5, "the support surface also reaches this many times "
                                             "its measured noise (robust standard deviation of "
                                             "its points) above it, so a noisy camera's floor "
                                             "does not read as objects", lo=0.0, hi=10.0)

    def support_margin(self, noise_m: float) -> float:
        """Height (m) below which a point is on the support surface, given its noise (m)."""
        return max(self.support_margin_m, self.support_noise_factor * noise_m)


@dataclass(frozen=True)
class EstimateParams(Params):
    """Parameters of the automatic estimate (metres, degrees, fractions of measured points)."""

    plane_distance_m: float = param(0.008, "RANSAC inlier distance at 1 m (metres); it grows with "
                                           "the square of the median depth (>= this)",
                                    above=0.0, hi=1.0, unit="m")
    min_plane_fraction: float = param(0.03, "planes with fewer inliers than this fraction of the "
                                            "points are ignored", lo=0.0, hi=1.0)
    max_planes: int = param(6, "largest number of planes fitted", lo=1, hi=50)
    max_object_height_m: float = param(0.6, "points higher than this above a plane do not count "
                                            "as resting on it (metres)",
                                       above=0.0, hi=10.0, unit="m")
    min_supported_fraction: float = param(0.01, "a support plane holds at least this fraction of "
                                                "the points", lo=0.0, hi=1.0)
    max_facing_angle_deg: float = param(72.0, "a support plane's normal is within this angle of "
                                              "the direction to the camera (degrees)",
                                        lo=0.0, hi=90.0, unit="deg")
    wall_angle_deg: float = param(60.0, "a plane tilted more than this from the support plane is "
                                        "a wall (degrees)", lo=0.0, hi=90.0, unit="deg")
    default_wall_thickness_m: float = param(0.01, "wall thickness of an estimated bin (metres)",
                                            lo=0.0, hi=0.5, unit="m")
    min_layer_gaps: float = param(
        0.01, "a plane with nothing resting on it is the tops of a packed layer (or heap) of "
              "objects, not the support, when at least this share of the pixels inside its "
              "outline lie below it", lo=0.0, hi=1.0)
    max_seen_through: float = param(
        0.1, "a nearer parallel plane is not the support if more than this share of the pixels "
             "inside its outline (convex hull) are the farther plane's: that plane is seen "
             "through it", lo=0.0, hi=1.0)
    min_nearer_share: float = param(
        0.25, "a nearer parallel plane is the support only if at least this share of what rests "
              "on the farther plane rests on it (a table holds its objects; the top of a box "
              "in a heap holds a few)", lo=0.0, hi=1.0)
    min_bin_share: float = param(
        0.5, "estimated bin walls are kept only if at least this share of the points resting "
             "on the support lies between them; else the region of the resting points is used",
        lo=0.0, hi=1.0)


@dataclass(frozen=True)
class CollisionParams(Params):
    """Parameters of the collision check (mm)."""

    collision_check: bool = param(True, "check the gripper body, cups and approach of every "
                                        "candidate and drop the colliding ones",
                                  flag="--no-collision")
    approach_mm: float = param(
        100.0, "pre-grasp distance: the gripper is checked along this straight approach and "
               "each grasp's pre_grasp pose is this far back (mm)", lo=0.0, hi=2000.0, unit="mm")
    margin_mm: float = param(3.0, "a grasp whose clearance is below this collides (covers depth "
                                  "noise and sampling; mm)", lo=0.0, hi=100.0, unit="mm")
    contact_mm: float = param(8.0, "points under an active cup within this of the contact plane "
                                   "are the grasped surface (mm)",
                              lo=0.0, hi=CUP_HEIGHT_MM, unit="mm")
    samples: int = param(32, "cloud samples per side of each candidate's image window "
                             "(samples^2 per candidate)", lo=4, hi=256)
    wall_sample_mm: float = param(5.0, "spacing of the gripper surface samples checked against "
                                       "the bin walls (mm)", lo=1.0, hi=100.0, unit="mm")
    hidden_sample_mm: float = param(
        12.0, "spacing of the gripper surface samples checked against the depth map (parts "
              "behind the measured surface; mm); thin visible obstacles are the cloud check's",
        lo=1.0, hi=100.0, unit="mm")
    ray_check: bool = param(True, "trace every pixel under the candidate about to be kept: a "
                                  "part that reaches the (1-pixel min-filtered) depth image or "
                                  "lies behind it collides", flag="--no-ray-check")
    candidates_per_area: int = param(6, "candidates tried per graspable area: the next best "
                                        "replaces a colliding one", lo=1, hi=50)
