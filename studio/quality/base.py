"""The registry that picks analytic or network Q (the interface is in :mod:`.interface`)."""

from __future__ import annotations

import functools
import threading
from pathlib import Path

from ..errors import StudioError
from ..params.detect import QUALITY_SOURCES
from .interface import QualityInputs, QualitySource

__all__ = ["QualityInputs", "QualitySource", "get_quality_source", "available_sources",
           "prefetch_quality_source"]

#: Held while a network loads: a second caller (e.g. a detection while a prefetch loads) waits
#: for the first load and then gets its cached network, instead of loading it twice.
_load_lock = threading.RLock()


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
    own statistics (``InferenceParams.adapt_norm``). The network is loaded once per file
    version and kept (two at most); concurrent calls load it once.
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
    with _load_lock:
        net = _cached_network(str(path.resolve()), st.st_mtime_ns, st.st_size, bool(adapt_norm))
    return net, f"quality: network ({path.name}{', image-adapted norms' if adapt_norm else ''})"


def prefetch_quality_source(name: str = "auto", checkpoint: str | Path | None = None,
                            adapt_norm: bool = False) -> threading.Thread | None:
    """Start loading what ``get_quality_source(name, checkpoint, adapt_norm)`` will return, on a
    daemon thread, and return that thread (None where there is nothing to load: "analytic", an
    unknown name, or no network module).

    The later call of :func:`get_quality_source` waits for this load and returns its network.
    A failed load is dropped here: the later call tries again and raises its error, unchanged,
    in the caller's thread. The network module (and torch) is imported here, in the calling
    thread, so that no two threads import modules at once; the load itself (checkpoint,
    digest, batch-norm folding, int8 quantisation) runs in torch's kernels, which release the
    GIL, so on two cores it overlaps a detection's NumPy and OpenCV work. It runs them on one
    thread (the caller's threads keep their own count): beside the caller's work, a second
    one only makes each op wait for a core (on a 2-core AMD EPYC: 0.5 s on one thread,
    1.2-1.8 s on two while another process was busy).
    """
    if name not in available_sources() or name == "analytic":
        return None
    try:
        import torch

        from . import int8, network  # noqa: F401  (imported in this thread: see above)
    except ImportError:
        return None
    threads = torch.get_num_threads()  # also fixes this thread's own count before the load

    def load() -> None:
        with _load_lock:  # the caller's own call waits until the count is restored
            torch.set_num_threads(1)
            try:
                get_quality_source(name, checkpoint, adapt_norm)
            except BaseException:  # noqa: BLE001  (the caller's own call raises it again)
                pass
            finally:
                torch.set_num_threads(threads)

    thread = threading.Thread(target=load, name="studio-quality-prefetch", daemon=True)
    thread.start()
    return thread


@functools.lru_cache(maxsize=2)
def _cached_network(path: str, mtime_ns: int, size: int, adapt_norm: bool = False
                    ) -> QualitySource:
    """The network loaded from ``path`` once per file version (mtime and size are the key)."""
    from .network import InferenceParams, NetworkQuality

    return NetworkQuality.load(path, InferenceParams(adapt_norm=adapt_norm))
