"""``puppet edit SCENE``: the viewer window showing every character of a scene, one selected.

The window is the single-rig :class:`~puppet.viewer.window.ViewerWindow` whose
``editor`` is the selected character's (:class:`~puppet.viewer.scene_editor.ActorEditor`),
so the handle, keys, posing, the panel and every shortcut work on that character as
they do on a rig alone. Three additions:

- every character is drawn (:class:`CastRenderer`: one renderer per character, so each
  one's meshes are uploaded once), the others without their keys;
- a click on another character selects it (and starts the drag there); **C** / **Shift+C**
  select the next / previous character; a "Characters" list beside the panel does too;
- Save writes the scene and every edited rig (:meth:`puppet.scene.Scene.save`).
"""

from __future__ import annotations

from .gui import PANEL_WIDTH, Panel
from .renderer import Renderer
from .scene_editor import SceneEditor
from .shortcuts import SCENE_HELP
from .window import ViewerWindow

#: Width of the character list window (pixels), to the right of the panel.
LIST_WIDTH = 180


class CastRenderer(Renderer):
    """Draws every character of the scene editor: itself the first one's renderer, one more per other.

    One renderer per character keeps each one's meshes uploaded once; the selected
    character is drawn from the scene the window built (what its picking sees).
    """

    def __init__(self, ctx, scene_editor: SceneEditor):
        self.scene_editor = scene_editor
        super().__init__(ctx)
        self._others = [Renderer(ctx) for _ in scene_editor.editors[1:]]

    def draw(self, scene, camera, size, offset=(0, 0), clear: bool = True, ground: bool = True) -> None:
        """Draw every character; ``scene`` is the selected one's (what the window built)."""
        views = self.scene_editor.scenes()
        views[self.scene_editor.selected] = scene
        for i, view in enumerate(views):
            first = i == 0
            if first:
                super().draw(view, camera, size, offset=offset, clear=clear, ground=ground)
            else:
                other = self._others[i - 1]
                other.show_skeleton = self.show_skeleton  # B toggles the bones of every character
                other.draw(view, camera, size, offset=offset, clear=False, ground=False)

    def release(self) -> None:
        for r in self._others:
            r.release()
        self._others = []
        super().release()


class SceneWindow(ViewerWindow):
    """The viewer window for a :class:`~puppet.viewer.scene_editor.SceneEditor`."""

    def __init__(self, scene_editor: SceneEditor, size=(1280, 720), samples: int | None = None,
                 visible: bool = True, gui: bool = True, title: str | None = None):
        self.scene_editor = scene_editor
        #: a live session moves the characters (through :attr:`on_frame`): draw continuously
        self.live = False
        super().__init__(scene_editor.editor, size=size, samples=samples, visible=visible, gui=False, title=title)
        self.renderer.release()
        self.renderer = CastRenderer(self.ctx, scene_editor)
        if gui:
            self.panel = ScenePanel(self)
        self.frame_all()

    @property
    def animating(self) -> bool:
        """A live session moves the characters, or the selected one plays back."""
        return self.live or super().animating

    # -- selection ----------------------------------------------------------------------
    def select(self, which) -> None:
        """Select a character (index or name): the panel, keys and mouse act on it from now."""
        if self._mouse["button"] is not None:
            return  # not in the middle of a drag
        self.editor = self.scene_editor.select(which)
        self._scene = None
        self._wake()

    def frame_all(self) -> None:
        w, h = self.view_size
        self.camera.frame_all(self.scene_editor.bounds_points(), aspect=w / h)

    def on_mouse_button(self, window, button, action, mods) -> None:
        glfw = self.glfw
        if (action == glfw.PRESS and button == glfw.MOUSE_BUTTON_LEFT and self._mouse["button"] is None
                and not self._gui_wants_mouse()):
            x, y = self.to_view(*self._cursor)
            hit = self.scene_editor.pick(x, y, self.camera, self.view_size)
            if hit is not None and hit != self.scene_editor.selected:
                self.select(hit)
        super().on_mouse_button(window, button, action, mods)

    def on_key(self, window, key, scancode, action, mods) -> None:
        glfw = self.glfw
        if (key == glfw.KEY_C and action in (glfw.PRESS, glfw.REPEAT) and not mods & glfw.MOD_CONTROL
                and not self._gui_wants_keyboard()):
            if self.panel is not None:
                self.panel.impl.keyboard_callback(window, key, scancode, action, mods)
            self._wake()
            self.select((self.scene_editor.selected + (-1 if mods & glfw.MOD_SHIFT else 1))
                        % len(self.scene_editor.editors))
            return
        super().on_key(window, key, scancode, action, mods)

    def _title(self) -> str:
        ed = self.scene_editor.editor
        star = " *" if ed.dirty else ""
        name = ed.path.name if ed.path else "scene"
        return f"puppet — {name} [{ed.actor.name}]{star}"


class ScenePanel(Panel):
    """The panel, plus a "Characters" list selecting who the panel edits."""

    def help_rows(self) -> tuple[tuple[str, str], ...]:
        return SCENE_HELP

    def _panel(self) -> None:
        super()._panel()
        imgui = self.imgui
        win = self.window
        se = win.scene_editor
        imgui.set_next_window_pos((PANEL_WIDTH + 8, 8))
        imgui.set_next_window_size((LIST_WIDTH, 0))
        flags = imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_collapse
        imgui.begin("Characters (C)", None, flags)
        for i, ed in enumerate(se.editors):
            label = f"{ed.actor.name}{' *' if ed.rig_dirty else ''}  ({len(ed.rig)} keys)"
            clicked, _ = imgui.selectable(f"{label}##character{i}", i == se.selected)
            self._remember(f"character {ed.actor.name}")
            if clicked and i != se.selected:
                win.select(i)
        imgui.end()


def run(scene, size=(1280, 720), samples: int | None = None) -> int:
    """Open the window on ``scene`` (a :class:`puppet.scene.Scene`) and run until closed."""
    window = SceneWindow(SceneEditor(scene), size=size, samples=samples)
    try:
        return window.run()
    finally:
        window.close()
        window.glfw.terminate()
