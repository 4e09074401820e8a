"""The 'native' backend: the fused channel update as a small C kernel, compiled ahead of time.

The C source below is built once per machine with the system C compiler (``$CC``, else ``cc``)
into the kernel cache (``$STUDIO_CACHE_DIR``, else ``$XDG_CACHE_HOME/studio``, else
``~/.cache/studio``) and loaded with ctypes in every later process in about a millisecond: no
torch.compile at start-up. The build takes well under a second, happens on first use and is
atomic (temp file, rename), so concurrent processes never load a half-written library. Rows of
the image are split over threads (ctypes releases the GIL) and swept in column tiles; each
vector of 8 (AVX2) or 16 (AVX-512) pixels keeps every channel's sums in registers while all the
channels of a call are scored against it. Same maths, same order of float32 operations and
same tie rule as the torch kernels (:mod:`studio.matching.kernels`). The same library computes
the cup correlations (:func:`native_correlate`): runs of mask pixels summed over float64
prefix sums of the image rows.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Sequence

import numpy as np

from ..machine import cpu_flags

__all__ = ["native_available", "native_update", "native_correlate", "mask_runs",
           "kernel_cache_dir", "plane_pool"]

log = logging.getLogger(__name__)

_SOURCE = r"""
#include <stdlib.h>
#include <string.h>

#ifdef __AVX512F__
#define L 16
#else
#define L 8
#endif
typedef float vf __attribute__((vector_size(4 * L)));
typedef int vi __attribute__((vector_size(4 * L)));

static inline vf ld(const float *p) { vf r; memcpy(&r, p, sizeof r); return r; }
static inline vi ldi(const int *p) { vi r; memcpy(&r, p, sizeof r); return r; }
static inline vf sel(vi m, vf a, vf b) { return (vf)(((vi)a & m) | ((vi)b & ~m)); }

/* One pixel, scalar: the same float32 operations in the same order as the vector path. */
static void one(int n_chan, const int *cup_start, const float *const *cup_ptr,
                const float *inv_cup, const float *weight, const float *inv_area,
                const int *chan_id, float inv_s2, int per_cup, long plane_stride, long off,
                float *best, int *arg)
{
    float bb = *best;
    int ab = *arg;
    for (int c = 0; c < n_chan; ++c) {
        int k0 = cup_start[c], k1 = cup_start[c + 1];
        const float *p = cup_ptr[k0] + off;
        float s0 = p[0], s1 = p[plane_stride], s2 = p[2 * plane_stride], s3 = p[3 * plane_stride];
        float a = s0 * inv_cup[k0];
        for (int k = k0 + 1; k < k1; ++k) {
            p = cup_ptr[k] + off;
            s0 = s0 + p[0]; s1 = s1 + p[plane_stride];
            s2 = s2 + p[2 * plane_stride]; s3 = s3 + p[3 * plane_stride];
            float q = p[0] * inv_cup[k];
            a = q < a ? q : a;
        }
        float ia = inv_area[c];
        float av = per_cup ? a : s0 * ia;
        float mx = s1 * ia, my = s2 * ia, mz = s3 * ia;
        float var = 1.0f - (mx * mx + my * my + mz * mz);
        var = var > 0.0f ? var : 0.0f;
        float sc = weight[c] * av / (1.0f + var * inv_s2);
        int id = chan_id[c];
        int take = (sc > bb) | ((sc == bb) & (id < ab));
        bb = take ? sc : bb;
        ab = take ? id : ab;
    }
    *best = bb;
    *arg = ab;
}

/* Score channels c of cups k and merge them into best/arg (H, W, row length w) for rows
   v0..v1-1 and columns u0..u1-1, L pixels at a time, every channel's sums in registers.
   cup_ptr[k]: plane 0 of cup k's correlation map at the cup's offset for output pixel (0, 0);
   planes (Q, Nx, Ny, Nz) are plane_stride floats apart, rows row_stride floats apart. */
