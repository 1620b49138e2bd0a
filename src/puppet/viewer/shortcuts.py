"""The viewer's keyboard shortcuts and mouse help, as data.

One table drives the key handling (:func:`keymap` turns it into a lookup from a
glfw key and modifiers to the action's name, which :class:`~puppet.viewer.actions.Actions`
runs), the help overlay and the button tooltips of the panel. Nothing here imports
glfw or OpenGL: the panel and the tests read the table without a window.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType


@dataclass(frozen=True)
class Shortcut:
    """A keyboard shortcut: glfw key name (e.g. ``"S"``, ``"DELETE"``), shown label, action, help text.

    ``action`` names a method of :class:`~puppet.viewer.actions.Actions`; an empty
    ``label`` keeps a second key for the same action out of the help overlay.
    """

    key: str
    label: str
    action: str
    description: str
    ctrl: bool = False
    shift: bool = False


SHORTCUTS: tuple[Shortcut, ...] = (
    Shortcut("S", "S", "set_key", "Set: key at the handle with the current pose"),
    Shortcut("DELETE", "Del", "delete_key", "Delete the selected key"),
    Shortcut("BACKSPACE", "Backspace", "delete_key", "Delete the selected key"),
    Shortcut("J", "J", "jump_to_key", "Jump handle and pose to the selected key"),
    Shortcut("TAB", "Tab", "next_key", "Select the next key"),
    Shortcut("TAB", "Shift+Tab", "previous_key", "Select the previous key", shift=True),
    Shortcut("L", "Ctrl+L", "add_layer", "Add a layer on top (then click parts for its mask)", ctrl=True),
    Shortcut("DELETE", "Ctrl+Del", "delete_layer", "Delete the selected layer", ctrl=True),
    Shortcut("RIGHT_BRACKET", "] / [", "next_layer", "Select the next / previous layer"),
    Shortcut("LEFT_BRACKET", "", "previous_layer", ""),
    Shortcut("RIGHT_BRACKET", "Ctrl+] / Ctrl+[", "move_layer_down",
             "Move the selected layer down / up the list (over / under its neighbour)", ctrl=True),
    Shortcut("LEFT_BRACKET", "", "move_layer_up", "", ctrl=True),
    Shortcut("M", "M", "toggle_mask_edit", "Mask editing on / off: click parts to put them in the layer"),
    Shortcut("R", "R", "record", "Record the handle's path / stop recording"),
    Shortcut("SPACE", "Space", "play", "Play / pause the recorded path"),
    Shortcut("PERIOD", ".", "stop", "Stop recording or playback"),
    Shortcut("L", "L", "toggle_loop", "Loop playback on / off"),
    Shortcut("Z", "Ctrl+Z", "undo", "Undo", ctrl=True),
    Shortcut("Y", "Ctrl+Y", "redo", "Redo", ctrl=True),
    Shortcut("Z", "Ctrl+Shift+Z", "redo", "Redo", ctrl=True, shift=True),
    Shortcut("S", "Ctrl+S", "save", "Save the rig", ctrl=True),
    Shortcut("O", "Ctrl+O", "open", "Open the rig named in the file field", ctrl=True),
    Shortcut("F", "F", "frame_all", "Frame everything"),
    Shortcut("B", "B", "toggle_skeleton", "Bones over an imported mesh on / off"),
    Shortcut("HOME", "Home", "reset_pose", "Reset the pose to rest"),
    Shortcut("0", "0", "reset_joint", "Reset the selected joint"),
    Shortcut("K", "K", "cycle_kernel", "Kernel: linear / cubic"),
    Shortcut("O", "O", "cycle_orthonormalize", "Orthonormalization: paper / polar"),
    Shortcut("ESCAPE", "Esc", "deselect", "Clear the selection"),
    Shortcut("LEFT", "Left/Right", "orbit_left", "Orbit the camera"),
    Shortcut("RIGHT", "", "orbit_right", ""),
    Shortcut("UP", "Up/Down", "orbit_up", "Tilt the camera"),
    Shortcut("DOWN", "", "orbit_down", ""),
    Shortcut("F1", "F1 / H", "toggle_help", "Show / hide this help"),
    Shortcut("H", "", "toggle_help", ""),
    Shortcut("Q", "Ctrl+Q", "quit", "Quit (asks about unsaved changes)", ctrl=True),
)

MOUSE_HELP: tuple[tuple[str, str], ...] = (
    ("Drag handle", "move it parallel to the screen"),
    ("Drag shadow", "move it parallel to the ground"),
    ("Drag key", "move the key (Shift: along the ground)"),
    ("Drag part", "rotate its joint (Ctrl: spin, Shift: move root)"),
    ("Click part (M on)", "put its joint in the layer's mask / take it out"),
    ("Drag a layer's handle", "select that layer and drive it"),
    ("Drag empty / right", "orbit the camera"),
    ("Middle / Shift+right", "pan"),
    ("Wheel", "zoom"),
    ("Drop a file", "open that rig"),
)

#: The scene window's keys (``puppet edit SCENE``), shown in its help after :data:`SHORTCUTS`.
SCENE_HELP: tuple[tuple[str, str], ...] = (
    ("C / Shift+C", "Select the next / previous character"),
    ("Click a character", "select it (and drag what was hit)"),
)

#: (glfw key code, ctrl, shift) → action name
Keymap = dict[tuple[int, bool, bool], str]


def keymap(glfw: ModuleType, shortcuts: tuple[Shortcut, ...] = SHORTCUTS) -> Keymap:
    """The table as a lookup: ``(glfw key code, ctrl, shift)`` → action name.

    Built once per window; a key name glfw does not know is a mistake in the table
    and raises ``AttributeError`` here rather than being ignored on a key press; so
    does a chord bound to two actions (``ValueError``).
    """
    table: Keymap = {}
    for s in shortcuts:
        chord = (getattr(glfw, f"KEY_{s.key}"), s.ctrl, s.shift)
        if chord in table:
            raise ValueError(f"shortcut {s.label or s.key!r} is bound twice ({table[chord]} and {s.action})")
        table[chord] = s.action
    return table


def labels(action: str, shortcuts: tuple[Shortcut, ...] = SHORTCUTS) -> list[str]:
    """The shown labels of every key that runs ``action`` (for tooltips)."""
    return [s.label for s in shortcuts if s.action == action and s.label]
