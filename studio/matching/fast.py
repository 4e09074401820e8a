"""The fast path: one correlation per cup shape, channels as sums of shifted views."""

from __future__ import annotations

import time
from typing import Sequence

import cv2
import numpy as np
import torch

from ..footprints import Footprint
from .kernels import _GROUP, _run_update, match_backend
from .native import native_available, native_correlate, native_update, plane_pool
from .plan import Channel, MatchParams, MatchResult, _decode, _plan

__all__ = ["match_footprints"]


def _correlate_planes(x: np.ndarray, mask: np.ndarray, pad: int, hw: tuple[int, int]) -> np.ndarray:
    """Correlate each plane of padded x (4, Hp, Wp) with a centred mask; zero outside support.

    With the native kernel: sums of mask runs over float64 prefix sums (exact to float32
    rounding, rows in parallel threads); else ``cv2.filter2D`` (its DFT), a thread per plane.
    """
    if native_available():
        return native_correlate(x, mask, pad, hw)
    h, w = hw
    hy, hx = mask.shape[0] // 2, mask.shape[1] // 2
    k = mask.astype(np.float32)
    out = np.zeros_like(x)
    ys, xs = slice(pad - hy, pad + h + hy), slice(pad - hx, pad + w + hx)

    def plane(c: int) -> None:
        out[c, ys, xs] = cv2.filter2D(x[c, ys, xs], -1, k, borderType=cv2.BORDER_CONSTANT)

    list(plane_pool().map(plane, range(x.shape[0])))
    return out


def _persistent(key: tuple) -> bool:
    """Whether a cup map serves every yaw (circles do not turn): kept for the whole matching."""
    return key[0] == "circle"


def _yaw_free(ch: Channel) -> bool:
    """Whether every cup map of a channel is persistent (it can be scored after all blocks)."""
    return all(_persistent(c.key) for c in ch.cups)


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

    backend = match_backend()
    # native: only the pixels that see some Q > 0 within the footprints' reach; elsewhere every
    # channel scores exactly 0 (zero sums of exact prefix sums), so the result there is what
    # best = -1, arg = 0 decode to (O_Q 0, channel 0): the lowest channel of a tie at 0
    spans = live_spans(q, reach) if backend == "native" else None
    best = np.full((h, w), -1.0, np.float32)
    arg = np.zeros((h, w), np.int32)
    maps: dict[tuple, np.ndarray] = {}
    t_conv = 0.0
    deferred: list[Channel] = []  # native: channels of persistent maps only, scored in one call
    # Yaw blocks of _GROUP consecutive yaws: maps of yaw-dependent shapes (rectangles, image
    # cups) live for one block; each footprint's distinct channels in a block go to one call.
    yaws = sorted({round(c.yaw_deg, 9) for c in channels if c.duplicate_of is None})
    for b in range(0, len(yaws), _GROUP):
        block = set(yaws[b : b + _GROUP])
        for key in [k for k in maps if not _persistent(k)]:
            del maps[key]
        groups = [[c for c in channels if c.footprint == fi and c.duplicate_of is None
                   and round(c.yaw_deg, 9) in block] for fi in range(len(footprints))]
        groups = [g for g in groups if g]
        for c in (cup for chans in groups for ch in chans for cup in ch.cups):
            if c.key not in maps:
                tc = time.perf_counter()
                maps[c.key] = _correlate_planes(x, c.mask, pad, (h, w))
                t_conv += time.perf_counter() - tc
        if backend == "native":
            chans = [ch for g in groups for ch in g]
            deferred += [ch for ch in chans if _yaw_free(ch)]
            _native_block([ch for ch in chans if not _yaw_free(ch)], maps, pad, params, best,
                          arg, spans)
            continue
        for chans in groups:
            backend = _torch_group(chans, maps, pad, (h, w), params, best, arg)
    _native_block(deferred, maps, pad, params, best, arg, spans)  # every yaw at once: maps cached
    t_end = time.perf_counter()
    o_q, o_type, o_rot = _decode(best, arg, channels)
    return MatchResult(
        o_q=o_q, o_type=o_type, o_rot=o_rot, footprints=list(footprints), channels=channels,
        params=params, backend=backend,
        timings_ms={"total": (time.perf_counter() - t0) * 1e3, "plan": (t_plan - t0) * 1e3,
                    "correlate": t_conv * 1e3, "channels": (t_end - t_plan - t_conv) * 1e3},
    )


#: Rows per span of :func:`live_spans`.
SPAN_ROWS = 16


def live_spans(q: np.ndarray, reach: int) -> list[tuple[int, int, int, int]]:
    """Rectangles (v0, v1, u0, u1), bands of :data:`SPAN_ROWS` rows, that hold every pixel with
    some Q > 0 within ``reach`` pixels (rows and columns) of it: the only pixels where any
    footprint scores above 0."""
    h, w = q.shape
    cum = np.zeros((h + 1, w), np.int32)
    np.cumsum(q > 0, axis=0, out=cum[1:])
    out = []
    for v0 in range(0, h, SPAN_ROWS):
        v1 = min(h, v0 + SPAN_ROWS)
        cols = np.flatnonzero(cum[min(h, v1 + reach)] - cum[max(0, v0 - reach)])
        if len(cols):
            out.append((v0, v1, max(0, int(cols[0]) - reach), min(w, int(cols[-1]) + reach + 1)))
    return out


def _native_block(chans: list[Channel], maps: dict[tuple, np.ndarray], pad: int,
                  params: MatchParams, best: np.ndarray, arg: np.ndarray,
                  spans: list[tuple[int, int, int, int]] | None = None) -> None:
    """Score a block's channels with the C kernel (over ``spans``, else every pixel), merging
    into best/arg in place."""
    if not chans:
        return
    cups = [(maps[c.key], pad + c.dy, pad + c.dx) for ch in chans for c in ch.cups]
    starts = np.cumsum([0] + [len(ch.cups) for ch in chans])
    native_update(best, arg, cups, starts, [ch.weight for ch in chans],
                  [1.0 / ch.area_px for ch in chans],
                  [1.0 / c.area_px for ch in chans for c in ch.cups],
                  [ch.index for ch in chans], params.inv_sigma2, params.per_cup, spans)


def _torch_group(chans: list[Channel], maps: dict[tuple, np.ndarray], pad: int,
                 hw: tuple[int, int], params: MatchParams, best: np.ndarray,
                 arg: np.ndarray) -> str:
    """Score one footprint's channels of a block with the torch kernel; returns the backend."""
    h, w = hw
    if 1 < len(chans) < _GROUP:  # pad to a full group: a repeated channel is harmless
        chans = chans + [chans[-1]] * (_GROUP - len(chans))
    views = [torch.from_numpy(maps[c.key])[:, pad + c.dy : pad + c.dy + h,
                                           pad + c.dx : pad + c.dx + w]
             for ch in chans for c in ch.cups]
    p = torch.tensor([[ch.weight, 1.0 / ch.area_px, params.inv_sigma2] for ch in chans],
                     dtype=torch.float32)
    inv_cup = torch.tensor([[1.0 / c.area_px for c in ch.cups] for ch in chans],
                           dtype=torch.float32)
    chi = torch.tensor([ch.index for ch in chans], dtype=torch.int32)
    return _run_update(params.per_cup, torch.from_numpy(best), torch.from_numpy(arg), p, chi,
                       inv_cup, *views)

