"""The reference: the full kernel of every channel, correlated by FFT in float64."""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np
import torch

from ..footprints import Footprint, footprint_kernel
from .plan import MatchParams, MatchResult, _decode, _plan

__all__ = ["match_reference"]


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
        kernel, origin, rcs = footprint_kernel(fp.cups, params.scale, math.radians(ch.yaw_deg))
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
