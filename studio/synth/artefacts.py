"""Depth-sensor artefacts as small vectorised functions (numpy / OpenCV), one per effect.

Depth ``z`` is camera-frame z in metres, 0 or inf = no measurement; pixel sizes are in pixels
of the image at hand unless a name says ``native``. Each function implements one published
model (sources in ``docs/synth.md``) and is tested against its formula in
``tests/synth/test_artefacts.py``:

- axial noise laws: :func:`stereo_sigma` (sigma_z = z^2 s / (f B), active stereo),
  :func:`nguyen_sigma` (0.0012 + 0.0019 (z - 0.4)^2 + an incidence term, Kinect v1), :func:`quadratic_sigma`,
  :func:`linear_sigma`; :func:`add_axial_noise` draws it;
- :func:`quantise_disparity` (disparity f B / z rounded to a step, Kinect v1: 1/8 px),
  :func:`jitter_grid` (pixel grid shifted by N(0, 0.5 px)) and :func:`dot_window_filter`
  (too few valid pixels in a 9x9 window), after Handa et al. 2014;
- :func:`left_band` (stereo: the second imager does not see the left f B / z columns);
- :func:`dropout_probability` (dark, specular, grazing), :func:`flying_pixels`, :func:`spikes`.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["stereo_sigma", "nguyen_sigma", "quadratic_sigma", "linear_sigma", "smooth_normal",
           "unit_noise", "add_axial_noise", "quantise_disparity", "disparity_levels", "jitter_grid",
           "dot_window_filter", "left_band", "dropout_probability", "flying_pixels", "spikes",
           "ramp"]


def stereo_sigma(z_m: np.ndarray, subpixel_px: float, focal_px: float, baseline_m: float) -> np.ndarray:
    """Active-stereo axial RMS error (m): z^2 * s / (f * B), f in native pixels, B in metres."""
    z = np.asarray(z_m, np.float64)
    return (z * z * subpixel_px / (focal_px * baseline_m)).astype(np.float32)


def nguyen_sigma(z_m: np.ndarray, a_m: float = 0.0012, b_per_m: float = 0.0019,
                 incidence_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """Kinect v1 axial std (m): a + b (z - 0.4)^2 + 0.0001 / sqrt(z) * t^2 / (pi/2 - t)^2 with
    t the incidence angle (radians, capped at 85 degrees) (Nguyen et al. 2012)."""
    z = np.asarray(z_m, np.float64)
    t = np.minimum(np.asarray(incidence_rad, np.float64), np.radians(85.0))
    angle = 0.0001 / np.sqrt(np.maximum(z, 1e-3)) * t * t / (np.pi / 2 - t) ** 2
    return (a_m + b_per_m * (z - 0.4) ** 2 + angle).astype(np.float32)


def quadratic_sigma(z_m: np.ndarray, a_m: float, b_per_m: float) -> np.ndarray:
    """Triangulation axial std (m): a + b z^2."""
    z = np.asarray(z_m, np.float64)
    return (a_m + b_per_m * z * z).astype(np.float32)


def linear_sigma(z_m: np.ndarray, a_m: float, b: float) -> np.ndarray:
    """Time-of-flight axial std (m): a + b z (shot noise of a signal falling as 1/z^2)."""
    z = np.asarray(z_m, np.float64)
    return (a_m + b * z).astype(np.float32)


def smooth_normal(rng: np.random.Generator, shape: tuple[int, int], sigma_px: float) -> np.ndarray:
    """Zero-mean, unit-std Gaussian random field (H, W) float32 with correlation ``sigma_px``
    (white noise blurred by a Gaussian of that sigma, pixels, and rescaled); below 0.3 px plain
    white noise."""
    g = rng.standard_normal(shape).astype(np.float32)
    if sigma_px < 0.3:
        return g
    g = cv2.GaussianBlur(g, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
    return g / max(float(g.std()), 1e-9)


def unit_noise(rng: np.random.Generator, shape: tuple[int, int], correlation: float,
               scale_px: float) -> np.ndarray:
    """Zero-mean, unit-std noise (H, W) float32: white plus a share ``correlation`` of smooth."""
    white = rng.standard_normal(shape).astype(np.float32)
    if correlation <= 0 or scale_px < 0.3:
        return white
    smooth = smooth_normal(rng, shape, scale_px)
    return (np.sqrt(1.0 - correlation) * white + np.sqrt(correlation) * smooth).astype(np.float32)


def add_axial_noise(z_m: np.ndarray, sigma_m: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """z + sigma * noise where z > 0 (m); holes stay 0."""
    valid = np.isfinite(z_m) & (z_m > 0)
    return np.where(valid, z_m + sigma_m * noise, 0.0).astype(np.float32)


def quantise_disparity(z_m: np.ndarray, focal_px: float, baseline_m: float, step_px: float) -> np.ndarray:
    """Depth (m) whose disparity f B / z is rounded to multiples of ``step_px``; holes stay 0."""
    z = np.asarray(z_m, np.float64)
    valid = np.isfinite(z) & (z > 0)
    fb = focal_px * baseline_m
    disp = np.where(valid, fb / np.where(valid, z, 1.0), 0.0)
    q = np.round(disp / step_px) * step_px
    ok = valid & (q > 0)
    return np.where(ok, fb / np.where(ok, q, 1.0), 0.0).astype(np.float32)


def disparity_levels(z_m: np.ndarray, focal_px: float, baseline_m: float, step_px: float) -> np.ndarray:
    """Disparity of depth ``z`` in units of ``step_px`` (integers where quantised)."""
    return focal_px * baseline_m / np.asarray(z_m, np.float64) / step_px


def jitter_grid(z_m: np.ndarray, rng: np.random.Generator, std_px: float) -> np.ndarray:
    """Depth resampled (nearest) at pixel positions shifted by N(0, std_px) in x and y."""
    if std_px <= 0:
        return z_m
    H, W = z_m.shape
    xs, ys = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    mx = np.clip(xs + rng.normal(0, std_px, (H, W)).astype(np.float32), 0, W - 1)
    my = np.clip(ys + rng.normal(0, std_px, (H, W)).astype(np.float32), 0, H - 1)
    z = np.where(np.isfinite(z_m), z_m, 0.0).astype(np.float32)
    return cv2.remap(z, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)


def dot_window_filter(valid: np.ndarray, window_px: int, min_valid: float) -> np.ndarray:
    """Valid pixels whose ``window_px`` square window holds at least ``min_valid`` valid pixels."""
    if window_px <= 1:
        return valid
    share = cv2.boxFilter(valid.astype(np.float32), cv2.CV_32F, (window_px, window_px),
                          borderType=cv2.BORDER_REPLICATE)
    return valid & (share >= min_valid - 1e-6)


def left_band(z_m: np.ndarray, focal_px: float, baseline_m: float) -> np.ndarray:
    """Pixels (H, W) the second imager at +B (camera x) cannot see: column u < f B / z - 0.5.

    A point at column u appears at u - f B / z in the rectified second image; off its left edge
    the stereo pair has no match, so the band is about f B / z pixels wide.
    """
    H, W = z_m.shape
    u = np.arange(W, dtype=np.float64)[None, :]
    z = np.where(np.isfinite(z_m) & (z_m > 0), z_m, np.inf)
    return (u - focal_px * baseline_m / z) < -0.5


def ramp(x: np.ndarray, start: float, end: float) -> np.ndarray:
    """0 below ``start``, 1 above ``end``, linear in between."""
    return np.clip((x - start) / (end - start), 0.0, 1.0)


def dropout_probability(incidence_deg: np.ndarray, signal: np.ndarray, specular: np.ndarray,
                        grazing_deg: tuple[float, float], dark_signal: tuple[float, float],
                        specular_saturation: float, specular_hole: float) -> np.ndarray:
    """Probability (H, W) of no depth from grazing incidence, low signal (albedo x cos) and
    saturated highlights; the three act independently: 1 - prod(1 - p_i)."""
    p_grazing = ramp(incidence_deg, *grazing_deg)
    p_dark = 1.0 - ramp(signal, *dark_signal)
    p_spec = np.where(specular > specular_saturation, specular_hole, 0.0)
    return 1.0 - (1.0 - p_grazing) * (1.0 - p_dark) * (1.0 - p_spec)


def flying_pixels(z_m: np.ndarray, edges: np.ndarray, lo_m: np.ndarray, hi_m: np.ndarray,
                  rng: np.random.Generator, probability: float) -> tuple[np.ndarray, np.ndarray]:
    """(depth, mask): edge pixels, with ``probability``, get a mix a lo + (1 - a) hi, a ~ U(0, 1)."""
    fly = edges & (z_m > 0) & (rng.uniform(size=z_m.shape) < probability)
    alpha = rng.uniform(size=z_m.shape).astype(np.float32)
    return np.where(fly, alpha * lo_m + (1 - alpha) * hi_m, z_m).astype(np.float32), fly


def spikes(z_m: np.ndarray, rng: np.random.Generator, fraction: float,
           max_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(depth, mask): a ``fraction`` of valid pixels jump to U(1.5 z, max_m) metres."""
    spike = (rng.uniform(size=z_m.shape) < fraction) & (z_m > 0)
    far = 1.5 * z_m + rng.uniform(0.0, 1.0, z_m.shape) * np.maximum(max_m - 1.5 * z_m, 0.0)
    return np.where(spike, far, z_m).astype(np.float32), spike
