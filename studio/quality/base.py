"""The registry that picks analytic or network Q (the interface is in :mod:`.interface`)."""

from __future__ import annotations

import functools
from pathlib import Path

from ..errors import StudioError
from ..params.detect import QUALITY_SOURCES
from .interface import QualityInputs, QualitySource

__all__ = ["QualityInputs", "QualitySource", "get_quality_source", "available_sources"]


def available_sources() -> tuple[str, ...]:
    """Names accepted by :func:`get_quality_source`."""
    return QUALITY_SOURCES


def get_quality_source(
    name: str = "auto", checkpoint: str | Path | None = None, adapt_norm: bool = False
) -> tuple[QualitySource, str]:
    """The quality source called ``name`` and a one-line message on what was chosen and why.

    "auto" uses the network when its checkpoint exists (the shipped one unless ``checkpoint``
    names another) and falls back to the analytic Q otherwise; "network" raises if it cannot
    load; "analytic" always works. ``adapt_norm``: the network normalises each image by its
    own statistics (``InferenceParams.adapt_norm``).
    """
    from .analytic import AnalyticQuality

    if name not in available_sources():
        raise StudioError("unknown quality source", field="quality",
                          expected=" | ".join(available_sources()), actual=name)
    if name == "analytic":
        return AnalyticQuality(), "quality: analytic (1 - S_Std on the foreground)"
    try:
        from .network import default_checkpoint
    except ImportError as exc:  # network module not installed in this build
        if name == "network":
            raise StudioError(f"the quality network is unavailable: {exc}", field="quality") from exc
        return AnalyticQuality(), "quality: analytic (network module unavailable)"
    path = Path(checkpoint) if checkpoint is not None else default_checkpoint()
    if path is None or not path.is_file():
        if name == "network":
            raise StudioError("no network checkpoint found", file=path, field="quality")
        return AnalyticQuality(), f"quality: analytic (no network checkpoint at {path})"
    st = path.stat()
    return _cached_network(str(path.resolve()), st.st_mtime_ns, st.st_size, bool(adapt_norm)), \
        f"quality: network ({path.name}{', image-adapted norms' if adapt_norm else ''})"


@functools.lru_cache(maxsize=2)
def _cached_network(path: str, mtime_ns: int, size: int, adapt_norm: bool = False
                    ) -> QualitySource:
    """The network loaded from ``path`` once per file version (mtime and size are the key)."""
    from .network import InferenceParams, NetworkQuality

    return NetworkQuality.load(path, InferenceParams(adapt_norm=adapt_norm))
