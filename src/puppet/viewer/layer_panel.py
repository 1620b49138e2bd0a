"""The layer list: select, add, rename, delete, solo, mute, source, mode, colour, mask editing.

Drawn by :class:`~puppet.viewer.gui.Panel` as a window of its own at the top right of
the 3D view ("Layers", folded to its title bar for a plain rig). Each row is a layer,
lowest first, with its colour, name, key count and mask size; the check boxes beside
it mute it (M) or hear it alone (S); Move up / Move down change its place (a layer
later in the list overrides the ones before it). Under the list, the selected layer's name, the
handle source that drives it live (:data:`puppet.layers.SOURCE_HELP`), its mode and
colour, and the mask-editing toggle. Every change goes through the editor's layer
commands (:class:`~puppet.viewer.layer_edit.LayerEditing`), so each is one undo step.
Item rectangles go to the panel's ``rects`` (``layer NAME``, ``mute NAME``, ``solo
NAME``, ``layer name``, ``source``, ``mode``, ``Rename``, ``Add layer``, ``Delete
layer``, ``Edit mask``, ``Move up``, ``Move down``, and ``Layers``: the whole window)
for tests that click them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..layers import MODES
from .layer_edit import source_label
from .passes import MAX_PREROLL

if TYPE_CHECKING:
    from .gui import Panel

DIM_COLOR = (0.7, 0.72, 0.76, 1.0)
#: The layer window's width (screen coordinates).
WIDTH = 270
#: The count-in's size (pixels) and colour over the 3D view.
COUNT_IN_SIZE = 120.0
COUNT_IN_COLOR = (0.95, 0.2, 0.3, 0.9)


def _window_rect(imgui) -> tuple[float, float, float, float]:
    pos, size = imgui.get_window_pos(), imgui.get_window_size()
    return (pos.x, pos.y, pos.x + size.x, pos.y + size.y)


class LayerList:
    """The layer section of one panel (keeps the name being typed)."""

    def __init__(self, panel: Panel):
        self.panel = panel
        self.name_text = ""
        self._named: object = None  # the layer whose name is in the field
        self._unfolded_for: bool | None = None  # whether the section was last unfolded for a layered rig

    def draw(self) -> None:
        panel = self.panel
        imgui = panel.imgui
        win = panel.window
        ed = win.editor
        lr = ed.layered
        # A window of its own at the right of the 3D view (the panel keeps its height):
        # folded to its title bar for a plain rig, unfolded when the rig has layers.
        layered = len(lr) > 1
        w, _ = win.size
        imgui.set_next_window_pos((w - WIDTH - 8, 8), imgui.Cond_.always)
        imgui.set_next_window_size((WIDTH, 0), imgui.Cond_.always)
        if layered != self._unfolded_for:
            imgui.set_next_window_collapsed(not layered)
            self._unfolded_for = layered
        expanded, _ = imgui.begin(f"Layers ({len(lr)})###layers", None,
                                  imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize)
        panel.rects["Layers"] = _window_rect(imgui)
        try:
            if expanded:
                self._contents(WIDTH - 16)
        finally:
            imgui.end()
        self._count_in()

    def _count_in(self) -> None:
        """The pass's count-in ("3", "2", "1", "go"), large over the middle of the 3D view."""
        panel = self.panel
        passes = panel.window.editor.passes
        text = passes.count_in if passes is not None else None
        panel.shown_count_in = text
        if text is None:
            return
        imgui = panel.imgui
        x0, y0, w, h = panel.window.view_rect
        size = COUNT_IN_SIZE
        dl = imgui.get_foreground_draw_list()
        width = imgui.calc_text_size(text).x * size / imgui.get_font_size()
        pos = imgui.ImVec2(x0 + (w - width) / 2, y0 + h / 2 - size / 2)
        dl.add_text(imgui.get_font(), size, pos, imgui.get_color_u32(imgui.ImVec4(*COUNT_IN_COLOR)), text)

    def _contents(self, width: float) -> None:
        panel = self.panel
        imgui = panel.imgui
        win = panel.window
        ed = win.editor
        lr = ed.layered
        rows = min(max(len(lr), 2), 5)
        height = rows * imgui.get_frame_height_with_spacing() + 2 * imgui.get_style().window_padding.y
        if imgui.begin_child("layers", (0, height), imgui.ChildFlags_.borders):
            for i, x in enumerate(lr.layers):
                r, g, b = lr.color_of(x)
                imgui.color_button(f"##colour{i}", imgui.ImVec4(r, g, b, 1.0), imgui.ColorEditFlags_.no_tooltip,
                                   (imgui.get_frame_height(), imgui.get_frame_height()))
                imgui.same_line()
                changed, muted = imgui.checkbox(f"M##mute{i}", x.muted)
                panel._remember(f"mute {x.name}")
                if imgui.is_item_hovered():
                    imgui.set_tooltip("mute: the layer adds nothing (its joints fall to the layers below)")
                if changed:
                    panel._apply(lambda x=x, muted=muted: ed.set_muted(x, muted))
                imgui.same_line()
                changed, solo = imgui.checkbox(f"S##solo{i}", lr.solo == x.name)
                panel._remember(f"solo {x.name}")
                if imgui.is_item_hovered():
                    imgui.set_tooltip("solo: hear this layer alone")
                if changed:
                    panel._apply(lambda x=x, solo=solo: ed.set_solo(x if solo else None))
                imgui.same_line()
                if ed.passes is not None:
                    self._record_box(i, x.name)
                    imgui.same_line()
                mask = "all" if x.rig.masks_all else str(len(x.mask))
                label = f"{x.name}  {len(x.rig)} keys  {mask} joints{'  +' if x.mode == 'additive' else ''}##layer{i}"
                clicked, _ = imgui.selectable(label, x is ed.layer)
                panel._remember(f"layer {x.name}")
                if clicked:
                    panel._apply(lambda x=x: ed.select_layer(x))
        imgui.end_child()
        panel._button("Add layer", "add_layer", panel._tip("add_layer"))
        imgui.same_line()
        panel._button("Delete layer", "delete_layer", panel._tip("delete_layer"), enabled=len(lr) > 1)
        imgui.same_line()
        panel._button("Done" if ed.mask_editing else "Edit mask", "toggle_mask_edit", panel._tip("toggle_mask_edit"))
        panel.rects["Edit mask"] = panel.rects["Done" if ed.mask_editing else "Edit mask"]
        at = lr.layers.index(ed.layer)
        keys = panel._tip("move_layer_down")  # "shortcut: Ctrl+] / Ctrl+["
        panel._button("Move up", "move_layer_up", f"under the layer above it in the list ({keys})", enabled=at > 0)
        imgui.same_line()
        panel._button("Move down", "move_layer_down", f"over the layer below it in the list: it wins where their "
                      f"masks overlap ({keys})", enabled=at < len(lr) - 1)
        x = ed.layer
        if self._named is not x:
            self._named, self.name_text = x, x.name
        imgui.set_next_item_width(width - 80)
        _, self.name_text = imgui.input_text("##layername", self.name_text)
        panel._remember("layer name")
        imgui.same_line()
        if panel._button("Rename", None, "rename the selected layer to the name typed", enabled=bool(self.name_text)):
            text = self.name_text
            panel._apply(lambda: ed.rename_layer(x, text))
        imgui.push_item_width(150)
        choices = list(ed.source_choices())
        if x.source not in choices:
            choices.append(x.source)
        at = choices.index(x.source)
        changed, pick = imgui.combo("source", at, [source_label(c) for c in choices])
        panel._remember("source")
        if imgui.is_item_hovered():
            imgui.set_tooltip("the handle that drives this layer live (puppet live --device …)")
        if changed and pick != at:
            chosen = choices[pick]
            panel._apply(lambda: ed.set_source(x, chosen))
        at = MODES.index(x.mode)
        changed, pick = imgui.combo("mode", at, list(MODES))
        panel._remember("mode")
        if imgui.is_item_hovered():
            imgui.set_tooltip("override: the layer owns its joints; additive: its rotations ride on the layers below")
        if changed and pick != at:
            mode = MODES[pick]
            panel._apply(lambda: ed.set_mode(x, mode))
        imgui.pop_item_width()
        imgui.same_line()
        changed, rgb = imgui.color_edit3("##layercolour", list(lr.color_of(x)), imgui.ColorEditFlags_.no_inputs)
        panel._remember("colour")
        if changed:
            panel._apply(lambda: ed.set_color(x, rgb))
        if ed.passes is not None:
            self._pass_section(width)
        if ed.mask_editing:
            imgui.push_text_wrap_pos(width)
            imgui.text_colored(DIM_COLOR, f"click parts to put them in {x.name}'s mask or take them out "
                                          f"({'all' if x.rig.masks_all else len(x.mask)} joints)")
            imgui.pop_text_wrap_pos()

    def _record_box(self, i: int, name: str) -> None:
        """R: record this layer in the next pass (only layers with a device can be)."""
        panel = self.panel
        imgui = panel.imgui
        passes = panel.window.editor.passes
        assert passes is not None
        can = passes.recordable(name)
        if not can:
            imgui.begin_disabled()
        changed, on = imgui.checkbox(f"R##rec{i}", name in passes.record_layers and can)
        if not can:
            imgui.end_disabled()
        panel._remember(f"record {name}")
        if imgui.is_item_hovered(imgui.HoveredFlags_.allow_when_disabled):
            imgui.set_tooltip("record this layer in the next pass" if can else
                              "no device drives this layer: give it a source to record it")
        if changed and can:
            (passes.record_layers.add if on else passes.record_layers.discard)(name)

    def _pass_section(self, width: float) -> None:
        """The next pass: the take it plays over, its pre-roll, Record pass / Stop, the take clock."""
        panel = self.panel
        imgui = panel.imgui
        ed = panel.window.editor
        passes = ed.passes
        assert passes is not None
        imgui.separator_text("Pass")
        imgui.push_text_wrap_pos(width)
        over = passes.over
        ticked = ", ".join(sorted(passes.record_layers)) or "none ticked (R)"
        imgui.text_colored(DIM_COLOR, f"records {ticked}" + (f" over {over}" if over else ""))
        imgui.pop_text_wrap_pos()
        t = passes.take_time
        imgui.set_next_item_width(120)
        if t is not None:
            imgui.begin_disabled()
        changed, pre = imgui.slider_float("pre-roll", float(passes.preroll), 0.0, MAX_PREROLL, "%.1f s")
        if t is not None:
            imgui.end_disabled()
        panel._remember("pre-roll")
        if changed and t is None:
            passes.preroll = float(pre)
        imgui.same_line()
        panel._button("Stop pass" if t is not None else "Record pass", "record", panel._tip("record"))
        panel.rects["Record pass"] = panel.rects["Stop pass" if t is not None else "Record pass"]
        if t is not None:
            imgui.text_colored(DIM_COLOR, f"take clock {t:+.2f} s" + (f"   {passes.count_in}" if passes.count_in
                                                                       else ""))
