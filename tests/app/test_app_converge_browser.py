"""Two clients editing one field within moments of each other end with the server's value.

viser forwards a client's edit to the *other* clients only. When two edits of one field cross
(each tab sends before it hears of the other's), each tab then receives the other's value and
keeps it, while the server keeps whichever arrived last, so the tabs disagree for good (seen
in the four-client load test). After edits of one input by two clients within
``CONFLICT_WINDOW_S`` the dashboard sends the server's value to every client.

The crossing itself depends on network timing, so here the server's value is moved without a
broadcast (where the crossing leaves it), and the real GUI callback then sees edit events
from two clients, or from one: a real Chromium tab shows what reaches it.
"""

from __future__ import annotations

import time

import pytest
from viser import GuiEvent

from studio.app.server import CONFLICT_WINDOW_S
from tests.app.browser_app import app_on_bin, tab_on

pytestmark = [pytest.mark.browser, pytest.mark.slow]

FIELD = "Cup radius (mm)"


def _shown_after(page, expected: str, timeout_s: float = 60.0) -> str:
    """The field's value in the tab, once it shows ``expected`` or ``timeout_s`` passed (a
    liveness bound: 5 s was once too short in the full suite on 2 cores, 20 s on a slow CI)."""
    t_end = time.monotonic() + timeout_s
    while True:
        value = page.get_by_label(FIELD).input_value()
        if value == expected or time.monotonic() > t_end:
            return value
        time.sleep(0.1)


def _edits(app, handle, client_ids: list[int]) -> None:
    """The dashboard's GUI callback, as viser calls it, for an edit of ``handle`` by each
    client in turn (the edits themselves already applied)."""
    callback = app.gui_callback(lambda event: None)
    for cid in client_ids:
        callback(GuiEvent(client=None, client_id=cid, target=handle))


def test_crossing_edits_by_two_clients_resend_the_server_value(tmp_path) -> None:
    with app_on_bin(tmp_path) as app, tab_on(app) as page:
        page.get_by_role("tab", name="Gripper").click(force=True)
        handle = app.editor.radius

        handle._impl.value = 31.0  # the server's value, which this tab never heard of
        _edits(app, handle, [101, 102])  # two clients within the window: a conflict
        assert _shown_after(page, "31") == "31"

        handle._impl.value = 33.0
        _edits(app, handle, [102])  # the same client again (typing on): nothing is re-sent
        assert _shown_after(page, "33", timeout_s=1.5) == "31"

        handle._impl.value = 35.0
        time.sleep(CONFLICT_WINDOW_S + 0.2)  # edits further apart are no conflict
        _edits(app, handle, [101])
        assert _shown_after(page, "35", timeout_s=1.5) == "31"
