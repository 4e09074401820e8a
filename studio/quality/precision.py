"""Numeric precision of the network: bf16 autocast with channels-last where the hardware has
native bf16 (CPUs with AMX or AVX512-BF16, CUDA GPUs), fp32 elsewhere."""

from __future__ import annotations

import contextlib
import functools
from typing import Iterator

import torch

from ..errors import StudioError
from ..machine import cpu_flags

__all__ = ["PRECISIONS", "cpu_has_bf16", "resolve_precision", "autocast"]

PRECISIONS = ("auto", "fp32", "bf16")


@functools.lru_cache(maxsize=1)
def cpu_has_bf16() -> bool:
    """True if /proc/cpuinfo lists amx_bf16 or avx512_bf16 (Linux; False elsewhere)."""
    return bool({"amx_bf16", "avx512_bf16"} & cpu_flags())


def resolve_precision(name: str, device: torch.device) -> str:
    """"fp32" or "bf16" for a requested precision on ``device`` ("auto": bf16 where native)."""
    if name not in PRECISIONS:
        raise StudioError("unknown precision", field="precision", expected=" | ".join(PRECISIONS),
                          actual=name)
    if name != "auto":
        return name
    if device.type == "cuda":
        return "bf16"
    return "bf16" if cpu_has_bf16() else "fp32"


@contextlib.contextmanager
def autocast(precision: str, device: torch.device) -> Iterator[None]:
    """bf16 autocast on ``device`` for precision "bf16", nothing for "fp32"."""
    if precision == "bf16":
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            yield
    else:
        yield