static inline __attribute__((always_inline)) void
tile(int n_chan, const int *cup_start, const float *const *cup_ptr, const float *inv_cup,
     const float *weight, const float *inv_area, const int *chan_id, float inv_s2,
     const int per_cup, long plane_stride, long row_stride, int w, int u0, int u1, int v0,
     int v1, float *best, int *arg)
{
    const vf zero = {0}, one_v = zero + 1.0f, s2v = zero + inv_s2;
    const long ps = plane_stride;
    for (int v = v0; v < v1; ++v) {
        float *brow = best + (long)v * w;
        int *arow = arg + (long)v * w;
        int u = u0;
        for (; u + L <= u1; u += L) {
            long off = (long)v * row_stride + u;
            vf bb = ld(brow + u);
            vi ab = ldi(arow + u);
            for (int c = 0; c < n_chan; ++c) {
                int k0 = cup_start[c], k1 = cup_start[c + 1];
                const float *p = cup_ptr[k0] + off;
                vf s0 = ld(p), s1 = ld(p + ps), s2 = ld(p + 2 * ps), s3 = ld(p + 3 * ps);
                vf a = s0 * inv_cup[k0];
                for (int k = k0 + 1; k < k1; ++k) {
                    p = cup_ptr[k] + off;
                    vf q0 = ld(p);
                    s0 = s0 + q0; s1 = s1 + ld(p + ps);
                    s2 = s2 + ld(p + 2 * ps); s3 = s3 + ld(p + 3 * ps);
                    if (per_cup) {
                        vf q = q0 * inv_cup[k];
                        a = sel(q < a, q, a);
                    }
                }
                float ia = inv_area[c];
                vf av = per_cup ? a : s0 * ia;
                vf mx = s1 * ia, my = s2 * ia, mz = s3 * ia;
                vf var = one_v - (mx * mx + my * my + mz * mz);
                var = sel(var > zero, var, zero);
                vf sc = weight[c] * av / (one_v + var * s2v);
                vi id = (vi){0} + chan_id[c];
                vi take = (sc > bb) | ((sc == bb) & (id < ab));
                bb = sel(take, sc, bb);
                ab = (id & take) | (ab & ~take);
            }
            memcpy(brow + u, &bb, sizeof bb);
            memcpy(arow + u, &ab, sizeof ab);
        }
        for (; u < u1; ++u)
            one(n_chan, cup_start, cup_ptr, inv_cup, weight, inv_area, chan_id, inv_s2, per_cup,
                ps, (long)v * row_stride + u, brow + u, arow + u);
    }
}

void studio_match_tile(int n_chan, const int *cup_start, const float *const *cup_ptr,
                       const float *inv_cup, const float *weight, const float *inv_area,
                       const int *chan_id, float inv_s2, int per_cup, long plane_stride,
                       long row_stride, int w, int u0, int u1, int v0, int v1, float *best,
                       int *arg)
{
    if (per_cup)
        tile(n_chan, cup_start, cup_ptr, inv_cup, weight, inv_area, chan_id, inv_s2, 1,
             plane_stride, row_stride, w, u0, u1, v0, v1, best, arg);
    else
        tile(n_chan, cup_start, cup_ptr, inv_cup, weight, inv_area, chan_id, inv_s2, 0,
             plane_stride, row_stride, w, u0, u1, v0, v1, best, arg);
}
/* Correlation of one image plane with a binary mask given as runs of pixels: for run k, mask
   row offset dy[k] and columns a[k]..b[k] (inclusive) from the mask centre. x: the plane's
   pixel (0, 0), h x w pixels, rows sx floats apart, zero outside. out: the output element of
   image pixel (-oy, -ox), rows so floats apart, w + 2 ox wide; rows t0..t1-1 of it. Sums run
   over float64 prefix sums of the rows, extended by `left` zeros and `right` copies of the
   row total, so that runs clipped by the image border need no test. */
