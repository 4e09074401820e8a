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
and a fused kernel (``torch.compile``) keeps a running max/argmax. :func:`match_reference`
builds the full kernel of every channel and correlates it by FFT in float64.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

import cv2
import numpy as np
import torch

from .errors import StudioError
from .footprints import Footprint, RasterCup, footprint_kernel, place_cups, rasterise_cup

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
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MatchParams:
    """Parameters of footprint matching."""

    px_per_mm: float
    """Image scale at which footprints are rasterised (pixels per millimetre)."""
    rotation_step_deg: float = 5.0
    """Yaw resolution (degrees); yaws 0, step, ... < the gripper's symmetry_deg are searched."""
    edge_sigma: float = 0.15
    """F_Std at which the edge-wrapping penalty halves the score (unitless); 0 disables it."""
    footprint_preference: float = 0.1
    """Exponent gamma of the weight (area_f / largest area)^gamma (0 = no preference)."""
    per_cup: bool = False
    """Use the minimum over active cups of the mean quality under each cup instead of the mean."""

    def validate(self) -> None:
        """Raise StudioError on out-of-range values."""
        if not (math.isfinite(self.px_per_mm) and 0.01 <= self.px_per_mm <= 100):
            raise StudioError("out of range", field="px_per_mm", expected="0.01..100",
                              actual=self.px_per_mm)
        if not (math.isfinite(self.rotation_step_deg) and 0.1 <= self.rotation_step_deg <= 360):
            raise StudioError("out of range", field="rotation_step_deg", expected="0.1..360 deg",
                              actual=self.rotation_step_deg)
        if not (math.isfinite(self.edge_sigma) and self.edge_sigma >= 0):
            raise StudioError("must be >= 0", field="edge_sigma", actual=self.edge_sigma)
        if not (math.isfinite(self.footprint_preference) and 0 <= self.footprint_preference <= 10):
            raise StudioError("out of range", field="footprint_preference", expected="0..10",
                              actual=self.footprint_preference)

    @property
    def inv_sigma2(self) -> float:
        """1 / edge_sigma^2, or 0 when the penalty is off."""
        return 0.0 if self.edge_sigma <= 0 else 1.0 / (self.edge_sigma**2)


@dataclass(frozen=True, eq=False)
class Channel:
    """One (footprint, yaw) channel of the matching."""

    index: int
    footprint: int
    rotation: int
    yaw_deg: float
    cups: tuple[RasterCup, ...]
    weight: float
    duplicate_of: int | None
    """Index of an earlier channel of the same footprint with identical rasterisation."""

    @property
    def area_px(self) -> int:
        """Contact pixels of the footprint at this yaw."""
        return sum(c.area_px for c in self.cups)

    @property
    def key(self) -> tuple:
        """Identity of the rasterised footprint (equal keys give equal channels)."""
        return tuple(sorted((c.key, c.dy, c.dx) for c in self.cups))


@dataclass
class MatchResult:
    """Matching output maps (H, W) and the channel table that decodes them."""

    o_q: np.ndarray
    """Best score per pixel (float32, 0..1)."""
    o_type: np.ndarray
    """Index of the best footprint per pixel (int16)."""
    o_rot: np.ndarray
    """Rotation index of the best channel per pixel (int16); yaw = yaws_deg[o_type][o_rot]."""
    footprints: list[Footprint]
    channels: list[Channel]
    params: MatchParams
    timings_ms: dict[str, float] = field(default_factory=dict)
    backend: str = ""

    def yaw_deg_at(self, v: int, u: int) -> float:
        """Yaw (degrees) of the best channel at pixel (v, u)."""
        return self.channel_at(v, u).yaw_deg

    def channel_at(self, v: int, u: int) -> Channel:
        """The best channel at pixel (v, u)."""
        f, r = int(self.o_type[v, u]), int(self.o_rot[v, u])
        return self._table[(f, r)]

    @property
    def _table(self) -> dict[tuple[int, int], Channel]:
        return {(c.footprint, c.rotation): c for c in self.channels}


def rotations_deg(symmetry_deg: float, step_deg: float) -> np.ndarray:
    """Yaws searched for a gripper: k * step for k = 0.. while < symmetry_deg (degrees)."""
    n = max(1, int(math.ceil(symmetry_deg / step_deg - 1e-9)))
    return np.arange(n, dtype=np.float64) * step_deg


