"""Camera presets: intrinsics, resolution, working range, baseline and sensor artefacts.

A :class:`CameraPreset` names a real depth camera (or a camera family) and holds what the
synthetic pipeline needs to imitate it: the native resolution and focal length (pixels), the
working range (m, camera-frame z), the baseline (m, along the camera's +x axis) of the projector
or second imager whose shadows become holes, and the sensor artefacts of its family
(:class:`ArtefactParams`). Structured-light industrial cameras (Zivid, PhoXi) keep the
:class:`~studio.synth.sensor.SensorModel` of the original generator. Values and their sources
are listed in ``docs/synth.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import StudioError
from ..scene_io import Intrinsics
from .sensor import SensorModel

__all__ = ["FAMILIES", "ArtefactParams", "CameraPreset", "PRESETS", "PRESET_NAMES", "get_preset",
           "preset_intrinsics"]

#: Sensor families (how depth is measured).
FAMILIES = ("structured-light", "active-stereo", "coded-light", "time-of-flight")


@dataclass(frozen=True)
class ArtefactParams:
    """Which artefacts a non-Zivid family shows and how strongly (metres, pixels, probabilities).

    ``noise`` selects the axial noise law (see :mod:`studio.synth.artefacts`):
    ``stereo``: sigma_z = z^2 s / (f B), s ~ U(subpixel_px) per scene;
    ``nguyen``: sigma_z = a + b (z - 0.4)^2 (Kinect v1);
    ``quadratic``: sigma_z = a + b z^2; ``linear``: sigma_z = a + b z (time of flight).
    Pixel sizes are at the preset's native resolution.
    """

    noise: str = "quadratic"
    noise_a_m: float = 0.0
    noise_b: float = 0.0
    subpixel_px: tuple[float, float] = (0.05, 0.3)
    noise_correlation: float = 0.0  # share of the noise variance that is spatially smooth
    disparity_step_px: float = 0.0  # 0 = no disparity quantisation
    lateral_jitter_px: float = 0.0  # std of the pixel-grid shift (Handa et al. 2014)
    dot_window_px: int = 0  # 0 = off; else a pixel needs dot_min_valid of its window valid
    dot_min_valid: float = 0.6
    left_band: bool = False  # stereo: no depth where the second imager does not see the point
    shadows: bool = True  # holes where the projector / second imager is occluded
    flying_probability: float = 0.0  # chance that a depth-edge pixel mixes fg and bg depth
    edge_jump_m: float = 0.01
    grazing_start_deg: float = 70.0
    grazing_end_deg: float = 85.0
    dark_signal_low: float = 0.02
    dark_signal_high: float = 0.06
    specular_saturation: float = 0.4
    specular_hole_probability: float = 0.85
    transparent_hole: float = 0.5
    transparent_through: float = 0.4
    base_hole_probability: float = 0.002
    hole_blob_px: float = 2.0
    spike_fraction: float = 2e-5
    spike_max_m: float = 6.0
    # ripple: depth error smooth over several pixels (what a camera's own filtering leaves of
    # its noise), drawn per scene with this probability: std = gain x the axial sigma, Gaussian
    # correlation of scale_px (native pixels); see studio.synth.sensors and
    # studio.synth.artefacts.smooth_normal
    ripple_probability: float = 0.7
    ripple_gain: tuple[float, float] = (0.5, 6.0)
    ripple_scale_px: tuple[float, float] = (3.0, 12.0)


@dataclass(frozen=True)
class CameraPreset:
    """A depth camera: native image, focal length, range, baseline and artefact model."""

    name: str
    family: str
    description: str
    size: tuple[int, int]  # native (width, height), pixels
    focal_px: float  # fx = fy at the native size, pixels
    range_m: tuple[float, float]  # working range, camera-frame z (m)
    nominal_distance_m: float  # camera height of the "fixed" pose above the support's top (m)
    baseline_m: float  # projector / second imager offset along camera +x (m)
    sensor: SensorModel | None = None  # the original structured-light model (Zivid, PhoXi)
    artefacts: ArtefactParams = field(default_factory=ArtefactParams)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view (degrees)."""
        return math.degrees(2.0 * math.atan(self.size[0] / (2.0 * self.focal_px)))

    def focal_at(self, width_px: int) -> float:
        """Focal length (pixels) when the image is scaled to ``width_px``."""
        return self.focal_px * width_px / self.size[0]


def _focal_from_hfov(width_px: int, hfov_deg: float) -> float:
    """Focal length (pixels) of a pinhole with ``hfov_deg`` over ``width_px``."""
    return width_px / 2.0 / math.tan(math.radians(hfov_deg) / 2.0)


_STEREO = ArtefactParams(noise="stereo", left_band=True, noise_correlation=0.5,
                         dark_signal_low=0.015, dark_signal_high=0.05, hole_blob_px=3.0)
_KINECT = ArtefactParams(noise="nguyen", noise_a_m=0.0012, noise_b=0.0019, disparity_step_px=1 / 8,
                         lateral_jitter_px=0.5, dot_window_px=9, dot_min_valid=0.6)
