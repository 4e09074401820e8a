"""Thread pools of the native libraries that one detection drives.

PyTorch runs the network and the matching on its OpenMP threads, one per core. NumPy and OpenCV
each bring an OpenBLAS with a thread pool of its own, whose threads keep spinning for a while
after every matrix product. The detection's products are tiny (3-vectors, plane fits), so their
extra threads gain nothing, but their spinning takes cores from the network. On the 2-core
development machine that made the network forward of a 640x480 scene take about twice its
time (about 95 ms instead of 45 ms). :func:`single_threaded_blas` keeps OpenBLAS on the calling
thread for the length of a block and restores the previous setting afterwards, so a user's own
NumPy work outside the pipeline is unaffected.
"""

from __future__ import annotations

import contextlib
import functools
import threading
from typing import Any, Callable, Iterator, TypeVar

__all__ = ["single_threaded_blas", "blas_single_threaded"]

F = TypeVar("F", bound=Callable[..., Any])

_lock = threading.Lock()
_controller: Any = None


def _blas_controller() -> Any:
    """A threadpoolctl controller of the BLAS libraries loaded now (made once), or None."""
    global _controller
    with _lock:
        if _controller is None:
            import cv2  # noqa: F401  (its OpenBLAS must be loaded to be found)
            import numpy  # noqa: F401
            try:
                from threadpoolctl import ThreadpoolController
            except ImportError:  # optional at run time: only speed depends on it
                _controller = False
            else:
                _controller = ThreadpoolController().select(user_api="blas")
        return _controller or None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Within the block, every loaded OpenBLAS uses one thread (restored on exit)."""
    ctl = _blas_controller()
    if ctl is None or not ctl.lib_controllers:
        yield
        return
    with ctl.limit(limits=1):
        yield


def blas_single_threaded(fn: F) -> F:
    """Decorator: run ``fn`` inside :func:`single_threaded_blas`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with single_threaded_blas():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]

