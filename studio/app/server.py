"""The dashboard application: wires state, worker, 3D view and panels on a viser server.

Every GUI control calls one :class:`StudioApp` method through :meth:`StudioApp.gui_callback`,
which takes the state lock (two browser tabs share ``server.gui``), ignores the echoes of the
app's own writes to GUI handles, and turns errors into a notification: ``str(StudioError)``
for user errors, a generic line for internal ones (the traceback goes to the server log only).
A change updates the state and submits a request to the latest-wins worker; the worker matches
and then publishes the result inside ``server.atomic()``. A failed edit or recompute leaves the
last good result on screen. The panels get a :class:`~studio.app.host.PanelHost` (the server,
the state and those services) and the app actions each declares; none imports this module.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable, Iterator

import viser

from ..errors import StudioError
from ..footprints import scan_library
from ..matching import backend_override, quick_backend
from ..pipeline import DetectParams, Prepared
from ..quality import available_sources
from .editor import EditorPanel
from .editor_actions import EditorActions
from .inspector import InspectorPanel
from .compare_panel import ComparePanel
from .coverage_panel import CoveragePanel
from .design_panel import DesignPanel
from .history import EditHistory
from .host import PanelHost
from .probe_panel import ProbePanel
from .panels import ScenePanel, StatusPanel, ViewsPanel, status_markdown
from .recompute import Outcome, Recomputer, Request, edge_wrap_changes, warm_up_steps
from .scene_view import SceneView
from .state import COLOR_MODES, AppConfig, AppState, SceneEntry, scene_labels
from .uploads import UploadLimits, extract_scene_zip
from .viser_compat import UploadGuard, install_upload_guard, resend_value
from .workspace_actions import WorkspaceActions, workspace_hint
from .workspace_panel import WorkspacePanel, WorkspaceView

__all__ = ["StudioApp"]

log = logging.getLogger(__name__)
#: Point colourings that change with every matching (the others only with the scene or Q).
MATCH_COLOR_MODES = ("O_Q", "best gripper")
#: Two clients editing one input within this many seconds are a conflict: every client is
#: sent the server's value afterwards.
CONFLICT_WINDOW_S = 2.0


class StudioApp(EditorActions, WorkspaceActions):
    """The Suction Studio dashboard on one viser server (see the module docstring)."""

    def __init__(self, server: viser.ViserServer, config: AppConfig, *,
                 limits: UploadLimits = UploadLimits()) -> None:
        self.server = server
        self.config = config
        self.limits = limits
        grippers, errors = scan_library(config.footprints_dir)
        self.library_errors = [str(e) for e in errors]
        if not grippers:
            detail = f": {self.library_errors[0]}" if self.library_errors else ""
            raise StudioError(f"no usable footprint files{detail}", file=config.footprints_dir)
        paths = list(config.scene_paths)
        scenes = [SceneEntry(lab, p) for lab, p in zip(scene_labels(paths), paths)]
        params = DetectParams(quality=config.quality, max_side_px=config.max_side_px,
                              adapt_norm=config.adapt_norm)
        self.state = AppState(scenes=scenes, library=list(grippers), params=params)
        self.notices: deque[tuple[str, str]] = deque(maxlen=100)
        """(title, body) of every notification sent, newest last (for tests and logs)."""
        self.notice_listeners: list[Callable[[str, str, bool], None]] = []
        """Called as ``listener(title, body, error)`` for every notification (benchmarks)."""
        self.updates = 0
        self.last_update_ms: float | None = None
        self._tls = threading.local()
        self._edit_lock = threading.Lock()
        self._last_editor: dict[int, tuple[Any, float]] = {}  # id(input) -> (client, time)
        self._shown_prepared: Prepared | None = None
        self._changes: list | None = None
        self.recomputer = Recomputer()
        self._warm_steps = warm_up_steps(grippers)
        self.worker: Any = None

        server.gui.configure_theme(control_width="large", show_logo=False,
                                   show_share_button=False, dark_mode=False)
        server.gui.main_panel.dock_right()
        server.gui.set_panel_label("Suction Studio")
        self.view = SceneView(server, max_points=config.max_points,
                              on_pick=lambda rank: self._picked(rank))
        self.ws_view = WorkspaceView(server)
        self.host = PanelHost(server, self.state, self.gui_callback, self.syncing,
                              self.send_download, self.request_recompute)
        """What the panels get of the app (each also gets the actions it declares)."""
        host = self.host
        self.status = StatusPanel(host)
        tabs = server.gui.add_tab_group()
        with tabs.add_tab("Scene"):
            self.scene_panel = ScenePanel(host, self, limits.max_upload_bytes)
            with server.gui.add_folder("2D views"):
                self.views = ViewsPanel(host)
        self.history = EditHistory()
        with tabs.add_tab("Gripper"):
            self.editor = EditorPanel(host, self)
            with server.gui.add_folder("Design in 3D"):
                self.design = DesignPanel(host, self, self.editor, self.history)
        with tabs.add_tab("Grasps"):
            self.inspector = InspectorPanel(host, self)
        with tabs.add_tab("Workspace"):
            self.ws_panel = WorkspacePanel(host, self)
        with tabs.add_tab("Probe"):
            self.probe_panel = ProbePanel(host, self.view)
        with tabs.add_tab("Coverage"):
            self.coverage = CoveragePanel(host)
        with tabs.add_tab("Compare"):
            self.compare = ComparePanel(host, self.coverage, self.design)
        self.result_hooks: list[Callable[[Outcome], None]] = [
            self.probe_panel.refresh, self.coverage.after_result, self.design.after_result,
            lambda out: self.compare.refresh()]
        """Called (state lock held) after each published result: panels that follow it."""
        with self.syncing():
            self.editor.sync(self.state.edited, self.state.gripper_names(), self.state.match_scope)
            self.design.sync()
        server.on_client_connect(self._client_connected)
        self.upload_guard = self._guard_upload_size()

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> "StudioApp":
        """Start the worker (it compiles the matching kernels when idle) and the first match."""
        from .worker import LatestWorker

        self.worker = LatestWorker(self._run, idle=self._warm_step).start()
        with self.state.lock:
            self._refresh_status()
            self.request_recompute()
        return self

    def stop(self) -> None:
        """Stop the worker threads."""
        self.coverage.stop()
        if self.worker is not None:
            self.worker.stop()

    def wait_ready(self, timeout_s: float = 120.0, *, warm: bool = True) -> bool:
        """Block until the latest request is published (and warm-up is done if ``warm``)."""
        t_end = time.monotonic() + timeout_s
        ok = self.state.wait_generation(self.state.generation, timeout_s)
        while warm and ok and not self.state.warm and time.monotonic() < t_end:
            time.sleep(0.05)
        return ok and (self.state.warm or not warm)

    # -- callbacks and sync guard -----------------------------------------------------------

    @contextlib.contextmanager
    def syncing(self) -> Iterator[None]:
        """While active (this thread), GUI writes by the app do not re-enter the app."""
        depth = getattr(self._tls, "depth", 0)
        self._tls.depth = depth + 1
        try:
            yield
        finally:
            self._tls.depth = depth

    def gui_callback(self, fn: Callable[[Any], Any], *,
                     locked: bool = True) -> Callable[[Any], None]:
        """Wrap a GUI callback: skip the app's own echoes, hold the lock, report errors."""

        def callback(event: Any) -> None:
            if getattr(self._tls, "depth", 0):
                return
            client = getattr(event, "client", None)
            try:
                if locked:
                    with self.state.lock:
                        fn(event)
                else:
                    fn(event)
            except StudioError as exc:
                self.report_error(str(exc), client)
            except Exception as exc:  # never a traceback in the browser
                log.exception("GUI callback failed")
                self.report_error(f"internal error ({type(exc).__name__}); the server log has "
                                  "the details", client)
            self._converge(event)

        return callback

    def _converge(self, event: Any) -> None:
        """After an edit of a shared input by one client within :data:`CONFLICT_WINDOW_S` of an
        edit of the same input by another, send the server's value to every client (viser
        forwards an edit to the *other* clients only, so the two editors can keep each other's
        value)."""
        target, client_id = getattr(event, "target", None), getattr(event, "client_id", None)
        if client_id is None or target is None:
            return
        key, now = id(target), time.monotonic()
        with self._edit_lock:
            last = self._last_editor.get(key)
            self._last_editor[key] = (client_id, now)
        if last is not None and last[0] != client_id and now - last[1] < CONFLICT_WINDOW_S:
            resend_value(target)

    def notify(self, title: str, body: str, client: viser.ClientHandle | None = None, *,
               error: bool = False) -> None:
        """Show a notification to one client, or to every client when ``client`` is None."""
        self.notices.append((title, body))
        for listener in list(self.notice_listeners):
            try:
                listener(title, body, error)
            except Exception:  # a listener's bug must not cost the user the notification
                log.exception("notification listener failed")
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets:
            try:
                c.add_notification(title, body, auto_close_seconds=10.0 if error else 4.0,
                                   color="red" if error else "green")
            except Exception:  # a client that just disconnected
                log.debug("notification to a gone client dropped", exc_info=True)

    def report_error(self, message: str, client: viser.ClientHandle | None = None) -> None:
        """Record an error (the state is left as it was) and notify."""
        with self.state.lock:
            self.state.error = message
            self._refresh_status()
        self.notify("Not applied", message, client, error=True)

    def _client_connected(self, client: viser.ClientHandle) -> None:
        """New tab: point its camera at the scene and show footprint-library problems."""
        with self.state.lock:
            good = self.state.good
        if good is not None:
            pos, look = self.view.camera_pose(good.prepared)
            client.camera.position, client.camera.look_at = tuple(pos), tuple(look)
            client.camera.up_direction = (0.0, -1.0, 0.0)
        for msg in self.library_errors:
            client.add_notification("Footprint file skipped", msg, color="yellow",
                                    auto_close_seconds=15.0)

    # -- requests ---------------------------------------------------------------------------

    def request_recompute(self) -> int:
        """Snapshot the state and hand it to the worker; returns the request's generation."""
        with self.state.lock:
            req = self.state.next_request()
        if self.worker is not None:
            self.worker.submit(req)
        return req.generation

    def _warm_step(self) -> bool:
        """One background compile step; False (and state.warm) when there are none left."""
        step = next(self._warm_steps, None)
        if step is None:
            with self.state.lock:
                self.state.warm = True
                self._refresh_status()
            return False
        step()
        return True

    def _run(self, req: Request) -> None:
        """Worker body: prepare (new scene: show it first), match, publish; errors keep state."""
        try:
            prepared = self.recomputer.prepared(req.scene_path, req.params, req.workspace)
            if prepared is not self._shown_prepared:
                self._publish_scene(prepared)
            # until the background warm-up has compiled the kernels, match with a backend that
            # needs no compiling (the native C kernel, else eager torch: the same maths)
            quick = backend_override(quick_backend()) if not self.state.warm else None
            with quick or contextlib.nullcontext():
                out = self.recomputer.run(req)
            changes = edge_wrap_changes(out.detection, out.no_penalty) \
                if out.no_penalty is not None else None
            self._publish(out, changes)
            self._run_hooks(out)
        except StudioError as exc:
            self._failed(req, workspace_hint(exc))
        except Exception as exc:
            log.exception("recompute failed")
            self._failed(req, f"internal error while matching ({type(exc).__name__}); the "
                              "server log has the details")

    def _run_hooks(self, out: Outcome) -> None:
        """Let the panels that follow the result update; their errors are only logged."""
        with self.state.lock, self.syncing():
            for hook in self.result_hooks:
                try:
                    hook(out)
                except Exception:
                    log.exception("panel update after a result failed")

    def _failed(self, req: Request, message: str) -> None:
        """A recompute failed: keep the last good result, say why."""
        with self.state.changed:
            self.state.failed_generation = max(self.state.failed_generation, req.generation)
            self.state.changed.notify_all()
        self.report_error(message)

    def _publish_scene(self, prepared: Prepared) -> None:
        """Show a newly prepared scene (cloud, normals, colour and Q views) before matching."""
        with self.state.lock, self.syncing(), self.server.atomic():
            key = (str(prepared.scene.path), prepared.scene.shape)
            self.view.set_scene(prepared, key)
            self.view.set_colors(self.state.color_mode, prepared, None)
            self.views.show_scene(prepared)
            self._shown_prepared = prepared
            self._sync_workspace()

    def _publish(self, out: Outcome, changes: list | None) -> None:
        """Send a finished result to the browser in one atomic update."""
        st = self.state
        alts = [a for a, _ in changes] if changes else []
        with st.changed, self.syncing(), self.server.atomic():
            n = len(out.grasps)
            st.selected = min(st.selected, max(n - 1, 0))
            if st.color_mode in MATCH_COLOR_MODES:  # RGB and Q were sent with the scene
                self.view.set_colors(st.color_mode, out.prepared, out)
            self.view.set_grasps(out, alts)
            self.view.set_ghosts(out if st.show_ghosts else None)
            self.ws_panel.show_ghost_count(len(out.detection.rejected), st.show_ghosts)
            self.view.set_selected(out.grasps[st.selected] if n else None)
            self.views.show_result(out, alts if st.debug_edge else None)
            self._changes = changes
            self.inspector.show(out, st.selected, changes if st.debug_edge else None,
                                st.debug_edge)
            self.editor.show_auto_scale(out.detection.match.params.px_per_mm
                                        / out.prepared.resize_factor, st.params.px_per_mm is None)
            st.good = out
            st.error = None
            self.updates += 1
            self.last_update_ms = (time.perf_counter() - out.request.submitted_s) * 1e3
            self._refresh_status()
            st.published_generation = max(st.published_generation, out.request.generation)
            st.changed.notify_all()

    def _refresh_status(self) -> None:
        """Rewrite the status line from the state."""
        st = self.state
        self.status.show(status_markdown(st.scene.label, st.good, self.last_update_ms, st.warm,
                                         st.error, self.updates))

    # -- scene actions ----------------------------------------------------------------------

    def select_scene(self, index: int) -> int:
        """Switch to scene ``index``."""
        with self.state.lock:
            if not 0 <= index < len(self.state.scenes):
                raise StudioError("no such scene", field="scene", actual=index)
            self.state.scene_index = index
            self.state.selected = 0
            return self.request_recompute()

    def set_params(self, **overrides: Any) -> int:
        """Change detection parameters (validated first); returns the request's generation."""
        with self.state.lock:
            new = self.state.params.replace(**overrides)
            _validate_params(new)
            self.state.params = new
            return self.request_recompute()

    def set_color_mode(self, mode: str) -> None:
        """Recolour the cloud (no recompute)."""
        if mode not in COLOR_MODES:
            raise StudioError("unknown colouring", field="colour by", expected=COLOR_MODES,
                              actual=mode)
        with self.state.lock, self.syncing():
            self.state.color_mode = mode
            shown = self._shown_prepared  # the cloud on screen: may be newer than state.good
            if shown is not None:
                good = self.state.good
                self.view.set_colors(mode, shown, good if good is not None
                                     and good.prepared is shown else None)

    def set_normals(self, visible: bool) -> None:
        """Show or hide the normals (no recompute)."""
        with self.state.lock:
            self.state.show_normals = bool(visible)
            self.view.set_normals_visible(bool(visible))

    def upload_zip(self, filename: str, content: bytes,
                   client: viser.ClientHandle | None = None) -> list[Path]:
        """Extract an uploaded scene zip (safely), add its scenes and show the first one."""
        if len(content) > self.limits.max_upload_bytes:
            raise StudioError("upload too large", file=filename,
                              expected=f"<= {self.limits.max_upload_bytes // (1024 * 1024)} MB",
                              actual=f"{len(content) / (1024 * 1024):.1f} MB")
        paths = extract_scene_zip(content, self.config.upload_dir, name=Path(filename).name,
                                  limits=self.limits)
        with self.state.lock:
            first = None
            for p in paths:
                i = self.state.add_scene(p, uploaded=True)
                first = i if first is None else first
            with self.syncing():
                self.state.scene_index = first
                self.scene_panel.sync()
            self.state.selected = 0
            self.request_recompute()
        self.notify("Scene uploaded", ", ".join(p.name for p in paths), client)
        return paths

    def grasp_json(self) -> tuple[str, bytes]:
        """(file name, bytes) of the current grasp list as JSON."""
        with self.state.lock:
            good = self.state.good
            if good is None:
                raise StudioError("no result yet: wait for the first matching")
            name = f"{good.prepared.scene.name}-grasps.json"
            return name, (json.dumps(good.detection.to_json(), indent=2) + "\n").encode()

    def send_download(self, client: viser.ClientHandle | None, filename: str, data: bytes) -> None:
        """Send a file to the browser that asked (every client if unknown)."""
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets:
            c.send_file_download(filename, data, save_immediately=True)

    # -- grasp inspection -------------------------------------------------------------------

    def select_grasp(self, rank: int) -> None:
        """Inspect grasp ``rank`` (0-based): inspector text and the tool frame in 3D."""
        with self.state.lock, self.syncing():
            good = self.state.good
            n = len(good.grasps) if good is not None else 0
            self.state.selected = max(0, min(int(rank), max(n - 1, 0)))
            if good is None:
                return
            self.inspector.show(good, self.state.selected,
                                self._changes if self.state.debug_edge else None,
                                self.state.debug_edge)
            self.view.set_selected(good.grasps[self.state.selected] if n else None)

    def _picked(self, rank: int) -> None:
        """A gripper was clicked in the 3D view."""
        self.gui_callback(lambda e: self.select_grasp(rank))(None)

    def set_debug(self, enabled: bool) -> int:
        """Edge-wrapping debug mode on/off (rematches, with and without the F_Std penalty)."""
        with self.state.lock:
            self.state.debug_edge = bool(enabled)
            return self.request_recompute()

    # -- upload guard -----------------------------------------------------------------------

    def _guard_upload_size(self) -> UploadGuard:
        """Drop oversized uploads as they start, before viser buffers their parts (see
        :mod:`studio.app.viser_compat`; without it :meth:`upload_zip` refuses them on arrival)."""
        limit = self.limits.max_upload_bytes

        def refuse(client_id: int, filename: str, size_bytes: int) -> None:
            self.notify("Upload refused", f"{filename}: upload too large (expected <= "
                        f"{limit // (1024 * 1024)} MB, got {size_bytes / 2**20:.1f} MB)",
                        self.server.get_clients().get(client_id), error=True)

        return install_upload_guard(self.server, limit, refuse)


def _validate_params(p: DetectParams) -> None:
    """Refuse out-of-range parameters before they reach the state."""
    if p.quality not in available_sources():
        raise StudioError("unknown quality source", field="Q source",
                          expected=available_sources(), actual=p.quality)
    p.validate()
