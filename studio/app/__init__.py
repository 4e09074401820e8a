"""The dashboard (``studio serve``): a viser app on top of the core pipeline.

Modules: :mod:`.state` (shared state + lock), :mod:`.recompute` (what the worker runs),
:mod:`.incremental` (re-match only edited grippers), :mod:`.worker` (latest-wins thread),
:mod:`.editing` (footprint edits), :mod:`.scene_view` (3D nodes), :mod:`.panels` /
:mod:`.editor` / :mod:`.inspector` (GUI), :mod:`.host` (what the server lends every panel),
:mod:`.editor_actions` and :mod:`.server` (wiring), :mod:`.uploads` (safe zip extraction),
:mod:`.launch` (CLI start-up), :mod:`.bench` (edit-to-update benchmark), :mod:`.demo_scene`
(fallback scene); the design loop:
:mod:`.design_view` / :mod:`.design_panel` (cups as handles in 3D), :mod:`.history` (undo),
:mod:`.probe_panel` (click-to-probe, :mod:`studio.probe`), :mod:`.coverage_panel` (coverage over
the scenes, :mod:`studio.coverage`), :mod:`.compare_panel` (A / B, presentation). The core
stages never import viser; only this package does.
"""

from __future__ import annotations

__all__ = ["StudioApp", "start_dashboard"]


def __getattr__(name: str):
    """Import the viser-dependent entry points on first use."""
    if name == "StudioApp":
        from .server import StudioApp

        return StudioApp
    if name == "start_dashboard":
        from .launch import start_dashboard

        return start_dashboard
    raise AttributeError(f"module 'studio.app' has no attribute {name!r}")