void studio_correlate_runs(const float *x, int h, int w, long sx, int n_runs, const int *dy,
                           const int *a, const int *b, int left, int right, float *out,
                           long so, int oy, int ox, int t0, int t1)
{
    long pw = (long)left + w + 1 + right;
    int ow = w + 2 * ox, dmin = 0, dmax = 0;
    for (int k = 0; k < n_runs; ++k) {
        dmin = dy[k] < dmin ? dy[k] : dmin;
        dmax = dy[k] > dmax ? dy[k] : dmax;
    }
    int r_lo = t0 - oy + dmin, r_hi = t1 - oy + dmax;  /* image rows these output rows reach */
    r_lo = r_lo < 0 ? 0 : r_lo;
    r_hi = r_hi > h ? h : r_hi;
    if (r_hi < r_lo) r_hi = r_lo;
    double *p = (double *)malloc(sizeof(double) * (size_t)(pw * (r_hi - r_lo + 1)));
    double *acc = (double *)malloc(sizeof(double) * (size_t)(ow > 0 ? ow : 1));
    if (!p || !acc) { free(p); free(acc); return; }
    for (int r = r_lo; r < r_hi; ++r) {
        double *q = p + (long)(r - r_lo) * pw;
        const float *xr = x + (long)r * sx;
        double s = 0.0;
        for (int k = 0; k <= left; ++k) q[k] = 0.0;
        for (int k = 0; k < w; ++k) { s += xr[k]; q[left + 1 + k] = s; }
        for (int k = 0; k < right; ++k) q[left + w + 1 + k] = s;
    }
    for (int t = t0; t < t1; ++t) {
        int i = t - oy;
        for (int u = 0; u < ow; ++u) acc[u] = 0.0;
        for (int k = 0; k < n_runs; ++k) {
            int r = i + dy[k];
            if (r < r_lo || r >= r_hi) continue;
            const double *q = p + (long)(r - r_lo) * pw + left;  /* q[m]: sum of m pixels */
            const double *hi = q + b[k] + 1 - ox, *lo = q + a[k] - ox;
            for (int u = 0; u < ow; ++u) acc[u] += hi[u] - lo[u];
        }
        float *o = out + (long)t * so;
        for (int u = 0; u < ow; ++u) o[u] = (float)acc[u];
    }
    free(p);
    free(acc);
}

"""

#: Output columns per kernel call: the map rows of a tile's cup offsets stay in the L2 cache.
TILE_COLUMNS = 256
_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_failed: str | None = None
_pool: ThreadPoolExecutor | None = None
_pool_pid = 0


def kernel_cache_dir() -> Path:
    """Kernel folder: $STUDIO_CACHE_DIR/kernels, else the XDG cache (~/.cache)/studio/kernels."""
    root = os.environ.get("STUDIO_CACHE_DIR")
    if root:
        return Path(root) / "kernels"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "studio" / "kernels"


def _compile_flags() -> list[str]:
    """Optimisation flags: AVX2 + FMA, and AVX-512 where the CPU has them (x86-64), else the
    baseline; no contraction to FMA, so that the float32 rounding is the torch kernels'."""
    flags = ["-O3", "-shared", "-fPIC", "-ffp-contract=off", "-std=c99"]
    cpu = cpu_flags()
    if platform.machine() in ("x86_64", "AMD64") and {"avx2", "fma"} <= cpu:
        flags += ["-mavx2", "-mfma"]
        if "avx512f" in cpu:  # 16 pixels per vector (the kernel's lane count follows)
            flags += ["-mavx512f"]
    return flags


def _build(cc: str, target: Path) -> None:
    """Compile the kernel into ``target`` through a temp file in the same folder (atomic)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        src = Path(tmp) / "match.c"
        src.write_text(_SOURCE)
        out = Path(tmp) / target.name
        res = subprocess.run([cc, *_compile_flags(), str(src), "-o", str(out)],
                             capture_output=True, text=True, timeout=120)
        if res.returncode != 0:
            raise OSError(f"{cc} failed: {res.stderr.strip()[:500]}")
        os.replace(out, target)


def _load() -> ctypes.CDLL:
    """Load the compiled kernel, building it first when the cache has none for this machine."""
    cc = os.environ.get("CC") or "cc"
    key = hashlib.sha256("\0".join([_SOURCE, *_compile_flags(), platform.machine(),
                                    platform.system()]).encode()).hexdigest()[:16]
    target = kernel_cache_dir() / f"match-{key}.so"
    if not target.exists():
        if shutil.which(cc) is None:
            raise OSError(f"no C compiler ({cc}) to build the matching kernel")
        _build(cc, target)
    lib = ctypes.CDLL(str(target))
    fn = lib.studio_match_tile
    fn.restype = None
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                   ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_float,
                   ctypes.c_int, ctypes.c_long, ctypes.c_long, ctypes.c_int, ctypes.c_int,
                   ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    cr = lib.studio_correlate_runs
    cr.restype = None
    cr.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_int,
                   ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                   ctypes.c_void_p, ctypes.c_long, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                   ctypes.c_int]
    return lib


def native_available() -> bool:
    """Whether the C kernel is loaded (built on first call; False, logged once, if it cannot be)."""
    global _lib, _failed
    if _lib is not None:
        return True
    if _failed is not None:
        return False
    with _lock:
        if _lib is None and _failed is None:
            try:
                _lib = _load()
            except (OSError, subprocess.SubprocessError) as exc:
                _failed = str(exc)
                log.warning("native matching kernel unavailable (%s): using torch", exc)
    return _lib is not None


def _threads() -> int:
    """Worker threads for the row bands: torch's intra-op thread count if loaded, else the CPUs."""
    import sys

    torch = sys.modules.get("torch")
    n = torch.get_num_threads() if torch is not None else (os.cpu_count() or 1)
    return max(1, min(int(n), 64))


