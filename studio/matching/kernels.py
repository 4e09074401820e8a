"""The fused per-channel update (score G channels, merge into the running max/argmax) and
the choice of backend that runs it."""

from __future__ import annotations

import contextlib
import logging
import os
import threading
from typing import Callable, Iterator

import torch

from ..errors import StudioError

__all__ = ["BACKENDS", "match_backend", "backend_override", "set_long_running", "quick_backend",
           "requested_backend", "compile_settings"]

log = logging.getLogger(__name__)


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


#: Backends a caller may ask for (``auto`` resolves to one of the other three).
BACKENDS = ("auto", "native", "compiled", "eager")
_long_running = False


@contextlib.contextmanager
def backend_override(name: str) -> Iterator[None]:
    """Within the block (this thread only), use backend ``name`` (one of :data:`BACKENDS`).

    The dashboard matches with :func:`quick_backend` while the compiled kernels are still being
    built in the background, so that its first result does not wait for compilation.
    """
    before = getattr(_local, "backend", None)
    _local.backend = name
    try:
        yield
    finally:
        _local.backend = before


def set_long_running(flag: bool = True) -> None:
    """Declare that this process matches many frames (dashboard, --watch, many scenes).

    Only matters where the native kernel is unavailable: 'auto' then compiles with
    torch.compile (seconds once, faster per frame) instead of running eagerly.
    """
    global _long_running
    _long_running = bool(flag)


def requested_backend() -> str:
    """The backend asked for: :func:`backend_override`, else $STUDIO_MATCH_BACKEND, else 'auto'."""
    want = (getattr(_local, "backend", None) or os.environ.get("STUDIO_MATCH_BACKEND") or "auto")
    want = want.strip().lower()
    if want not in BACKENDS:
        raise StudioError("unknown backend", field="STUDIO_MATCH_BACKEND",
                          expected=", ".join(BACKENDS), actual=want)
    return want


def match_backend() -> str:
    """The fused-kernel backend in use: 'native' (the C kernel), 'compiled' or 'eager'.

    'auto' takes the native kernel (built once per machine, loaded in a millisecond); without
    it, torch.compile in a long-running process (:func:`set_long_running`), else eager. A
    backend that is unavailable (no C compiler, a compile failure) falls back to eager.
    """
    from .native import native_available

    want = requested_backend()
    if want == "auto":
        if native_available():
            return "native"
        want = "compiled" if _long_running else "eager"
    if want == "native":
        return "native" if native_available() else "eager"
    if want == "compiled" and not _compile_failed:
        return "compiled"
    return "eager"


def quick_backend() -> str:
    """A backend that needs no compilation in this process: 'native' if available, else 'eager'."""
    from .native import native_available

    return "native" if native_available() else "eager"


def _kernel(per_cup: bool) -> Callable:
    """The per-channel update function for the active backend (compiled once per process)."""
    fn = _update_min if per_cup else _update_mean
    if match_backend() != "compiled":
        return fn
    with _lock:
        if per_cup not in _compiled:
            _compiled[per_cup] = torch.compile(fn, dynamic=True)
        return _compiled[per_cup]


#: Compiler settings of the matching kernels, applied only while they run (see compile_settings).
_RECOMPILE_LIMIT = 64
_scope_lock = threading.Lock()
_scope_depth = 0
_scope_saved: list[Callable[[], None]] = []


def _apply_compile_settings() -> list[Callable[[], None]]:
    """Set the kernels' dynamo settings; return the undo steps (previous values)."""
    import torch._dynamo

    undo: list[Callable[[], None]] = []
    dyn = torch._dynamo.config
    before = dyn.cache_size_limit
    dyn.cache_size_limit = max(before, _RECOMPILE_LIMIT)
    undo.append(lambda: setattr(dyn, "cache_size_limit", before))
    # Stop dynamo equating sizes that happen to coincide (view offsets, cup map sizes). With
    # duck shapes, the kernels compiled during warm-up carried guards such as "the storage
    # offsets of two views are equal", which real scenes break: the first edit after warm-up
    # then recompiled for 15-20 s. Without them one compiled graph per (cups, yaw-group) serves
    # all. Both settings are read when dynamo traces, i.e. inside a kernel call.
    try:
        import torch.fx.experimental._config as fx_config

        duck = fx_config.use_duck_shape
        fx_config.use_duck_shape = False
        undo.append(lambda: setattr(fx_config, "use_duck_shape", duck))
    except (ImportError, AttributeError):  # other torch versions: recompiles stay possible
        pass
    return undo


@contextlib.contextmanager
def compile_settings() -> Iterator[None]:
    """Within the block, the compiler settings the kernels need; the previous values after.

    torch's compiler settings are process-wide: they are set when the first thread enters and
    restored when the last one leaves, so code elsewhere in the process sees them only while
    some thread is running a compiled matching kernel.
    """
    global _scope_depth, _scope_saved
    with _scope_lock:
        if _scope_depth == 0:
            _scope_saved = _apply_compile_settings()
        _scope_depth += 1
    try:
        yield
    finally:
        with _scope_lock:
            _scope_depth -= 1
            if _scope_depth == 0:
                for step in reversed(_scope_saved):
                    step()
                _scope_saved = []


def _run_update(per_cup: bool, *args) -> str:
    """Call the update kernel; on a compile failure fall back to eager for the process."""
    global _compile_failed
    fn = _kernel(per_cup)
    if fn is _update_mean or fn is _update_min:
        fn(*args)
        return "eager"
    try:
        with compile_settings():
            fn(*args)
        return "compiled"
    except Exception as exc:  # no C++ compiler, inductor bug: the eager path is the same maths
        _compile_failed = True
        log.warning("torch.compile unavailable (%s): matching runs eagerly (slower)", exc)
        (_update_min if per_cup else _update_mean)(*args)
        return "eager"