def footprint_weights(footprints: Sequence[Footprint], preference: float) -> np.ndarray:
    """Preference weight per footprint: (area / largest area)^preference, in (0, 1]."""
    areas = np.array([f.area_mm2 for f in footprints], np.float64)
    return (areas / areas.max()) ** preference


def plan_channels(footprints: Sequence[Footprint], params: MatchParams,
                  shape: tuple[int, int] | None = None) -> list[Channel]:
    """All (footprint, yaw) channels, footprint-major, with rasterised cups and duplicates marked.

    With the image ``shape`` (H, W), a footprint larger than the image is refused at its first
    channel, before the masks of all its yaws are built.
    """
    params.validate()
    if not footprints:
        raise StudioError("no footprints to match", field="footprints")
    weights = footprint_weights(footprints, params.footprint_preference)
    channels: list[Channel] = []
    for fi, fp in enumerate(footprints):
        seen: dict[tuple, int] = {}
        for ri, yaw in enumerate(rotations_deg(fp.gripper.symmetry_deg, params.rotation_step_deg)):
            cups = tuple(rasterise_cup(c, params.px_per_mm, math.radians(yaw)) for c in fp.cups)
            ch = Channel(len(channels), fi, ri, float(yaw), cups, float(weights[fi]), None)
            if shape is not None:
                _check_reach([ch], shape)
            dup = seen.get(ch.key)
            if dup is not None:
                ch = Channel(ch.index, fi, ri, float(yaw), cups, ch.weight, dup)
            else:
                seen[ch.key] = ch.index
            channels.append(ch)
    return channels


def _reach_px(channels: Sequence[Channel]) -> int:
    """Largest offset of any contact pixel from the tool origin over all channels (pixels)."""
    return max(max(abs(c.dy) + c.half[0], abs(c.dx) + c.half[1]) for ch in channels for c in ch.cups)


def _check_reach(channels: Sequence[Channel], shape: tuple[int, int]) -> int:
    """Footprint reach in pixels; refuse footprints larger than the image at this scale."""
    reach = _reach_px(channels)
    if 2 * reach + 1 > 2 * max(shape):
        raise StudioError("footprint larger than the image at this scale (check px_per_mm)",
                          field="px_per_mm", expected=f"footprint <= {2 * max(shape)} px across",
                          actual=f"{2 * reach + 1} px")
    return reach


def _plan(quality: np.ndarray, normals: np.ndarray, footprints: Sequence[Footprint],
          params: MatchParams) -> tuple[np.ndarray, np.ndarray, list[Channel], int]:
    """Both paths' first step: checked float32 Q and N, the channels, their reach (pixels)."""
    q, n = _check_inputs(quality, normals)
    channels = plan_channels(footprints, params, q.shape)
    return q, n, channels, _check_reach(channels, q.shape)


