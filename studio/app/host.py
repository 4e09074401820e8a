"""What the dashboard lends its panels: :class:`PanelHost`, built by the server.

A panel gets the viser server (its GUI and scene), the shared state and four services of the
app: ``gui_callback`` (lock, echo guard, errors to a notification), ``syncing`` (the app's own
GUI writes do not re-enter it), ``send_download`` and ``request_recompute``. A panel that
triggers app actions declares those it calls as a Protocol in its own module, and gets the
other panels or views it follows as plain arguments. No panel imports the server
(:class:`~studio.app.server.StudioApp` composes them), so each can be read and tested alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, ContextManager, Protocol

if TYPE_CHECKING:  # pragma: no cover
    import viser

    from .state import AppState

__all__ = ["GuiCallback", "PanelHost"]


class GuiCallback(Protocol):
    """Wraps a GUI callback: skip the app's own echoes, hold the lock, report errors."""

    def __call__(self, fn: Callable[[Any], Any], *,
                 locked: bool = True) -> Callable[[Any], None]:
        """The wrapped callback."""
        ...


@dataclass(frozen=True)
class PanelHost:
    """The viser server, the shared state and the app services every panel may use."""

    server: "viser.ViserServer"
    state: "AppState"
    gui_callback: GuiCallback
    syncing: Callable[[], ContextManager[None]]
    """While active (this thread), GUI writes by the app do not re-enter the app."""
    send_download: Callable[["viser.ClientHandle | None", str, bytes], None]
    """Send a file to the browser that asked (every client if None)."""
    request_recompute: Callable[[], int]
    """Snapshot the state for the worker; returns the request's generation."""
