"""The one place the dashboard reaches into viser internals: dropping oversized uploads early,
and re-sending a shared input's value to every client.

viser buffers every part of an upload in memory before the upload button's callback sees the
file. To refuse a too-large scene .zip before that, :func:`install_upload_guard` registers a
handler for viser's upload-start message and removes the transfer from viser's in-flight table,
so its parts are ignored. These are private viser names, checked here against the viser versions
they were verified on and against their shape; where either differs the guard is not installed
(a logged warning says so), and the app still refuses the file once it has arrived
(:meth:`studio.app.server.StudioApp.upload_zip`).

viser forwards a client's edit of a shared input to every *other* client. When two clients edit
one input at nearly the same moment, each receives the other's value and the server keeps the
one that arrived last, so the two pages can disagree with the server for good.
:func:`resend_value` sends the server's value to every client (the message viser's own value
setter sends, which skips it when the value did not change).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any, Callable

import viser

__all__ = ["TESTED_VISER", "UploadGuard", "install_upload_guard", "resend_value",
           "viser_version"]

log = logging.getLogger(__name__)

#: (major, minor) versions of viser whose upload internals this module was verified against.
TESTED_VISER = ((1, 0), (1, 1))
#: Fields of viser's upload-start message the guard reads.
_START_FIELDS = {"transfer_uuid", "filename", "size_bytes"}

#: refuse(client_id, filename, size_bytes): tell the client its upload was dropped.
Refuse = Callable[[int, str, int], None]


@dataclasses.dataclass(frozen=True)
class UploadGuard:
    """Whether the early upload-size guard is installed, and if not, why."""

    installed: bool
    reason: str = ""


def viser_version(version: str | None = None) -> tuple[int, int] | None:
    """(major, minor) of ``version`` (default: the installed viser's); None if unparsable."""
    parts = (version if version is not None else getattr(viser, "__version__", "")).split(".")
    try:
        return int(parts[0]), int(parts[1])
    except (IndexError, ValueError):
        return None


def _internals(server: viser.ViserServer) -> tuple[dict, Any, type]:
    """viser's in-flight upload table, its websocket server and the upload-start message class.

    Raises LookupError naming what is missing or has another shape.
    """
    try:
        from viser import _messages

        start_cls = _messages.FileTransferStartUpload
        states = server.gui._current_file_upload_states  # noqa: SLF001 (viser internal)
        ws = server._websock_server  # noqa: SLF001
    except (ImportError, AttributeError) as exc:
        raise LookupError(f"viser internal missing ({exc})") from exc
    if not isinstance(states, dict):
        raise LookupError("viser's upload table is not a dict")
    if not callable(getattr(ws, "register_handler", None)):
        raise LookupError("viser's websocket server has no register_handler")
    fields = {f.name for f in dataclasses.fields(start_cls)} if \
        dataclasses.is_dataclass(start_cls) else set()
    if not _START_FIELDS <= fields:
        raise LookupError(f"viser's upload-start message lacks {sorted(_START_FIELDS - fields)}")
    return states, ws, start_cls


def install_upload_guard(server: viser.ViserServer, limit_bytes: int,
                         refuse: Refuse) -> UploadGuard:
    """Drop uploads declared larger than ``limit_bytes`` as they start; call ``refuse`` for each.

    Returns whether the guard is installed; where viser is of an untested version or its
    internals differ it is not, and uploads are size-checked only once they have arrived.
    """
    version = viser_version()
    if version not in TESTED_VISER:
        guard = UploadGuard(False, f"viser {getattr(viser, '__version__', '?')} is not one of "
                                   f"the tested versions {TESTED_VISER}")
    else:
        try:
            states, ws, start_cls = _internals(server)
        except LookupError as exc:
            guard = UploadGuard(False, str(exc))
        else:
            def on_start(client_id: int, message: Any) -> None:
                size = getattr(message, "size_bytes", 0)
                if size > limit_bytes:
                    states.pop(message.transfer_uuid, None)
                    refuse(client_id, message.filename, size)

            ws.register_handler(start_cls, on_start)
            return UploadGuard(True)
    log.warning("early upload size guard not installed (%s): uploads are size-checked only "
                "once they have arrived", guard.reason)
    return guard


def resend_value(handle: Any) -> bool:
    """Send a GUI input's current server-side value to every client; False (nothing sent) if
    ``handle`` is not a viser input or viser's internals differ from the tested ones."""
    impl = getattr(handle, "_impl", None)
    api = getattr(impl, "gui_api", None)
    interface = getattr(api, "_websock_interface", None)
    uuid = getattr(impl, "uuid", None)
    message_type = getattr(viser, "_messages", None)
    message_type = getattr(message_type, "GuiUpdateMessage", None)
    if interface is None or uuid is None or message_type is None or getattr(impl, "is_button",
                                                                             True):
        return False
    interface.queue_message(message_type(uuid, {"value": impl.value}))
    return True
