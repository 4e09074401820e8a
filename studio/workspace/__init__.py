"""Workspace stage: the support surface and the bin or region of interest of a scene.

``model`` holds the geometry (plane, box, workspace mask), ``io`` the ``workspace.json`` file,
``estimate`` the automatic estimate from the point cloud when no file exists, ``resolve``
which of them a scene gets.
"""

from .estimate import EstimateParams, estimate_workspace, fit_planes
from .io import (WORKSPACE_FILE, find_workspace_file, parse_workspace, read_workspace,
                 save_workspace, workspace_to_dict)
from .model import Box, Plane, Workspace, WorkspaceParams, support_height
from .resolve import WORKSPACE_MODES, resolve_workspace

__all__ = ["Box", "Plane", "Workspace", "WorkspaceParams", "EstimateParams", "estimate_workspace",
           "fit_planes", "WORKSPACE_FILE", "find_workspace_file", "parse_workspace",
           "read_workspace", "save_workspace", "workspace_to_dict", "support_height",
           "WORKSPACE_MODES", "resolve_workspace"]