_CODED = ArtefactParams(noise="quadratic", noise_a_m=0.00025, noise_b=0.0005, flying_probability=0.15,
                        dark_signal_low=0.03, dark_signal_high=0.08)
_TOF = ArtefactParams(noise="linear", noise_a_m=0.0008, noise_b=0.0012, shadows=False,
                      flying_probability=0.6, grazing_start_deg=75.0, grazing_end_deg=88.0,
                      dark_signal_low=0.01, dark_signal_high=0.04, transparent_hole=0.3,
                      transparent_through=0.6)

PRESETS: dict[str, CameraPreset] = {p.name: p for p in (
    CameraPreset("zivid-two", "structured-light",
                 "Zivid Two-like (M70 optics): 1944x1200, fx = 1750 px, pose of the original "
                 "generator (about 1.2 m above the bin)",
                 (1944, 1200), 1750.0, (0.3, 1.6), 1.2, 0.12, sensor=SensorModel()),
    CameraPreset("phoxi-s", "structured-light",
                 "Photoneo PhoXi 3D Scanner S: 2064x1544, scanning range 384-520 mm",
                 (2064, 1544), 2530.0, (0.384, 0.52), 0.47, 0.23,
                 sensor=SensorModel(noise_a_m=0.00002, noise_b_per_m=0.00015)),
    CameraPreset("phoxi-m", "structured-light",
                 "Photoneo PhoXi 3D Scanner M: 2064x1544, scanning range 458-1118 mm",
                 (2064, 1544), 2270.0, (0.458, 1.118), 0.65, 0.35,
                 sensor=SensorModel(noise_a_m=0.00004, noise_b_per_m=0.00014)),
    CameraPreset("realsense-d415", "active-stereo",
                 "Intel RealSense D415: 1280x720, HFOV 65 deg, baseline 55 mm",
                 (1280, 720), _focal_from_hfov(1280, 65.0), (0.3, 3.0), 0.7, 0.055,
                 artefacts=_STEREO),
    CameraPreset("realsense-d435", "active-stereo",
                 "Intel RealSense D435: 1280x720, HFOV 87 deg, baseline 50 mm",
                 (1280, 720), _focal_from_hfov(1280, 87.0), (0.28, 3.0), 0.6, 0.050,
                 artefacts=_STEREO),
    CameraPreset("realsense-sr300", "coded-light",
                 "Intel RealSense SR300 / F200: 640x480, HFOV 72 deg, range 0.2-1.5 m",
                 (640, 480), _focal_from_hfov(640, 71.5), (0.2, 1.5), 0.5, 0.045,
                 artefacts=_CODED),
    CameraPreset("kinect-v1", "structured-light",
                 "PrimeSense / Kinect v1: 640x480, fx = 580 px, baseline 75 mm, 1/8 px disparity",
                 (640, 480), 580.0, (0.5, 4.0), 1.0, 0.075, artefacts=_KINECT),
    CameraPreset("azure-kinect", "time-of-flight",
                 "Azure Kinect DK, NFOV unbinned: 640x576, 75x65 deg, range 0.5-3.86 m",
                 (640, 576), _focal_from_hfov(640, 75.0), (0.5, 3.86), 1.0, 0.0,
                 artefacts=_TOF),
)}
#: Preset names, in the order above.
PRESET_NAMES = tuple(PRESETS)


def get_preset(name: str | CameraPreset, flag: str = "--camera") -> CameraPreset:
    """The preset called ``name`` (case-insensitive); StudioError naming ``flag`` otherwise."""
    if isinstance(name, CameraPreset):
        return name
    key = str(name).strip().lower().replace("_", "-")
    aliases = {"zivid": "zivid-two", "d415": "realsense-d415", "d435": "realsense-d435",
               "sr300": "realsense-sr300", "f200": "realsense-sr300", "primesense": "kinect-v1",
               "kinect": "kinect-v1"}
    key = aliases.get(key, key)
    if key not in PRESETS:
        raise StudioError("unknown camera preset", field=flag,
                          expected=" | ".join(PRESET_NAMES + ("random",)), actual=name)
    return PRESETS[key]


def preset_intrinsics(preset: CameraPreset, size: tuple[int, int] | None = None) -> Intrinsics:
    """Intrinsics (pixels) of ``preset`` at ``size`` (W, H): fx = fy = focal scaled by the width.

    Another aspect ratio than the native one crops (or extends) the image vertically instead of
    stretching it; only the original Zivid Two-like preset keeps its per-axis scaling.
    """
    W0, H0 = preset.size
    base = Intrinsics(preset.focal_px, preset.focal_px, (W0 - 1) / 2.0, (H0 - 1) / 2.0)
    if size is None:
        return base
    if preset.name == "zivid-two":
        return base.scaled(size[0] / W0, size[1] / H0)
    f = preset.focal_at(int(size[0]))
    return Intrinsics(f, f, (size[0] - 1) / 2.0, (size[1] - 1) / 2.0)
