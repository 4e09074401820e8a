"""The 'native' backend: the fused channel update as a small C kernel, compiled ahead of time.

The C source below is built once per machine with the system C compiler (``$CC``, else ``cc``)
into the kernel cache (``$STUDIO_CACHE_DIR``, else ``$XDG_CACHE_HOME/studio``, else
``~/.cache/studio``) and loaded with ctypes in every later process in about a millisecond: no
torch.compile at start-up. The build takes well under a second, happens on first use and is
atomic (temp file, rename), so concurrent processes never load a half-written library. Rows of
the image are split over threads (ctypes releases the GIL). Same maths, same order of float32
operations and same tie rule as the torch kernels (:mod:`studio.matching.kernels`).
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

__all__ = ["native_available", "native_update", "kernel_cache_dir"]

log = logging.getLogger(__name__)

_SOURCE = r"""
#include <stdlib.h>

/* Score channels c of cups k and merge them into best/arg (H, W) for rows v0..v1-1.
   cup_ptr[k]: plane 0 of cup k's correlation map at the cup's offset for output pixel (0, 0);
   planes (Q, Nx, Ny, Nz) are plane_stride floats apart, rows row_stride floats apart. */
void studio_match_rows(int n_chan, const int *cup_start, const float *const *cup_ptr,
                       const float *inv_cup, const float *weight, const float *inv_area,
                       const int *chan_id, float inv_s2, int per_cup, long plane_stride,
                       long row_stride, int w, int v0, int v1, float *best, int *arg)
{
    float *buf = (float *)malloc(sizeof(float) * 5 * (size_t)w);
    if (!buf) return;
    float *s0 = buf, *s1 = buf + w, *s2 = buf + 2 * w, *s3 = buf + 3 * w, *a = buf + 4 * w;
    for (int v = v0; v < v1; ++v) {
        float *brow = best + (long)v * w;
        int *arow = arg + (long)v * w;
        for (int c = 0; c < n_chan; ++c) {
            int k0 = cup_start[c], k1 = cup_start[c + 1];
            for (int k = k0; k < k1; ++k) {
                const float *p0 = cup_ptr[k] + (long)v * row_stride;
                const float *p1 = p0 + plane_stride, *p2 = p1 + plane_stride;
                const float *p3 = p2 + plane_stride;
                float ic = inv_cup[k];
                if (k == k0) {
                    for (int u = 0; u < w; ++u) {
                        s0[u] = p0[u]; s1[u] = p1[u]; s2[u] = p2[u]; s3[u] = p3[u];
                        a[u] = p0[u] * ic;
                    }
                } else {
                    for (int u = 0; u < w; ++u) {
                        s0[u] = s0[u] + p0[u]; s1[u] = s1[u] + p1[u];
                        s2[u] = s2[u] + p2[u]; s3[u] = s3[u] + p3[u];
                        float q = p0[u] * ic;
                        a[u] = q < a[u] ? q : a[u];
                    }
                }
            }
            float wt = weight[c], ia = inv_area[c];
            int id = chan_id[c];
            for (int u = 0; u < w; ++u) {
                float av = per_cup ? a[u] : s0[u] * ia;
                float mx = s1[u] * ia, my = s2[u] * ia, mz = s3[u] * ia;
                float var = 1.0f - (mx * mx + my * my + mz * mz);
                var = var > 0.0f ? var : 0.0f;
                float sc = wt * av / (1.0f + var * inv_s2);
                int take = (sc > brow[u]) | ((sc == brow[u]) & (id < arow[u]));
                brow[u] = take ? sc : brow[u];
                arow[u] = take ? id : arow[u];
            }
        }
    }
    free(buf);
}
"""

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


def _cpu_flags() -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where unreadable)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _compile_flags() -> list[str]:
    """Optimisation flags: AVX2 + FMA where the CPU has them (x86-64), else the baseline."""
    flags = ["-O3", "-shared", "-fPIC", "-ffp-contract=off", "-std=c99"]
    if platform.machine() in ("x86_64", "AMD64") and {"avx2", "fma"} <= _cpu_flags():
        flags += ["-mavx2", "-mfma"]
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
    fn = lib.studio_match_rows
    fn.restype = None
    fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                   ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_float,
                   ctypes.c_int, ctypes.c_long, ctypes.c_long, ctypes.c_int, ctypes.c_int,
                   ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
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


def native_update(best: np.ndarray, arg: np.ndarray, cups: Sequence[tuple[np.ndarray, int, int]],
                  cup_start: Sequence[int], weight: Sequence[float], inv_area: Sequence[float],
                  inv_cup: Sequence[float], chan_id: Sequence[int], inv_s2: float,
                  per_cup: bool) -> None:
    """Score channels and merge them into ``best`` (float32) / ``arg`` (int32) (H, W) in place.

    ``cups``: per cup of every channel (channel-major), its correlation map (4, Hp, Wp) float32
    C-contiguous and the (row, column) of the map element under output pixel (0, 0);
    ``cup_start`` (channels + 1): where each channel's cups start in ``cups``.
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
    fn = _lib.studio_match_rows

    def band(v0: int, v1: int) -> None:
        fn(n_chan, starts.ctypes.data, ptrs.ctypes.data, ic.ctypes.data, wt.ctypes.data,
           ia.ctypes.data, ids.ctypes.data, float(inv_s2), int(per_cup), plane, row, w, v0, v1,
           best.ctypes.data, arg.ctypes.data)

    n = min(_threads(), h)
    if n <= 1:
        band(0, h)
        return
    edges = [h * i // n for i in range(n + 1)]
    futures = [_executor().submit(band, a, b) for a, b in zip(edges[:-1], edges[1:])]
    for f in futures:
        f.result()
