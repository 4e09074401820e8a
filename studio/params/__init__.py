"""Parameter dataclasses, each field declared once (default, type, range, choices, help).

:mod:`.spec` holds the declaration and its checks (:class:`Params.validate`), :mod:`.stages`
the parameters of each detection stage, :mod:`.detect` :class:`DetectParams` (all of them, as
:func:`studio.detect` takes them), :mod:`.labels` those of the training labels. The CLI
derives its flags from these declarations. Pure Python: nothing heavy is imported.
"""

from __future__ import annotations

from .detect import (MAX_SIDE_PX, MIN_SIDE_PX, QUALITY_SOURCES, VIEW_MAX_POINTS, WORKING_SIDE_PX,
                     WORKSPACE_MODES, DetectParams)
from .spec import Params, Spec, check_field, find_field, leaf_fields, nested, param, spec_of
from .stages import (CUP_HEIGHT_MM, CollisionParams, GeometryParams, MatchParams, PoseParams,
                     PreprocessParams, WorkspaceParams)

__all__ = ["DetectParams", "QUALITY_SOURCES", "WORKSPACE_MODES", "WORKING_SIDE_PX", "MIN_SIDE_PX",
           "MAX_SIDE_PX", "VIEW_MAX_POINTS", "Params", "Spec", "param", "nested", "spec_of",
           "check_field", "find_field", "leaf_fields", "CUP_HEIGHT_MM", "PreprocessParams",
           "GeometryParams", "MatchParams", "PoseParams", "WorkspaceParams", "CollisionParams"]
