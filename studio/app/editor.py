"""The footprint editor ('Gripper' tab): cups, activation groups, symmetry, matching parameters.

Every control calls one app action (:class:`EditorPanelActions`); cup and group edits are the
pure functions of :mod:`studio.app.editing` (validated like a footprint file). The controls show
one cup at a time (chosen in 'Cup'), so their number is fixed whatever the gripper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

from ..footprints import Gripper, footprint_preview
from . import editing
from .host import PanelHost
from .state import MATCH_SCOPES

if TYPE_CHECKING:  # pragma: no cover
    import viser

__all__ = ["EditorPanelActions", "EditorPanel"]

PREVIEW_PX = 240


class EditorPanelActions(Protocol):
    """The app actions of the footprint editor (:class:`~studio.app.editor_actions.EditorActions`
    and the matching parameters)."""

    def choose_gripper(self, name: str) -> None:
        """Edit another library gripper."""
        ...

    def set_match_scope(self, scope: str) -> int:
        """Match the whole library or the edited gripper only."""
        ...

    def edit_gripper(self, edit: Callable[[Gripper], Gripper], gesture: object = None) -> int:
        """Apply a validated edit to the edited gripper and rematch."""
        ...

    def add_cup(self) -> int:
        """Add a cup and show it in the cup fields."""
        ...

    def show_cup(self) -> None:
        """Refresh the cup fields after another cup was chosen."""
        ...

    def show_preview(self) -> None:
        """Refresh the footprint preview after another group was chosen."""
        ...

    def set_params(self, **overrides: object) -> int:
        """Change detection parameters."""
        ...

    def save_gripper(self, name: str | None = None,
                     client: "viser.ClientHandle | None" = None) -> object:
        """Save the edited gripper to the footprint folder."""
        ...

    def gripper_yaml(self) -> tuple[str, bytes]:
        """(file name, bytes) of the edited gripper as YAML."""
        ...

    def duplicate_gripper(self) -> str:
        """Add a copy of the edited gripper to the library and edit it."""
        ...

    def revert_gripper(self) -> None:
        """Reload the edited gripper from its file."""
        ...


class EditorPanel:
    """Controls of the footprint editor and the matching parameters."""

    def __init__(self, host: PanelHost, actions: EditorPanelActions) -> None:
        self.actions = actions
        gui = host.server.gui
        st = host.state
        p = st.params
        cb = host.gui_callback
        g = st.edited
        self.gripper = gui.add_dropdown(
            "Gripper", options=st.gripper_names(), initial_value=g.name,
            hint="The gripper to edit (from the footprint folder).")
        self.scope = gui.add_dropdown(
            "Match", options=list(MATCH_SCOPES), initial_value=st.match_scope,
            hint="Match every library gripper (the edited one included) or the edited one only.")
        self.cup = gui.add_dropdown(
            "Cup", options=[c.id for c in g.cups], initial_value=g.cups[0].id,
            hint="The cup shown in the fields below.")
        self.shape = gui.add_dropdown("Cup shape", options=["circle", "rect"],
                                      initial_value="circle",
                                      hint="Round suction cup or rectangular foam pad.")
        self.x = gui.add_number("Cup x (mm)", initial_value=0.0, step=0.5,
                                hint="Cup centre along the gripper's x axis (tool frame, mm).")
        self.y = gui.add_number("Cup y (mm)", initial_value=0.0, step=0.5,
                                hint="Cup centre along the tool y axis (mm).")
        self.radius = gui.add_number("Cup radius (mm)", initial_value=10.0, min=0.5, max=500.0,
                                     step=0.5, hint="Radius of a round cup's contact area (mm).")
        self.width = gui.add_number("Pad width (mm)", initial_value=20.0, min=0.5, max=1000.0,
                                    step=0.5, hint="Rectangular pad side along tool x (mm).")
        self.height = gui.add_number("Pad height (mm)", initial_value=20.0, min=0.5, max=1000.0,
                                     step=0.5, hint="Rectangular pad side along tool y (mm).")
        self.add = gui.add_button("Add cup", hint="Add a round cup beside the outermost one.")
        self.remove = gui.add_button("Remove cup", hint="Remove the chosen cup (and from groups).")
        self.groups = gui.add_text(
            "Activation groups", initial_value=editing.groups_to_text(g), multiline=True,
            hint="One group per line, 'name: cup ids', e.g. 'all: a b c'. Each group is one "
                 "footprint of the matching.")
        self.symmetry = gui.add_number(
            "Symmetry (deg)", initial_value=float(g.symmetry_deg), min=1.0, max=360.0, step=1.0,
            hint="Yaws in [0, symmetry) are searched: 180 for a gripper symmetric under a "
                 "half turn, 360 for none.")
        self.preview_group = gui.add_dropdown(
            "Preview group", options=[n for n, _ in g.activation_groups],
            initial_value=g.activation_groups[0][0],
            hint="Activation group highlighted in the preview (white = active cup).")
        self.preview = gui.add_image(np.zeros((PREVIEW_PX, PREVIEW_PX, 3), np.uint8),
                                     label="Footprint preview", format="png")
        with gui.add_folder("Matching parameters"):
            self.step = gui.add_slider(
                "Rotation step (deg)", min=1.0, max=45.0, step=0.5,
                initial_value=p.rotation_step_deg, hint="Yaw resolution of the footprint search.")
            self.auto_scale = gui.add_checkbox(
                "Automatic scale", initial_value=p.px_per_mm is None,
                hint="px/mm = f / median depth of the graspable pixels; untick to "
                     "set it by hand.")
            self.scale = gui.add_number(
                "Scale (px/mm)", initial_value=1.0, min=0.01, max=100.0, step=0.01,
                disabled=p.px_per_mm is None,
                hint="Footprint scale at the captured resolution (shows the automatic value "
                     "while 'Automatic scale' is ticked).")
            self.sigma = gui.add_slider(
                "Edge-wrapping sigma (F_Std)", min=0.0, max=0.5, step=0.01,
                initial_value=p.edge_sigma,
                hint="F_Std at which the edge-wrapping penalty halves a score; 0 turns it off.")
            self.preference = gui.add_slider(
                "Footprint preference", min=0.0, max=1.0, step=0.01,
                initial_value=p.footprint_preference,
                hint="Exponent of (area / largest area): larger footprints win where they fit.")
            self.per_cup = gui.add_checkbox(
                "Per-cup mode", initial_value=p.per_cup,
                hint="Score by the worst cup (every cup must seal) instead of the mean.")
        with gui.add_folder("Save"):
            self.name = gui.add_text(
                "Save as name", initial_value=g.name,
                hint="File name in the footprint folder ([a-z0-9-], sanitised on save).")
            self.save = gui.add_button("Save to library", hint="Validate and write "
                                       "<name>.yaml atomically; the previous file is kept as .bak.")
            self.download = gui.add_button("Download YAML", hint="The edited gripper as a file.")
            self.duplicate = gui.add_button("Duplicate gripper",
                                            hint="Add a copy to the library to edit.")
            self.revert = gui.add_button("Revert to file", hint="Discard edits: reload the file.")

        self.gripper.on_update(cb(lambda e: actions.choose_gripper(self.gripper.value)))
        self.scope.on_update(cb(lambda e: actions.set_match_scope(self.scope.value)))
        self.cup.on_update(cb(lambda e: actions.show_cup()))
        for h in (self.shape, self.x, self.y, self.radius, self.width, self.height):
            h.on_update(cb(lambda e: actions.edit_gripper(self._cup_edit)))
        self.add.on_click(cb(lambda e: actions.add_cup()))
        self.remove.on_click(cb(lambda e: actions.edit_gripper(
            lambda g: editing.remove_cup(g, self.cup.value))))
        self.groups.on_update(cb(lambda e: actions.edit_gripper(
            lambda g: editing.set_groups(g, self.groups.value))))
        self.symmetry.on_update(cb(lambda e: actions.edit_gripper(
            lambda g: editing.set_symmetry(g, self.symmetry.value))))
        self.preview_group.on_update(cb(lambda e: actions.show_preview()))
        self.step.on_update(cb(lambda e: actions.set_params(
            rotation_step_deg=float(self.step.value))))
        self.auto_scale.on_update(cb(lambda e: self._scale_changed()))
        self.scale.on_update(cb(lambda e: self._scale_changed()))
        self.sigma.on_update(cb(lambda e: actions.set_params(edge_sigma=float(self.sigma.value))))
        self.preference.on_update(cb(lambda e: actions.set_params(
            footprint_preference=float(self.preference.value))))
        self.per_cup.on_update(cb(lambda e: actions.set_params(per_cup=bool(self.per_cup.value))))
        self.save.on_click(cb(lambda e: actions.save_gripper(self.name.value, e.client)))
        self.download.on_click(cb(lambda e: host.send_download(e.client, *actions.gripper_yaml())))
        self.duplicate.on_click(cb(lambda e: actions.duplicate_gripper()))
        self.revert.on_click(cb(lambda e: actions.revert_gripper()))

    # -- edits ------------------------------------------------------------------------------

    def _cup_edit(self, g: Gripper) -> Gripper:
        """The gripper with the chosen cup set from the cup fields."""
        return editing.set_cup(g, self.cup.value, x_mm=self.x.value, y_mm=self.y.value,
                               radius_mm=self.radius.value, width_mm=self.width.value,
                               height_mm=self.height.value, shape=self.shape.value)

    def _scale_changed(self) -> None:
        """Automatic scale on/off or a hand-set value."""
        auto = bool(self.auto_scale.value)
        self.scale.disabled = auto
        self.actions.set_params(px_per_mm=None if auto else float(self.scale.value))

    # -- display (called under the app's sync guard) ----------------------------------------

    def sync(self, g: Gripper, names: list[str], scope: str) -> None:
        """Show gripper ``g`` in every editor control."""
        self.gripper.options = names
        self.gripper.value = g.name
        self.scope.value = scope
        ids = [c.id for c in g.cups]
        keep = self.cup.value if self.cup.value in ids else ids[0]
        self.cup.options = ids
        self.cup.value = keep
        editable = editing.editable_cups(g)
        for h in (self.cup, self.shape, self.x, self.y, self.radius, self.width, self.height,
                  self.add, self.remove):
            h.disabled = not editable
        self.groups.value = editing.groups_to_text(g)
        self.symmetry.value = float(g.symmetry_deg)
        self.name.value = g.name
        self.show_cup(g)

    def show_cup(self, g: Gripper) -> None:
        """Fill the cup fields from the chosen cup."""
        cup = next((c for c in g.cups if c.id == self.cup.value), g.cups[0])
        rect = cup.shape == "rect"
        self.shape.value = "rect" if rect else "circle"
        self.x.value = round(cup.x_mm, 3)
        self.y.value = round(cup.y_mm, 3)
        if cup.shape == "circle":
            self.radius.value = round(cup.radius_mm, 3)
        if rect:
            self.width.value = round(cup.width_mm, 3)
            self.height.value = round(cup.height_mm, 3)
        self.radius.visible = not rect
        self.width.visible = rect
        self.height.visible = rect
        self.show_preview(g)

    def show_preview(self, g: Gripper) -> None:
        """Render the chosen activation group of ``g`` in the preview image."""
        groups = [n for n, _ in g.activation_groups]
        if tuple(self.preview_group.options) != tuple(groups):
            self.preview_group.options = groups
        fp = next((f for f in g.footprints() if f.group == self.preview_group.value),
                  g.footprints()[0])
        self.preview.image = footprint_preview(fp, 0.0, size_px=PREVIEW_PX)

    def show_auto_scale(self, px_per_mm_captured: float, auto: bool) -> None:
        """Show the automatic scale (captured resolution) while 'Automatic scale' is ticked."""
        self.scale.hint = (f"Footprint scale at the captured resolution; automatic value "
                           f"{px_per_mm_captured:.3f} px/mm (f / median depth of the graspable "
                           "pixels).")
        if auto:
            self.scale.value = round(px_per_mm_captured, 3)
