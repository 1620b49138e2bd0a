"""The viewer's imgui-bundle panel: buttons, key list, settings, playback, files.

Every button calls the same named action as its keyboard shortcut
(:meth:`ViewerWindow.do`, :class:`~puppet.viewer.actions.Actions`), so the two can
never drift apart; tooltips and the help overlay read the shortcut table
(:mod:`~puppet.viewer.shortcuts`), not the window. Button rectangles of
the last frame are kept in :attr:`Panel.rects` (label → (x0, y0, x1, y1) in window
coordinates) so tests can click them through imgui's own input queue.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")  # see window.py: PyOpenGL must use EGL

import numpy as np  # noqa: E402

from ..engine.rig import key_label  # noqa: E402
from ..errors import PuppetError  # noqa: E402
from . import take_view  # noqa: E402
from .editor import KERNELS, ORTHONORMALIZATIONS  # noqa: E402
from .layer_panel import LayerList  # noqa: E402
from .shortcuts import MOUSE_HELP, SHORTCUTS, labels  # noqa: E402

PANEL_WIDTH = 310
#: What the empty file field shows.
FILE_HINT = "rig file to open or save"
#: The key list's title and column header, aligned with its rows (imgui's default font is
#: monospaced): the key's number (from 0, as everywhere), its handle position, its weight at the handle.
KEY_HEADER = f"{'key':>3}  {'handle position (m)':<19}  {'weight':>6}"
ERROR_COLOR = (1.0, 0.45, 0.4, 1.0)
DIM_COLOR = (0.7, 0.72, 0.76, 1.0)


class Panel:
    """The imgui panel of a :class:`~puppet.viewer.window.ViewerWindow`."""

    def __init__(self, window):
        from imgui_bundle import imgui
        from imgui_bundle.python_backends.glfw_backend import GlfwRenderer

        self.imgui = imgui
        self.window = window
        self.context = imgui.create_context()
        imgui.set_current_context(self.context)
        io = imgui.get_io()
        io.set_ini_filename(None)  # never write imgui.ini into the user's folder
        imgui.style_colors_dark()
        self.impl = GlfwRenderer(window.window, attach_callbacks=False)
        self.rects: dict[str, tuple[float, float, float, float]] = {}
        ed = window.editor
        self.file_path = str(ed.path) if ed.path else ""
        self._modal: dict | None = None
        self._open_modal = False
        self.closed_after_prompt = False
        self._last_time: float | None = None  # glfw time of the last frame, for imgui's delta time
        self.layer_list = LayerList(self)
        #: The count-in text drawn over the view in the last frame (None: none), for tests.
        self.shown_count_in: str | None = None
        #: The first column of the help overlay as last drawn (F1), for tests.
        self.help_shown: list[str] = []

    # -- input state ------------------------------------------------------------------
    def wants_mouse(self) -> bool:
        self.imgui.set_current_context(self.context)
        return bool(self.imgui.get_io().want_capture_mouse)

    def wants_keyboard(self) -> bool:
        self.imgui.set_current_context(self.context)
        return bool(self.imgui.get_io().want_capture_keyboard)

    # -- prompts ------------------------------------------------------------------------
    def ask_quit(self) -> None:
        """The unsaved-changes prompt shown when the window is closed."""
        self._modal = {
            "title": "Unsaved changes",
            "text": "The rig has unsaved changes.",
            "buttons": [("Save and quit", self._save_and_quit), ("Quit without saving", self._discard_and_quit),
                        ("Cancel", None)],
        }
        self._open_modal = True

    def confirm_discard(self) -> bool:
        """Ask before Open replaces a rig with unsaved changes; False now, acts on the answer."""
        target = self.file_path

        def go():
            self.window.editor.open(target)
            self.window.frame_all()

        self._modal = {
            "title": "Unsaved changes",
            "text": f"Discard the unsaved changes and open {target}?",
            "buttons": [("Discard and open", go), ("Cancel", None)],
        }
        self._open_modal = True
        return False

    def _save_and_quit(self) -> None:
        self.window.do("save")
        if not self.window.editor.dirty:
            self._quit()

    def _discard_and_quit(self) -> None:
        self._quit()

    def _quit(self) -> None:
        self.window.should_quit = True
        self.window.glfw.set_window_should_close(self.window.window, True)

    # -- drawing ------------------------------------------------------------------------
    def _button(self, label: str, action: str | None = None, tooltip: str = "", enabled: bool = True) -> bool:
        imgui = self.imgui
        if not enabled:
            imgui.begin_disabled()
        clicked = imgui.button(label)
        if not enabled:
            imgui.end_disabled()
        self._remember(label)
        if tooltip and imgui.is_item_hovered():
            imgui.set_tooltip(tooltip)
        if clicked and action is not None and enabled:
            self.window.do(action)
        return clicked and enabled

    def _remember(self, label: str) -> None:
        """Keep where the last item was drawn as ``rects[label]`` (x0, y0, x1, y1), window pixels."""
        mn, mx = self.imgui.get_item_rect_min(), self.imgui.get_item_rect_max()
        self.rects[label] = (mn.x, mn.y, mx.x, mx.y)

    def center(self, label: str) -> tuple[float, float]:
        """Where to click button ``label`` (as drawn in the last frame)."""
        x0, y0, x1, y1 = self.rects[label]
        return (x0 + x1) / 2, (y0 + y1) / 2

    def draw(self) -> None:
        imgui = self.imgui
        imgui.set_current_context(self.context)
        self._process_inputs()
        imgui.new_frame()
        try:
            self._panel()
            self.layer_list.draw()
            if self.window.show_help:
                self._help()
            self._modal_window()
        finally:
            imgui.render()
        self.impl.render(imgui.get_draw_data())

    def _process_inputs(self) -> None:
        """Display size and frame time for imgui, from the window's cached sizes.

        (The backend's own version asks X for the window size twice per frame.)
        """
        io = self.imgui.get_io()
        (w, h), (fw, fh) = self.window.size, self.window.framebuffer_size
        io.display_size = self.imgui.ImVec2(w, h)
        io.display_framebuffer_scale = self.imgui.ImVec2(fw / w, fh / h)
        now = self.window.glfw.get_time()
        last = self._last_time
        io.delta_time = max(now - last, 1e-3) if last is not None else 1 / 60
        self._last_time = now

    def _tip(self, action: str) -> str:
        keys = labels(action)
        return f"shortcut: {' / '.join(keys)}" if keys else ""

    def _panel(self) -> None:
        imgui = self.imgui
        win = self.window
        ed = win.editor
        rig = ed.rig
        _, h = win.size
        imgui.set_next_window_pos((0, 0))
        imgui.set_next_window_size((PANEL_WIDTH, h))
        flags = imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_collapse
        imgui.begin("puppet", None, flags)
        title = ed.path.name if ed.path else (rig.name or rig.skeleton.name or "new rig")
        imgui.text(f"{title}{' *' if ed.dirty else ''}   {len(rig)} keys")
        imgui.same_line()
        imgui.text_colored(DIM_COLOR, f"  {win.frame_time * 1000:.0f} ms/frame")
        if ed.status:
            imgui.push_text_wrap_pos(PANEL_WIDTH - 10)
            imgui.text_colored(ERROR_COLOR if ed.status_error else DIM_COLOR, ed.status)
            imgui.pop_text_wrap_pos()
        if rig.unconverged and len(rig):
            imgui.push_text_wrap_pos(PANEL_WIDTH - 10)
            imgui.text_colored(ERROR_COLOR, "distorted (no convergence): " + ", ".join(rig.unconverged)
                               + " — move or delete keys")
            imgui.pop_text_wrap_pos()

        imgui.set_next_item_width(PANEL_WIDTH - 20)
        _, self.file_path = imgui.input_text_with_hint("##file", FILE_HINT, self.file_path)
        self._remember("file")
        if not self.file_path and imgui.is_item_hovered():
            imgui.set_tooltip("rig file (or built-in rig name) for Open and Save")
        self._button("Open", "open", self._tip("open"))
        imgui.same_line()
        self._button("Save", "save", self._tip("save"))
        imgui.same_line()
        self._button("Undo", "undo", self._tip("undo"), enabled=ed.can_undo)
        imgui.same_line()
        self._button("Redo", "redo", self._tip("redo"), enabled=ed.can_redo)
        imgui.same_line()
        self._button("Help", "toggle_help", self._tip("toggle_help"))

        weights = rig.weights_at(ed.handle) if len(rig) else np.zeros(0)
        rows = min(max(len(rig), 3), 8)  # the list grows with the keys, then scrolls
        style = imgui.get_style()
        pad = style.window_padding.y
        # The section's title line is the list's column header, its words over the rows' columns
        # (the rows start after the child's border and padding).
        imgui.push_style_var(imgui.StyleVar_.separator_text_padding,
                             (style.window_padding.x + style.child_border_size, style.separator_text_padding.y))
        imgui.separator_text(KEY_HEADER)
        imgui.pop_style_var()
        self._remember("key list header")
        if imgui.begin_child("keys", (0, rows * imgui.get_text_line_height_with_spacing() + 2 * pad),
                             imgui.ChildFlags_.borders):
            for i, key in enumerate(rig.keys):
                p = key.position
                w = round(float(weights[i]), 2) + 0.0  # no "-0.00"
                label = f"{i:3d}  ({p[0]:+.2f} {p[1]:+.2f} {p[2]:+.2f})  {w:6.2f}##key{i}"
                clicked, _ = imgui.selectable(label, ed.selected_key == i)
                mn, mx = imgui.get_item_rect_min(), imgui.get_item_rect_max()
                self.rects[key_label(i)] = (mn.x, mn.y, mx.x, mx.y)
                if clicked:
                    ed.select_key(i)
                    if imgui.is_mouse_double_clicked(0):
                        win.do("jump_to_key")
        imgui.end_child()
        self._button("Set", "set_key", self._tip("set_key"))
        imgui.same_line()
        self._button("Delete", "delete_key", self._tip("delete_key"), enabled=ed.selected_key is not None)
        imgui.same_line()
        self._button("Jump", "jump_to_key", self._tip("jump_to_key"), enabled=ed.selected_key is not None)

        imgui.separator_text("Record / play")
        pb = ed.playback
        self._button("Stop recording" if pb.state == "recording" else "Record", "record", self._tip("record"))
        imgui.same_line()
        self._button("Pause" if pb.state == "playing" else "Play", "play", self._tip("play"),
                     enabled=pb.duration > 0 or pb.state == "recording")
        imgui.same_line()
        self._button("Stop", "stop", self._tip("stop"), enabled=pb.state != "idle")
        if pb.duration > 0:
            changed, t = imgui.slider_float("time", float(pb.time), 0.0, float(pb.duration), "%.2f s")
            if changed:
                pb.seek(t)
            changed, loop = imgui.checkbox("loop", bool(pb.loop))
            if changed:
                pb.loop = loop
            imgui.same_line()
            imgui.set_next_item_width(120)
            changed, speed = imgui.slider_float("speed", float(pb.speed), 0.1, 4.0, "%.2fx")
            if changed:
                pb.speed = speed
        imgui.text_colored(DIM_COLOR, f"{pb.state}   {pb.time:.2f} / {pb.duration:.2f} s")
        take_view.draw_panel(imgui, ed, PANEL_WIDTH - 20, self.rects)

        imgui.separator_text("Interpolation")
        imgui.push_item_width(150)
        self._combo("kernel", KERNELS, rig.kernel)
        self._combo("orthonormalization", ORTHONORMALIZATIONS, rig.orthonormalize, setting="orthonormalize")
        changed, s = imgui.slider_float("smoothing", float(rig.smoothing), 0.0, 1.0, "%.3f")
        if changed:
            self._apply(lambda: ed.set_setting("smoothing", float(s)))
        options = ["off", *ed.skeleton.joints]
        current = options.index(rig.ik.effector) if rig.ik is not None else 0
        changed, new = imgui.combo("IK effector", current, options)
        if changed and new != current:
            self._apply(lambda: ed.set_ik(None if new == 0 else options[new]))
        if rig.ik is not None:
            # The chain IK may bend: every unbroken parent path above the effector.
            from ..engine import ik

            sk = ed.skeleton
            chains = [tuple(sk.joints[j] for j in c) for c in ik.candidate_chains(sk, rig.ik.effector)]
            labels = [" > ".join(c) for c in chains]
            at = chains.index(rig.ik.chain) if rig.ik.chain in chains else 0
            changed, pick = imgui.combo("IK chain", at, labels)
            if changed and pick != at:
                effector, chosen = rig.ik.effector, list(chains[pick])
                self._apply(lambda: ed.set_ik(effector, chosen))
        imgui.pop_item_width()

        imgui.separator_text("Handle and pose")
        imgui.set_next_item_width(200)
        changed, hv = imgui.input_float3("handle", [float(v) for v in ed.handle], "%.3f")
        if changed:
            ed.move_handle(hv)
        joint = ed.skeleton.joints[ed.selected_joint] if ed.selected_joint is not None else "none (click a part)"
        imgui.text(f"joint: {joint}")
        self._button("Reset joint", "reset_joint", self._tip("reset_joint"), enabled=ed.selected_joint is not None)
        imgui.same_line()
        self._button("Reset pose", "reset_pose", self._tip("reset_pose"))
        imgui.same_line()
        self._button("Frame all", "frame_all", self._tip("frame_all"))

        imgui.separator_text("Device")
        imgui.push_text_wrap_pos(PANEL_WIDTH - 10)
        imgui.text_colored(DIM_COLOR, ed.device_status)
        imgui.pop_text_wrap_pos()
        if ed.send is not None:
            self._send_section(ed.send)

        imgui.end()

    def _send_section(self, send) -> None:
        """The Send toggle: stream the pose to other programs (VMC / OSC), with its target."""
        imgui = self.imgui
        changed, on = imgui.checkbox("Send", send.enabled)
        self._remember("Send")
        if changed:
            send.set_enabled(on)
        imgui.same_line()
        imgui.text_colored(DIM_COLOR, send.label)
        imgui.push_text_wrap_pos(PANEL_WIDTH - 10)
        imgui.text_colored(ERROR_COLOR if send.error else DIM_COLOR, send.status())
        imgui.pop_text_wrap_pos()

    def _apply(self, fn) -> None:
        try:
            fn()
        except PuppetError as err:
            self.window.editor.fail(str(err))

    def _combo(self, label: str, options, current: str, setting: str | None = None) -> None:
        imgui = self.imgui
        idx = options.index(current) if current in options else 0
        changed, new = imgui.combo(label, idx, list(options))
        if changed and new != idx:
            self._apply(lambda: self.window.editor.set_setting(setting or label, options[new]))

    def help_rows(self) -> tuple[tuple[str, str], ...]:
        """Rows the help overlay shows after the shortcut table (a window's own keys); none here."""
        return ()

    def _help(self) -> None:
        imgui = self.imgui
        w, h = self.window.size
        imgui.set_next_window_pos((PANEL_WIDTH + 20, 20))
        imgui.set_next_window_bg_alpha(0.9)
        flags = imgui.WindowFlags_.always_auto_resize | imgui.WindowFlags_.no_collapse
        expanded, still_open = imgui.begin("Help (F1)", True, flags)
        if expanded and imgui.begin_table("shortcuts", 2):
            for label, text in MOUSE_HELP:
                imgui.table_next_row()
                imgui.table_next_column()
                imgui.text(label)
                imgui.table_next_column()
                imgui.text(text)
            rows = [(s.label, s.description) for s in SHORTCUTS if s.label]
            for label, text in rows + list(self.help_rows()):
                imgui.table_next_row()
                imgui.table_next_column()
                imgui.text(label)
                imgui.table_next_column()
                imgui.text(text)
            self.help_shown = [label for label, _ in list(MOUSE_HELP) + rows + list(self.help_rows())]
            imgui.end_table()
        imgui.end()
        if still_open is False:
            self.window.show_help = False

    def _modal_window(self) -> None:
        imgui = self.imgui
        if self._modal is None:
            return
        title = self._modal["title"] + "##modal"
        if self._open_modal:
            imgui.open_popup(title)
            self._open_modal = False
        w, h = self.window.size
        imgui.set_next_window_pos((w / 2, h / 2), imgui.Cond_.always, (0.5, 0.5))
        opened, _ = imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)
        if not opened:
            return
        imgui.text(self._modal["text"])
        for k, (label, fn) in enumerate(self._modal["buttons"]):
            if k:
                imgui.same_line()
            if self._button(label):
                imgui.close_current_popup()
                self._modal = None
                if fn is not None:
                    self._apply(fn)
                break
        imgui.end_popup()

    def shutdown(self) -> None:
        self.imgui.set_current_context(self.context)
        self.impl.shutdown()
        self.imgui.destroy_context(self.context)
