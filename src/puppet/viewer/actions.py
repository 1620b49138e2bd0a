"""What the viewer's buttons and shortcuts do: one named action each.

:class:`Actions` is the one place that turns an action name (from the shortcut
table, :mod:`~puppet.viewer.shortcuts`, or a panel button) into editor, camera and
window calls, so a button and its key can never drift apart. A user error becomes
the editor's status line, never a crash.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from ..errors import PuppetError
from .editor import KERNELS, ORTHONORMALIZATIONS

if TYPE_CHECKING:
    from .window import ViewerWindow

#: Degrees the arrow keys orbit the camera per press.
ARROW_ORBIT_DEG = 5.0

_ACTIONS: dict[str, Callable[[Actions], None]] = {}


def _action(fn: Callable[[Actions], None]) -> Callable[[Actions], None]:
    """Register ``fn`` as the action of its name."""
    _ACTIONS[fn.__name__] = fn
    return fn


def _cycled(options: tuple[str, ...], current: str) -> str:
    """The option after ``current`` (the first one if ``current`` is none of them)."""
    return options[(options.index(current) + 1) % len(options)] if current in options else options[0]


class Actions:
    """The viewer's actions, run by name on one :class:`~puppet.viewer.window.ViewerWindow`."""

    def __init__(self, window: ViewerWindow):
        self.window = window

    @staticmethod
    def names() -> frozenset[str]:
        """Every action name :meth:`run` knows."""
        return frozenset(_ACTIONS)

    def run(self, name: str) -> None:
        """Run the action ``name``; a :class:`PuppetError` goes to the status line.

        An unknown name is a programming mistake and raises ``KeyError``.
        """
        fn = _ACTIONS[name]
        try:
            fn(self)
        except PuppetError as err:
            self.window.editor.fail(str(err))

    # -- keys -------------------------------------------------------------------------
    @_action
    def set_key(self) -> None:
        self.window.editor.set_key()

    @_action
    def delete_key(self) -> None:
        self.window.editor.delete_key()

    @_action
    def jump_to_key(self) -> None:
        self.window.editor.jump_to_key()

    @_action
    def next_key(self) -> None:
        self.window.editor.select_next_key(1)

    @_action
    def previous_key(self) -> None:
        self.window.editor.select_next_key(-1)

    # -- layers -----------------------------------------------------------------------
    @_action
    def add_layer(self) -> None:
        self.window.editor.add_layer()

    @_action
    def delete_layer(self) -> None:
        self.window.editor.delete_layer()

    @_action
    def move_layer_down(self) -> None:
        self.window.editor.move_layer(step=1)

    @_action
    def move_layer_up(self) -> None:
        self.window.editor.move_layer(step=-1)

    @_action
    def toggle_mask_edit(self) -> None:
        self.window.editor.toggle_mask_edit()

    @_action
    def next_layer(self) -> None:
        ed = self.window.editor
        layers = ed.layered.layers
        ed.select_layer((layers.index(ed.layer) + 1) % len(layers))

    @_action
    def previous_layer(self) -> None:
        ed = self.window.editor
        layers = ed.layered.layers
        ed.select_layer((layers.index(ed.layer) - 1) % len(layers))

    # -- record / play ----------------------------------------------------------------
    @_action
    def record(self) -> None:
        ed = self.window.editor
        pb = ed.playback
        if pb.state == "recording":
            pb.stop()
            ed.status = f"recorded {pb.duration:.1f} s"
        else:
            pb.record()
            ed.status = "recording the handle — press R or Stop to finish"

    @_action
    def play(self) -> None:
        pb = self.window.editor.playback
        if pb.state == "playing":
            pb.pause()
        else:
            if pb.state == "recording":
                pb.stop()
            pb.play()

    @_action
    def stop(self) -> None:
        self.window.editor.playback.stop()

    @_action
    def toggle_loop(self) -> None:
        pb = self.window.editor.playback
        pb.loop = not pb.loop

    # -- history and files ------------------------------------------------------------
    @_action
    def undo(self) -> None:
        self.window.editor.undo()

    @_action
    def redo(self) -> None:
        self.window.editor.redo()

    @_action
    def save(self) -> None:
        win, ed = self.window, self.window.editor
        path = win.panel.file_path if win.panel is not None and win.panel.file_path else None
        if ed.path is not None and (path is None or path == str(ed.path)):
            path = None
        if path is None and ed.path is None:
            raise PuppetError("type a file name (e.g. my_rig.json) in the file field at the top, then Save")
        ed.save(path)

    @_action
    def open(self) -> None:
        win = self.window
        if win.panel is None or not win.panel.file_path:
            raise PuppetError("type a rig file or built-in rig name in the file field, then Open")
        if win.editor.dirty and not win.panel.confirm_discard():
            return
        win.editor.open(win.panel.file_path)
        win.frame_all()

    # -- pose and settings ------------------------------------------------------------
    @_action
    def frame_all(self) -> None:
        self.window.frame_all()

    @_action
    def reset_pose(self) -> None:
        self.window.editor.reset_pose()

    @_action
    def reset_joint(self) -> None:
        self.window.editor.reset_joint()

    @_action
    def cycle_kernel(self) -> None:
        ed = self.window.editor
        ed.set_setting("kernel", _cycled(KERNELS, ed.rig.kernel))

    @_action
    def cycle_orthonormalize(self) -> None:
        ed = self.window.editor
        ed.set_setting("orthonormalize", _cycled(ORTHONORMALIZATIONS, ed.rig.orthonormalize))

    @_action
    def deselect(self) -> None:
        ed = self.window.editor
        ed.selected_key = ed.selected_joint = None

    # -- camera and window ------------------------------------------------------------
    @_action
    def orbit_left(self) -> None:
        self.window.camera.orbit(-ARROW_ORBIT_DEG, 0)

    @_action
    def orbit_right(self) -> None:
        self.window.camera.orbit(ARROW_ORBIT_DEG, 0)

    @_action
    def orbit_up(self) -> None:
        self.window.camera.orbit(0, ARROW_ORBIT_DEG)

    @_action
    def orbit_down(self) -> None:
        self.window.camera.orbit(0, -ARROW_ORBIT_DEG)

    @_action
    def toggle_skeleton(self) -> None:
        r = self.window.renderer
        r.show_skeleton = not r.show_skeleton

    @_action
    def toggle_help(self) -> None:
        self.window.show_help = not self.window.show_help

    @_action
    def quit(self) -> None:
        self.window.request_close()
