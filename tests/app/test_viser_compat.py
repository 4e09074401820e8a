"""The viser adapter of the upload size guard: installed on the tested viser, a clear fallback
(uploads size-checked on arrival) where the version or the internals differ."""

from __future__ import annotations

import asyncio
import logging

import pytest
import viser

from studio.app import viser_compat
from studio.app.viser_compat import TESTED_VISER, install_upload_guard, viser_version


@pytest.fixture
def server():
    """A real viser server on a free port, with one upload button."""
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s.upload = s.gui.add_upload_button("Upload")
    yield s
    s.stop()


def _start_upload(server, transfer: str, size: int) -> None:
    """What viser receives when a browser starts uploading ``size`` bytes."""
    from viser import _messages

    msg = _messages.FileTransferStartUpload(server.upload._impl.uuid, transfer, "scene.zip",
                                            "application/zip", 2, size)
    asyncio.run(server._websock_server._handle_incoming_message(0, msg))


def test_installed_viser_is_a_tested_version() -> None:
    assert viser_version() in TESTED_VISER, \
        f"viser {viser.__version__}: check studio/app/viser_compat.py against it, then add it"
    assert viser_version("1.1.1") == (1, 1) and viser_version("2") is None
    assert viser_version("dev") is None


def test_guard_drops_an_oversized_upload_as_it_starts(server) -> None:
    refused = []
    guard = install_upload_guard(server, 1000, lambda c, name, size: refused.append((name, size)))
    assert guard.installed and guard.reason == ""
    states = server.gui._current_file_upload_states
    _start_upload(server, "small", 900)
    assert "small" in states and refused == []
    _start_upload(server, "big", 10**9)
    assert "big" not in states and refused == [("scene.zip", 10**9)]


def test_untested_viser_version_falls_back_with_a_warning(server, monkeypatch, caplog) -> None:
    monkeypatch.setattr(viser, "__version__", "9.0.0")
    with caplog.at_level(logging.WARNING, logger=viser_compat.__name__):
        guard = install_upload_guard(server, 1000, lambda *a: pytest.fail("guard installed"))
    assert not guard.installed and "viser 9.0.0 is not one of the tested versions" in guard.reason
    assert "size-checked only once they have arrived" in caplog.text
    _start_upload(server, "big", 10**9)
    assert "big" in server.gui._current_file_upload_states  # viser's own behaviour, untouched


def test_changed_internals_fall_back_without_raising(server, monkeypatch) -> None:
    monkeypatch.delattr(server.gui, "_current_file_upload_states")
    guard = install_upload_guard(server, 1000, lambda *a: None)
    assert not guard.installed and "_current_file_upload_states" in guard.reason
    monkeypatch.undo()
    monkeypatch.setattr(server.gui, "_current_file_upload_states", [])
    guard = install_upload_guard(server, 1000, lambda *a: None)
    assert not guard.installed and "not a dict" in guard.reason


def test_app_reports_whether_its_guard_is_installed(make_app) -> None:
    app = make_app(wait=False)
    assert app.upload_guard.installed


def test_resend_value_needs_a_viser_input(server) -> None:
    """Only inputs are re-sent; a button, or an object without viser's internals, is not."""
    from studio.app.viser_compat import resend_value

    number = server.gui.add_number("Radius", initial_value=3.0)
    assert resend_value(number)
    assert not resend_value(server.gui.add_button("Go"))
    assert not resend_value(object())
