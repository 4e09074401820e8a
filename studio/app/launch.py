"""Start the dashboard: resolve scenes and folders, bind the server, print the URL."""

from __future__ import annotations

import ipaddress
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence, TextIO

from ..errors import StudioError
from ..footprints import default_library_dir
from ..params import VIEW_MAX_POINTS, WORKING_SIDE_PX
from ..scene_io import find_scenes
from .state import AppConfig

__all__ = ["sample_scenes_dir", "resolve_scenes", "is_loopback", "check_bindable",
           "matching_threads",
           "start_dashboard", "serve"]

LOOPBACK_NAMES = {"localhost", "localhost.localdomain", "ip6-localhost"}
#: Fewest points ``--max-points`` accepts (a 100x100 view of the scene).
MIN_POINTS = 10_000


def sample_scenes_dir() -> Path:
    """The bundled sample scenes: the wheel's package data, or ``sample_scenes/`` of a checkout."""
    from ..resources import sample_scenes_dir as shipped

    return shipped()


def resolve_scenes(paths: Sequence[str | Path], fallback_dir: Path,
                   out: TextIO = sys.stderr) -> list[Path]:
    """Scene folders to show: the given ones, else sample_scenes/, else a generated demo bin."""
    if paths:
        found = find_scenes(list(paths))
        if not found:
            raise StudioError("no scene folders found (a scene folder holds scene.json)",
                              file=", ".join(map(str, paths)))
        return found
    sample = sample_scenes_dir()
    found = find_scenes([sample]) if sample.is_dir() else []
    if found:
        return found
    from .demo_scene import write_demo_scene

    why = "is empty" if sample.is_dir() else "is missing"
    demo = write_demo_scene(fallback_dir / "demo-bin")
    print(f"studio serve: {sample} {why}; showing a generated demo bin instead "
          "(pass scene folders: studio serve PATH ...)", file=out)
    return [demo]


def is_loopback(host: str) -> bool:
    """True if ``host`` only accepts connections from this machine."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bindable(host: str) -> None:
    """Refuse a host this machine cannot listen on (viser would retry 1000 ports, then hang)."""
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
        family, kind, proto, _, addr = infos[0]
        with socket.socket(family, kind, proto) as s:
            s.bind(addr)
    except (OSError, UnicodeError) as exc:
        raise StudioError(f"cannot listen on this address: {getattr(exc, 'strerror', None) or exc}",
                          field="--host", actual=host) from exc


def matching_threads(threads: int | None = None) -> int:
    """Set torch's intra-op threads for the dashboard process (default: half the cores).

    The matching runs hundreds of small fused kernels per edit; each is a parallel region whose
    threads meet at a barrier, and when a core is busy (the viser server, the browser, other
    work) that barrier waits for the descheduled thread. On 2 cores under load one thread was
    5x faster than two (see the report in README). Leaving half the cores to the server and
    the browser keeps edits fast. Set before the first (compiled) matching: the compiled
    kernels depend on the thread count.
    """
    import os

    import torch

    n = threads if threads is not None else max(1, min(4, (os.cpu_count() or 2) // 2))
    if n < 1:
        raise StudioError("must be at least 1", field="--threads", actual=n)
    torch.set_num_threads(int(n))
    return int(n)


def start_dashboard(scenes: Sequence[str | Path] = (), *, footprints: str | Path | None = None,
                    host: str = "127.0.0.1", port: int = 8080, max_side_px: int = WORKING_SIDE_PX,
                    quality: str = "auto", adapt_norm: bool = False,
                    upload_dir: str | Path | None = None,
                    threads: int | None = None, max_points: int = VIEW_MAX_POINTS,
                    out: TextIO = sys.stdout):
    """Create the viser server and the app, start the worker; returns (server, app, url)."""
    import viser

    from .server import StudioApp

    uploads = Path(upload_dir) if upload_dir else Path(tempfile.mkdtemp(prefix="studio-uploads-"))
    uploads.mkdir(parents=True, exist_ok=True)
    scene_paths = resolve_scenes(scenes, uploads)
    fp_dir = Path(footprints) if footprints else default_library_dir()
    if not fp_dir.is_dir():
        raise StudioError("footprint folder not found", file=fp_dir)
    if max_side_px < 32:
        raise StudioError("working resolution too small", field="--max-side", expected=">= 32",
                          actual=max_side_px)
    if max_points < MIN_POINTS:
        raise StudioError("too few points to show a scene", field="--max-points",
                          expected=f">= {MIN_POINTS}", actual=max_points)
    config = AppConfig(tuple(scene_paths), fp_dir, uploads, max_side_px=max_side_px,
                       quality=quality, adapt_norm=adapt_norm, max_points=max_points)
    if not 0 <= port <= 65535:
        raise StudioError("port out of range", field="--port", expected="0..65535 (0 = any free)",
                          actual=port)
    check_bindable(host)
    if not is_loopback(host):
        print(f"studio serve: warning: listening on {host}: every machine that can reach this "
              "one can view the dashboard, upload files and overwrite footprint files",
              file=sys.stderr)
    matching_threads(threads)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        app = StudioApp(server, config).start()
    except BaseException:
        server.stop()
        raise
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    shown = f"[{shown}]" if ":" in shown else shown  # IPv6 literal in a URL
    url = f"http://{shown}:{server.get_port()}/"
    print(f"Suction Studio dashboard: {url}  ({len(scene_paths)} scene(s), footprints from "
          f"{fp_dir})", file=out, flush=True)
    return server, app, url


def serve(scenes: Sequence[str | Path] = (), **kwargs) -> int:
    """Run the dashboard until Ctrl-C."""
    server, app, _ = start_dashboard(scenes, **kwargs)
    try:
        while True:
            time.sleep(1.0)
    finally:
        app.stop()
        server.stop()
