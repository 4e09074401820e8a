"""The machine a figure was measured on (CPU, cores, library versions, vector units), for
benchmark records."""

from __future__ import annotations

import functools
import os
import platform
from pathlib import Path
from typing import Any

__all__ = ["machine_info", "cpu_flags", "cpu_capability"]


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where unreadable: not Linux)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def cpu_capability() -> dict[str, Any]:
    """The CPU's vector units: ``vector`` ("AMX", "AVX-512", "AVX2" or "baseline": the widest
    it has), ``bf16`` (native bf16: AMX-BF16 or AVX512-BF16), the flags behind them and
    torch's own reading (``torch.backends.cpu.get_cpu_capability()``, the kernels it picks)."""
    import torch

    f = cpu_flags()
    vector = ("AMX" if "amx_tile" in f else "AVX-512" if "avx512f" in f
              else "AVX2" if "avx2" in f else "baseline")
    wanted = ("avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile", "amx_bf16")
    return {"vector": vector, "bf16": bool({"amx_bf16", "avx512_bf16"} & f),
            "flags": [x for x in wanted if x in f],
            "torch": str(torch.backends.cpu.get_cpu_capability())}


def machine_info() -> dict[str, Any]:
    """CPU model, core count and library versions, for the README tables."""
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "torch": torch.__version__, "python": platform.python_version()}