def _check_inputs(quality: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate shapes and values: Q (H, W) in [0, 1], N (H, W, 3) finite."""
    q = np.asarray(quality, dtype=np.float32)
    n = np.asarray(normals, dtype=np.float32)
    if q.ndim != 2:
        raise StudioError("quality map must be (H, W)", field="quality", actual=f"shape {q.shape}")
    if n.shape != (*q.shape, 3):
        raise StudioError("normals must be (H, W, 3) like the quality map", field="normals",
                          expected=(*q.shape, 3), actual=n.shape)
    if not np.isfinite(q).all():
        raise StudioError("quality map contains NaN or inf", field="quality")
    if not np.isfinite(n).all():
        raise StudioError("normals contain NaN or inf", field="normals")
    return np.clip(q, 0.0, 1.0), n


# ----------------------------------------------------------------------------------------------
# fused per-channel update


def _channel_score(views, p_g, inv_cup_g, per_cup: bool):
    """Score of one channel from its K cup views (4, H, W): w * A / (1 + F_Std^2 / sigma^2)."""
    s = views[0]
    a = views[0][0] * inv_cup_g[0] if per_cup else None
    for i, v in enumerate(views[1:], start=1):
        s = s + v
        if per_cup:
            a = torch.minimum(a, v[0] * inv_cup_g[i])
    inv_area = p_g[1]
    if not per_cup:
        a = s[0] * inv_area
    mx, my, mz = s[1] * inv_area, s[2] * inv_area, s[3] * inv_area
    var = torch.clamp(1.0 - (mx * mx + my * my + mz * mz), min=0.0)
    return p_g[0] * a / (1.0 + var * p_g[2])


def _update(best, arg, p, ch, inv_cup, per_cup: bool, *views):
    """Score G channels of K cups each and merge them into the running max/argmax in place.

    p (G, 3) = [weight, 1 / area_px, 1 / edge_sigma^2] per channel, ch (G,) channel indices,
    inv_cup (G, K) = 1 / cup area_px, views: G * K tensors (4, H, W), channel-major. Ties go to
    the lowest channel index, so the result does not depend on the order of the calls.
    """
    g_count = ch.shape[0]
    k = len(views) // g_count
    top = topi = None
    for g in range(g_count):
        sc = _channel_score(views[g * k : (g + 1) * k], p[g], inv_cup[g], per_cup)
        if top is None:
            top, topi = sc, ch[g]
        else:
            t = (sc > top) | ((sc == top) & (ch[g] < topi))
            top, topi = torch.where(t, sc, top), torch.where(t, ch[g], topi)
    take = (top > best) | ((top == best) & (topi < arg))
    best.copy_(torch.where(take, top, best))
    arg.copy_(torch.where(take, topi, arg))


def _update_mean(best, arg, p, ch, inv_cup, *views):
    """:func:`_update` scoring the mean quality under the footprint."""
    _update(best, arg, p, ch, inv_cup, False, *views)


def _update_min(best, arg, p, ch, inv_cup, *views):
    """:func:`_update` scoring the worst cup's mean quality (per-cup mode)."""
    _update(best, arg, p, ch, inv_cup, True, *views)


#: Channels of one footprint scored per kernel call (consecutive yaws).
_GROUP = 4
_lock = threading.Lock()
_compiled: dict[bool, Callable] = {}
_compile_failed = False


_local = threading.local()


@contextlib.contextmanager
def backend_override(name: str) -> Iterator[None]:
    """Within the block (this thread only), use backend ``name`` ('eager', 'compiled', 'auto').

    The dashboard matches eagerly while the compiled kernels are still being built in the
    background, so that its first result does not wait for compilation.
    """
    before = getattr(_local, "backend", None)
    _local.backend = name
    try:
        yield
    finally:
        _local.backend = before


def match_backend() -> str:
    """The fused-kernel backend in use: 'compiled' (torch.compile/inductor) or 'eager'.

    Chosen by :func:`backend_override`, else $STUDIO_MATCH_BACKEND (auto | compiled | eager);
    'auto' compiles unless compilation failed before in this process.
    """
    want = (getattr(_local, "backend", None) or os.environ.get("STUDIO_MATCH_BACKEND", "auto")).lower()
    if want not in ("auto", "compiled", "eager"):
        raise StudioError("unknown backend", field="STUDIO_MATCH_BACKEND",
                          expected="auto, compiled or eager", actual=want)
    if want == "eager" or _compile_failed:
        return "eager"
    return "compiled"


def _kernel(per_cup: bool) -> Callable:
    """The per-channel update function for the active backend (compiled once per process)."""
    fn = _update_min if per_cup else _update_mean
    if match_backend() == "eager":
        return fn
    with _lock:
        if per_cup not in _compiled:
            import torch._dynamo

            torch._dynamo.config.cache_size_limit = max(torch._dynamo.config.cache_size_limit, 64)
            _no_duck_shapes()
            _compiled[per_cup] = torch.compile(fn, dynamic=True)
        return _compiled[per_cup]


def _no_duck_shapes() -> None:
    """Stop dynamo equating sizes that happen to coincide (view offsets, cup map sizes).

    With duck shapes, the kernels compiled during warm-up carried guards such as "the storage
    offsets of two views are equal", which real scenes break: the first edit after warm-up then
    recompiled for 15-20 s. Without them one compiled graph per (cups, yaw-group) serves all.
    """
    try:
        import torch.fx.experimental._config as fx_config

        fx_config.use_duck_shape = False
    except (ImportError, AttributeError):  # other torch versions: recompiles stay possible
        pass


def _run_update(per_cup: bool, *args) -> str:
    """Call the update kernel; on a compile failure fall back to eager for the process."""
    global _compile_failed
    fn = _kernel(per_cup)
    if fn is _update_mean or fn is _update_min:
        fn(*args)
        return "eager"
    try:
        fn(*args)
        return "compiled"
    except Exception as exc:  # no C++ compiler, inductor bug: the eager path is the same maths
        _compile_failed = True
        log.warning("torch.compile unavailable (%s): matching runs eagerly (slower)", exc)
        (_update_min if per_cup else _update_mean)(*args)
        return "eager"


# ----------------------------------------------------------------------------------------------
# fast path


def _correlate_planes(x: np.ndarray, mask: np.ndarray, pad: int, hw: tuple[int, int]) -> np.ndarray:
    """Correlate each plane of padded x (4, Hp, Wp) with a centred mask; zero outside support."""
    h, w = hw
    hy, hx = mask.shape[0] // 2, mask.shape[1] // 2
    k = mask.astype(np.float32)
    out = np.zeros_like(x)
    ys, xs = slice(pad - hy, pad + h + hy), slice(pad - hx, pad + w + hx)
    for c in range(x.shape[0]):
        out[c, ys, xs] = cv2.filter2D(x[c, ys, xs], -1, k, borderType=cv2.BORDER_CONSTANT)
    return out


def match_footprints(
    quality: np.ndarray,
    normals: np.ndarray,
    footprints: Sequence[Footprint],
    params: MatchParams,
) -> MatchResult:
    """Best footprint, yaw and score per pixel (the fast path; equal to :func:`match_reference`)."""
    t0 = time.perf_counter()
    q, n, channels, reach = _plan(quality, normals, footprints, params)
    h, w = q.shape
    pad = reach + 1
    x = np.zeros((4, h + 2 * pad, w + 2 * pad), np.float32)
    x[0, pad : pad + h, pad : pad + w] = q
    x[1:, pad : pad + h, pad : pad + w] = np.moveaxis(n, -1, 0)
    t_plan = time.perf_counter()

    best = torch.full((h, w), -1.0, dtype=torch.float32)
    arg = torch.zeros((h, w), dtype=torch.int32)
    maps: dict[tuple, torch.Tensor] = {}
    t_conv = 0.0
    backend = ""
    # Yaw blocks of _GROUP consecutive yaws: maps of yaw-dependent shapes (rectangles, image
    # cups) live for one block; each footprint's distinct channels in a block go to one call.
    yaws = sorted({round(c.yaw_deg, 9) for c in channels if c.duplicate_of is None})
    for b in range(0, len(yaws), _GROUP):
        block = set(yaws[b : b + _GROUP])
        for key in [k for k in maps if k[0] != "circle"]:
            del maps[key]
        for fi in range(len(footprints)):
            chans = [c for c in channels if c.footprint == fi and c.duplicate_of is None
                     and round(c.yaw_deg, 9) in block]
            if not chans:
                continue
            for c in (cup for ch in chans for cup in ch.cups):
                if c.key not in maps:
                    tc = time.perf_counter()
                    maps[c.key] = torch.from_numpy(_correlate_planes(x, c.mask, pad, (h, w)))
                    t_conv += time.perf_counter() - tc
            if 1 < len(chans) < _GROUP:  # pad to a full group: a repeated channel is harmless
                chans = chans + [chans[-1]] * (_GROUP - len(chans))
            views = [maps[c.key][:, pad + c.dy : pad + c.dy + h, pad + c.dx : pad + c.dx + w]
                     for ch in chans for c in ch.cups]
            p = torch.tensor([[ch.weight, 1.0 / ch.area_px, params.inv_sigma2] for ch in chans],
                             dtype=torch.float32)
            inv_cup = torch.tensor([[1.0 / c.area_px for c in ch.cups] for ch in chans],
                                   dtype=torch.float32)
            chi = torch.tensor([ch.index for ch in chans], dtype=torch.int32)
            backend = _run_update(params.per_cup, best, arg, p, chi, inv_cup, *views)
    t_end = time.perf_counter()
    o_q, o_type, o_rot = _decode(best.numpy(), arg.numpy(), channels)
    return MatchResult(
        o_q=o_q, o_type=o_type, o_rot=o_rot, footprints=list(footprints), channels=channels,
        params=params, backend=backend,
        timings_ms={"total": (time.perf_counter() - t0) * 1e3, "plan": (t_plan - t0) * 1e3,
                    "correlate": t_conv * 1e3, "channels": (t_end - t_plan - t_conv) * 1e3},
    )


def _decode(best: np.ndarray, arg: np.ndarray, channels: Sequence[Channel]):
    """Channel index map -> (O_Q, O_Type, O_Rot)."""
    f_of = np.array([c.footprint for c in channels], np.int16)
    r_of = np.array([c.rotation for c in channels], np.int16)
    return np.maximum(best, 0.0).astype(np.float32), f_of[arg], r_of[arg]


# ----------------------------------------------------------------------------------------------
# reference


def _fft_correlate(planes: torch.Tensor, kernel: np.ndarray, origin: tuple[int, int],
                   size: tuple[int, int], cache: dict) -> torch.Tensor:
    """out[c, p] = sum_j kernel[j] planes[c, p + j - origin], zero outside (float64, by FFT)."""
    c, h, w = planes.shape
    kh, kw = kernel.shape
    fx = cache.get("fx")
    if fx is None:
        fx = cache["fx"] = torch.fft.rfft2(planes, s=size)
    kf = torch.zeros(size, dtype=torch.float64)
    kf[:kh, :kw] = torch.from_numpy(np.ascontiguousarray(kernel[::-1, ::-1]).astype(np.float64))
    y = torch.fft.irfft2(fx * torch.fft.rfft2(kf), s=size)
    oy, ox = kh - 1 - origin[0], kw - 1 - origin[1]
    return y[:, oy : oy + h, ox : ox + w]


def match_reference(
    quality: np.ndarray,
    normals: np.ndarray,
    footprints: Sequence[Footprint],
    params: MatchParams,
) -> MatchResult:
    """The matching done the plain way: full kernel per channel, FFT correlation in float64."""
    t0 = time.perf_counter()
    q, n, channels, reach = _plan(quality, normals, footprints, params)
    h, w = q.shape
    size = (_fast_len(h + 2 * reach + 1), _fast_len(w + 2 * reach + 1))
    planes = torch.from_numpy(np.concatenate([q[None], np.moveaxis(n, -1, 0)]).astype(np.float64))
    qplane = planes[:1]
    cache: dict = {}
    qcache: dict = {}
    best = np.full((h, w), -np.inf)
    arg = np.zeros((h, w), np.int64)
    inv_s2 = params.inv_sigma2
    for ch in channels:
        fp = footprints[ch.footprint]
        kernel, origin, rcs = footprint_kernel(fp.cups, params.px_per_mm, math.radians(ch.yaw_deg))
        corr = _fft_correlate(planes, kernel, origin, size, cache) / kernel.sum()
        if params.per_cup:
            a = None
            for rc in rcs:
                k1 = np.zeros_like(kernel)
                hy, hx = rc.half
                y0, x0 = origin[0] + rc.dy - hy, origin[1] + rc.dx - hx
                k1[y0 : y0 + rc.mask.shape[0], x0 : x0 + rc.mask.shape[1]] = rc.mask
                qc = _fft_correlate(qplane, k1, origin, size, qcache)[0] / k1.sum()
                a = qc if a is None else torch.minimum(a, qc)
        else:
            a = corr[0]
        var = torch.clamp(1.0 - (corr[1:] ** 2).sum(0), min=0.0)
        score = (ch.weight * a / (1.0 + var * inv_s2)).numpy()
        take = score > best
        best = np.where(take, score, best)
        arg = np.where(take, ch.index, arg)
    o_q, o_type, o_rot = _decode(best.astype(np.float32), arg, channels)
    return MatchResult(o_q=o_q, o_type=o_type, o_rot=o_rot, footprints=list(footprints),
                       channels=channels, params=params, backend="reference-fft64",
                       timings_ms={"total": (time.perf_counter() - t0) * 1e3})


def _fast_len(n: int) -> int:
    """Smallest 2^a 3^b 5^c >= n (a fast FFT size)."""
    best = 1 << (n - 1).bit_length()
    f5 = 1
    while f5 < best:
        f35 = f5
        while f35 < best:
            m = f35
            while m < n:
                m *= 2
            best = min(best, m)
            f35 *= 3
        f5 *= 5
    return best


# ----------------------------------------------------------------------------------------------
# inspection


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
    placed = place_cups(footprint.cups, params.px_per_mm, yaw_deg, v, u, quality.shape)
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