def _executor() -> ThreadPoolExecutor:
    """The process-wide thread pool of the row bands (a new one in a forked child: the parent's
    threads do not exist there)."""
    global _pool, _pool_pid
    with _lock:
        if _pool is None or _pool_pid != os.getpid():
            _pool = ThreadPoolExecutor(max_workers=_threads(), thread_name_prefix="studio-match")
            _pool_pid = os.getpid()
        return _pool


def plane_pool() -> ThreadPoolExecutor:
    """The process-wide worker threads (as many as torch's intra-op threads, else the CPUs)."""
    return _executor()


def native_update(best: np.ndarray, arg: np.ndarray, cups: Sequence[tuple[np.ndarray, int, int]],
                  cup_start: Sequence[int], weight: Sequence[float], inv_area: Sequence[float],
                  inv_cup: Sequence[float], chan_id: Sequence[int], inv_s2: float,
                  per_cup: bool, spans: Sequence[tuple[int, int, int, int]] | None = None) -> None:
    """Score channels and merge them into ``best`` (float32) / ``arg`` (int32) (H, W) in place.

    ``cups``: per cup of every channel (channel-major), its correlation map (4, Hp, Wp) float32
    C-contiguous and the (row, column) of the map element under output pixel (0, 0);
    ``cup_start`` (channels + 1): where each channel's cups start in ``cups``. ``spans``: the
    rectangles (v0, v1, u0, u1) to score (disjoint row bands); None: the whole map.
    """
    if not native_available():
        raise RuntimeError("native matching kernel unavailable")
    h, w = best.shape
    # the C kernel writes through raw pointers: checked always (asserts vanish under python -O)
    if not (best.dtype == np.float32 and arg.dtype == np.int32 and arg.shape == best.shape
            and best.flags.c_contiguous and arg.flags.c_contiguous):
        raise ValueError("best / arg must be C-contiguous float32 / int32 maps of one shape")
    ptr = np.empty(len(cups), np.uint64)
    strides = set()
    for i, (m, r, c) in enumerate(cups):
        if not (m.dtype == np.float32 and m.flags.c_contiguous and m.ndim == 3 and m.shape[0] == 4
                and 0 <= r and r + h <= m.shape[1] and 0 <= c and c + w <= m.shape[2]):
            raise ValueError(f"correlation map {i} must be C-contiguous float32 (4, Hp, Wp) and "
                             "cover the output window")
        ptr[i] = m.ctypes.data + 4 * (r * m.shape[2] + c)
        strides.add((m.shape[1] * m.shape[2], m.shape[2]))
    if len(strides) != 1:
        raise ValueError("all correlation maps must have the same shape")
    plane, row = strides.pop()
    arrays = (np.asarray(cup_start, np.int32), ptr, np.asarray(inv_cup, np.float32),
              np.asarray(weight, np.float32), np.asarray(inv_area, np.float32),
              np.asarray(chan_id, np.int32))
    starts, ptrs, ic, wt, ia, ids = arrays
    n_chan = len(wt)
    fn = _lib.studio_match_tile

    tile = max(16, int(TILE_COLUMNS))

    def band(work: Sequence[tuple[int, int, int, int]]) -> None:
        for v0, v1, ua, ub in work:
            for u0 in range(ua, ub, tile):
                fn(n_chan, starts.ctypes.data, ptrs.ctypes.data, ic.ctypes.data, wt.ctypes.data,
                   ia.ctypes.data, ids.ctypes.data, float(inv_s2), int(per_cup), plane, row, w,
                   u0, min(ub, u0 + tile), v0, v1, best.ctypes.data, arg.ctypes.data)

    n = min(_threads(), h)
    if spans is None:
        edges = [h * i // n for i in range(n + 1)]
        parts = [[(a, b, 0, w)] for a, b in zip(edges[:-1], edges[1:]) if b > a]
    else:
        parts = _share(spans, n)
    if len(parts) <= 1:
        band(parts[0] if parts else [])
        return
    futures = [_executor().submit(band, p) for p in parts]
    for f in futures:
        f.result()


def _share(spans: Sequence[tuple[int, int, int, int]],
           n: int) -> list[list[tuple[int, int, int, int]]]:
    """``spans`` (v0, v1, u0, u1) in order, cut into at most ``n`` runs of about equal area."""
    area = np.cumsum([(v1 - v0) * max(0, u1 - u0) for v0, v1, u0, u1 in spans])
    if not len(area) or area[-1] == 0:
        return []
    owner = np.minimum((area - 1) * n // area[-1], n - 1)
    return [[s for s, o in zip(spans, owner) if o == k] for k in range(n) if (owner == k).any()]


def mask_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The True pixels of a centred mask as runs: (row offset, first, last column) from the
    centre, int32 arrays."""
    m = np.asarray(mask, bool)
    hy, hx = m.shape[0] // 2, m.shape[1] // 2
    edges = np.diff(np.pad(m, ((0, 0), (1, 1))).astype(np.int8), axis=1)
    rows, starts = np.nonzero(edges == 1)
    _, ends = np.nonzero(edges == -1)  # row-major order: the same runs, in the same order
    return ((rows - hy).astype(np.int32), (starts - hx).astype(np.int32),
            (ends - 1 - hx).astype(np.int32))


def native_correlate(x: np.ndarray, mask: np.ndarray, pad: int, hw: tuple[int, int]) -> np.ndarray:
    """Each plane of padded x (planes, Hp, Wp; the h x w image at (pad, pad)) correlated with a
    centred mask by the C kernel, in float64 prefix sums: maps like x, float32, zero beyond
    the mask's reach (as ``cv2.filter2D`` with a zero border, rounded once to float32)."""
    if not native_available():
        raise RuntimeError("native matching kernel unavailable")
    h, w = hw
    hy, hx = mask.shape[0] // 2, mask.shape[1] // 2
    if not (x.dtype == np.float32 and x.flags.c_contiguous and x.ndim == 3
            and pad >= max(hy, hx) and x.shape[1] >= h + 2 * pad and x.shape[2] >= w + 2 * pad):
        raise ValueError("x must be C-contiguous float32 (planes, Hp, Wp) padded planes that "
                         "hold the image and the mask's reach")
    dy, a, b = mask_runs(mask)
    left, right = hx - int(a.min(initial=0)), hx + int(b.max(initial=0)) + 1
    out = np.zeros_like(x)
    wp = x.shape[2]
    fn = _lib.studio_correlate_runs
    rows_out = h + 2 * hy

    def part(c: int, t0: int, t1: int) -> None:
        fn(x[c].ctypes.data + 4 * (pad * wp + pad), h, w, wp, len(dy), dy.ctypes.data,
           a.ctypes.data, b.ctypes.data, left, right,
           out[c].ctypes.data + 4 * ((pad - hy) * wp + pad - hx), wp, hy, hx, t0, t1)

    n = max(1, _threads())
    cuts = [rows_out * i // n for i in range(n + 1)]
    jobs = [(c, t0, t1) for c in range(x.shape[0]) for t0, t1 in zip(cuts[:-1], cuts[1:])
            if t1 > t0]
    for f in [_executor().submit(part, *j) for j in jobs]:
        f.result()
    return out
