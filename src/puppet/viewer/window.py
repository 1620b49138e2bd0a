"""The viewer window (``puppet edit``): glfw + moderngl, input turned into editor calls.

The OpenGL context comes from glfw through **EGL** (not GLX), so the same process
can also use EGL off-screen contexts (mixing GLX windows with EGL crashes X), and
moderngl attaches to it with a loader built on ``glfw.get_proc_address``.

Mouse: left-drag the pink handle (screen plane), its shadow (ground plane), a
yellow key (screen plane; Shift: ground plane) or a part (rotate its joint; Ctrl:
spin; Shift: move the root). Left-drag on empty space or right-drag orbits,
middle-drag (or Shift+right) pans, the wheel zooms. Keys: see
:data:`~puppet.viewer.shortcuts.SHORTCUTS` (F1 shows them in the window); what each
does is in :class:`~puppet.viewer.actions.Actions`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

# The imgui-bundle backend draws through PyOpenGL, which must talk to the same EGL
# context as glfw; this has to be set before PyOpenGL is first imported.
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

from ..errors import PuppetError  # noqa: E402
from .actions import Actions  # noqa: E402
from .camera import Camera  # noqa: E402
from .editor import Editor  # noqa: E402
from .shortcuts import keymap  # noqa: E402

ORBIT_DEG_PER_PIXEL = 0.4


def check_display() -> None:
    """Raise a one-line :class:`PuppetError` when there is no display to open a window on."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise PuppetError(
            "puppet edit: no display (DISPLAY is not set), so no window can open; "
            "for images without a window use: puppet render RIG --handle X,Y,Z --out frame.png"
        )


class _GlfwLoader:
    """moderngl's loader interface over ``glfw.get_proc_address`` (the current EGL context)."""

    def __init__(self, glfw):
        self._glfw = glfw

    def load_opengl_function(self, name: str) -> int:
        return self._glfw.get_proc_address(name) or 0

    def release(self) -> None:
        pass


class ViewerWindow:
    """A glfw window showing an :class:`Editor`, with the imgui panel.

    Parameters
    ----------
    editor : Editor
    size : (int, int)
        Window size in screen coordinates.
    samples : int or None
        Multisampling of the 3D view; None: 4× on a GPU, off on a software
        renderer (llvmpipe), where it would triple the frame time.
    visible : bool
        False for tests (the window exists but is not shown).
    gui : bool
        Draw the imgui panel (and route input to it first).
    title : str, optional
        A fixed window title (a `` *`` is added while there are unsaved changes);
        default "puppet — <rig file or name>".

    Call :meth:`run` for the main loop, or :meth:`frame` per frame when embedding.

    Examples
    --------
    A live session drives the handle from a device and records takes with its own
    recorder (any object with ``poll()``, any :class:`~puppet.viewer.editor.Playback`):

    >>> editor = Editor(rig)                          # doctest: +SKIP
    >>> editor.handle_source = device                 # poll() -> (3,) metres or None
    >>> editor.playback = take_recorder               # record/stop/play/pause/seek
    >>> ViewerWindow(editor).run()                    # doctest: +SKIP
    """

    def __init__(self, editor: Editor, size=(1280, 720), samples: int | None = None, visible: bool = True,
                 gui: bool = True, title: str | None = None):
        import glfw
        import moderngl

        check_display()
        self.glfw = glfw
        self.editor = editor
        reporting, glfw.ERROR_REPORTING = glfw.ERROR_REPORTING, "ignore"
        try:
            ok = glfw.init()
            desc = None if ok else glfw.get_error()[1]
        finally:
            glfw.ERROR_REPORTING = reporting
        if not ok:
            raise PuppetError(
                f"puppet edit: cannot open the display {os.environ.get('DISPLAY', '')!r}"
                f"{f' ({desc.decode() if isinstance(desc, bytes) else desc})' if desc else ''}; "
                "for images without a window use: puppet render RIG --handle X,Y,Z --out frame.png"
            )
        self._fixed_title = title  # None: "puppet — <rig>", kept current with the file name
        self.window = self._create_window(size, visible, title or "puppet")
        self._shown_title = title or "puppet"
        self.on_resize(None, *glfw.get_window_size(self.window))
        self.on_framebuffer_resize(None, *glfw.get_framebuffer_size(self.window))
        glfw.make_context_current(self.window)
        glfw.swap_interval(1 if visible else 0)
        moderngl.init_context(_GlfwLoader(glfw))
        self.ctx = moderngl.get_context()
        from .renderer import Renderer

        self.renderer = Renderer(self.ctx)
        if samples is None:
            name = str(self.ctx.info.get("GL_RENDERER", "")).lower()
            samples = 0 if any(s in name for s in ("llvmpipe", "softpipe", "swrast")) else 4
        self.samples = min(max(int(samples), 0), self.ctx.max_samples)
        # (size, framebuffer, colour and depth renderbuffers) of the 3D view, made on first use
        self._msaa: tuple | None = None
        self.camera = Camera()
        self.show_help = False
        self.should_quit = False
        #: called with ``dt`` (seconds) every frame after the editor's update (e.g. a camera
        #: that follows a walking body; a stop request that sets :attr:`should_quit`)
        self.on_frame: list[Callable[[float], object]] = []
        self._pending_frames = 3
        self._mouse: dict = {"button": None, "last": (0.0, 0.0), "mode": None}
        self._cursor = tuple(float(v) for v in glfw.get_cursor_pos(self.window))
        self._time = glfw.get_time()
        self.frame_time = 0.0
        self.actions = Actions(self)
        self._keymap = keymap(glfw)
        self._scene: tuple[tuple, object] | None = None  # (state key, scene) last drawn, for picking
        #: the editors' whole-take views this window evaluates in the background (closed with it)
        self._take_views: list = []
        self.panel = None
        if gui:
            from .gui import Panel

            self.panel = Panel(self)
        self.frame_all()
        self._install_callbacks()

    # -- setup ------------------------------------------------------------------------
    def _create_window(self, size, visible, title):
        glfw = self.glfw
        glfw.default_window_hints()
        glfw.window_hint(glfw.CONTEXT_CREATION_API, glfw.EGL_CONTEXT_API)
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.SAMPLES, 0)  # multisampling happens in our own framebuffer
        glfw.window_hint(glfw.VISIBLE, bool(visible))
        # We explain failures ourselves (ERROR_REPORTING is pyGLFW's, missing from its stubs).
        reporting, glfw.ERROR_REPORTING = glfw.ERROR_REPORTING, "ignore"  # type: ignore[attr-defined]
        try:
            win = glfw.create_window(int(size[0]), int(size[1]), title, None, None)
            if win:
                return win
            found = self._probe_version()
        finally:
            glfw.ERROR_REPORTING = reporting  # type: ignore[attr-defined]
        glfw.terminate()
        raise PuppetError(
            f"puppet edit: OpenGL 3.3 core is needed, but the display offers {found}; "
            "update the graphics driver or Mesa, or use puppet render (off-screen)"
        )

    def _probe_version(self) -> str:
        """Describe what OpenGL a plain window gets (for the error message)."""
        glfw = self.glfw
        glfw.default_window_hints()
        glfw.window_hint(glfw.CONTEXT_CREATION_API, glfw.EGL_CONTEXT_API)
        glfw.window_hint(glfw.VISIBLE, False)
        win = glfw.create_window(64, 64, "probe", None, None)
        if not win:
            return "no OpenGL context at all"
        try:
            major = glfw.get_window_attrib(win, glfw.CONTEXT_VERSION_MAJOR)
            minor = glfw.get_window_attrib(win, glfw.CONTEXT_VERSION_MINOR)
            return f"OpenGL {major}.{minor}"
        finally:
            glfw.destroy_window(win)

    def _install_callbacks(self) -> None:
        glfw, w = self.glfw, self.window
        glfw.set_mouse_button_callback(w, self.on_mouse_button)
        glfw.set_cursor_pos_callback(w, self.on_cursor_pos)
        glfw.set_scroll_callback(w, self.on_scroll)
        glfw.set_key_callback(w, self.on_key)
        glfw.set_char_callback(w, self.on_char)
        glfw.set_window_close_callback(w, self.on_close)
        glfw.set_window_size_callback(w, self.on_resize)
        glfw.set_framebuffer_size_callback(w, self.on_framebuffer_resize)
        glfw.set_drop_callback(w, self.on_drop)

    @property
    def dragging_kind(self) -> str | None:
        """What the left mouse button is dragging now (see :attr:`Editor.dragging`), or None."""
        return self.editor.dragging if self._mouse["mode"] == "edit" else None

    # -- geometry -----------------------------------------------------------------------
    @property
    def size(self) -> tuple[int, int]:
        """Window size in screen coordinates (the cursor's units)."""
        return self._size

    @property
    def framebuffer_size(self) -> tuple[int, int]:
        return self._fb_size

    def on_resize(self, window, w, h) -> None:
        # Sizes are cached from these callbacks: asking X each time is a round trip
        # (milliseconds under load), and a frame needs them several times.
        self._wake()
        self._size = (max(int(w), 1), max(int(h), 1))

    def on_framebuffer_resize(self, window, w, h) -> None:
        self._wake()
        self._fb_size = (max(int(w), 1), max(int(h), 1))

    @property
    def view_rect(self) -> tuple[int, int, int, int]:
        """The 3D view beside the panel: (x, y, w, h) in screen coordinates, y down."""
        from .gui import PANEL_WIDTH

        w, h = self.size
        x0 = min(PANEL_WIDTH, w - 1) if self.panel is not None else 0
        return x0, 0, w - x0, h

    @property
    def view_size(self) -> tuple[int, int]:
        return self.view_rect[2:]

    def to_view(self, x: float, y: float) -> tuple[float, float]:
        """Window cursor coordinates → coordinates in the 3D view (what the camera uses)."""
        x0, y0, _, _ = self.view_rect
        return x - x0, y - y0

    def frame_all(self) -> None:
        w, h = self.view_size
        self.camera.frame_all(self.editor.scene().bounds_points(), aspect=w / h)

    # -- input --------------------------------------------------------------------------
    def _gui_wants_mouse(self) -> bool:
        return self.panel is not None and self.panel.wants_mouse()

    def _gui_wants_keyboard(self) -> bool:
        return self.panel is not None and self.panel.wants_keyboard()

    def on_mouse_button(self, window, button, action, mods) -> None:
        self._wake()
        glfw = self.glfw
        if self.panel is not None:
            self.panel.impl.mouse_button_callback(window, button, action, mods)
        # The last reported cursor position, not a fresh query: events are handled in
        # order, and synthetic events (tests, scripted input) carry no real pointer.
        x, y = self.to_view(*self._cursor)
        if action == glfw.PRESS:
            if self._gui_wants_mouse() or self._mouse["button"] is not None:
                return
            shift, ctrl = bool(mods & glfw.MOD_SHIFT), bool(mods & glfw.MOD_CONTROL)
            mode = None
            if button == glfw.MOUSE_BUTTON_LEFT:
                hit = self.editor.begin_drag(x, y, self.camera, self.view_size, shift=shift, ctrl=ctrl,
                                             scene=self._pickable_scene())
                mode = "edit" if hit is not None else "orbit"
            elif button == glfw.MOUSE_BUTTON_RIGHT:
                mode = "pan" if shift else "orbit"
            elif button == glfw.MOUSE_BUTTON_MIDDLE:
                mode = "pan"
            self._mouse.update(button=button, last=(x, y), mode=mode)
        elif action == glfw.RELEASE and button == self._mouse["button"]:
            if self._mouse["mode"] == "edit":
                self.editor.end_drag()
            self._mouse.update(button=None, mode=None)

    def on_cursor_pos(self, window, x, y) -> None:
        self._wake()
        self._cursor = (float(x), float(y))
        if self.panel is not None:
            self.panel.impl.io.add_mouse_pos_event(x, y)
        x, y = self.to_view(x, y)
        mode = self._mouse["mode"]
        lx, ly = self._mouse["last"]
        self._mouse["last"] = (x, y)
        if mode == "edit":
            self.editor.drag_to(x, y)
        elif mode == "orbit":
            self.camera.orbit(-(x - lx) * ORBIT_DEG_PER_PIXEL, (y - ly) * ORBIT_DEG_PER_PIXEL)
        elif mode == "pan":
            self.camera.pan(x - lx, y - ly, self.view_size)
        elif not self._gui_wants_mouse() and x >= 0:
            self.editor.hover(x, y, self.camera, self.view_size, scene=self._pickable_scene())

    def on_scroll(self, window, dx, dy) -> None:
        self._wake()
        if self.panel is not None:
            self.panel.impl.scroll_callback(window, dx, dy)
            if self._gui_wants_mouse():
                return
        self.camera.zoom(dy)

    def on_char(self, window, char) -> None:
        self._wake()
        if self.panel is not None:
            self.panel.impl.char_callback(window, char)

    def on_key(self, window, key, scancode, action, mods) -> None:
        self._wake()
        glfw = self.glfw
        if self.panel is not None:
            self.panel.impl.keyboard_callback(window, key, scancode, action, mods)
            if self._gui_wants_keyboard():
                return
        if action not in (glfw.PRESS, glfw.REPEAT):
            return
        action = self._keymap.get((key, bool(mods & glfw.MOD_CONTROL), bool(mods & glfw.MOD_SHIFT)))
        if action is not None:
            self.do(action)

    def on_drop(self, window, paths) -> None:
        """A rig file dropped on the window is opened (asking first about unsaved changes)."""
        self._wake()
        if not paths or self.panel is None:
            return
        self.panel.file_path = str(paths[0])
        self.do("open")

    def on_close(self, window) -> None:
        """Closing with unsaved changes asks first (in the panel)."""
        if self.editor.dirty and self.panel is not None and not self.should_quit:
            self.glfw.set_window_should_close(self.window, False)
            self.panel.ask_quit()
        else:
            self.should_quit = True

    # -- actions (buttons and shortcuts) ----------------------------------------------
    def do(self, action: str) -> None:
        """Run the named action (see :class:`~puppet.viewer.actions.Actions`); user errors go to the status line."""
        self.actions.run(action)

    def request_close(self) -> None:
        """Close as the window's close button does (asking first about unsaved changes)."""
        self.glfw.set_window_should_close(self.window, True)
        self.on_close(self.window)

    # -- frames -------------------------------------------------------------------------
    def frame(self, dt: float | None = None, target=None) -> None:
        """Advance ``dt`` seconds (default: real time), draw, and show the frame.

        ``target`` (a moderngl framebuffer) draws there instead of the screen and does
        not swap (used by :meth:`capture`).
        """
        glfw = self.glfw
        glfw.make_context_current(self.window)
        now = glfw.get_time()
        if dt is None:
            dt = min(now - self._time, 0.25)
        self._time = now
        self._background(self.editor.take_view)
        self.editor.update(dt)
        for hook in self.on_frame:
            hook(dt)
        title = self._title()
        if title != self._shown_title:
            glfw.set_window_title(self.window, title)
            self._shown_title = title
        fb = target if target is not None else self.ctx.screen
        # The view's rectangle in framebuffer pixels (HiDPI: framebuffer ≠ window size).
        fw, fh = fb.size if target is not None else self.framebuffer_size
        ww, wh = self.size
        sx, sy = fw / ww, fh / wh
        vx, vy, vw, vh = self.view_rect
        draw_fb = self._multisampled((fw, fh)) if self.samples > 1 else fb
        draw_fb.use()
        scene = self.editor.scene()
        self._scene = (self._state_key(), scene)
        self.renderer.draw(scene, self.camera, (round(vw * sx), round(vh * sy)),
                           offset=(round(vx * sx), round((wh - vy - vh) * sy)))
        if draw_fb is not fb:
            self.ctx.copy_framebuffer(fb, draw_fb)
            fb.use()
        if self.panel is not None:
            self.panel.draw()
        if target is None:
            glfw.swap_buffers(self.window)
        spent = glfw.get_time() - now
        # Smoothed, so the panel's number is readable (and not one slow first frame).
        self.frame_time = spent if self.frame_time == 0 else 0.8 * self.frame_time + 0.2 * spent

    def _background(self, view) -> None:
        """Evaluate ``view`` (an editor's :class:`~puppet.viewer.take_view.TakeView`) off this thread.

        A whole take is 72,000 poses for 10 minutes at 120 Hz, more than a frame's time to
        evaluate: in the frame, dragging a key would drop the window to a few frames a
        second. The view's thread wakes the event loop when a result is ready.
        """
        if not view.background:
            view.start(on_result=self.glfw.post_empty_event)
            self._take_views.append(view)

    def _state_key(self) -> tuple:
        # Poses are replaced, never changed in place, so identity tells a new pose.
        ed = self.editor
        return (ed.rig, ed.rig.revision, ed.handle.tobytes(), ed.pose, ed.handles().tobytes(),
                int(ed.mask_editing), hash(ed._file_state()))

    def _pickable_scene(self):
        """The scene last drawn, if the editor has not changed since (what the user sees)."""
        cached = self._scene
        if cached is not None and all(a is b or (type(a) in (int, bytes) and a == b)
                                      for a, b in zip(cached[0], self._state_key())):
            return cached[1]
        return None

    def _title(self) -> str:
        ed = self.editor
        star = " *" if ed.dirty else ""
        if self._fixed_title:
            return self._fixed_title + star
        name = ed.path.name if ed.path else (ed.rig.name or ed.rig.skeleton.name or "new rig")
        return f"puppet — {name}{star}"

    def _multisampled(self, size):
        """The multisampled framebuffer the 3D view is drawn into, resized with the window."""
        if self._msaa is None or self._msaa[0] != size:
            if self._msaa is not None:
                for obj in self._msaa[1:]:
                    obj.release()
            color = self.ctx.renderbuffer(size, 4, samples=self.samples)
            depth = self.ctx.depth_renderbuffer(size, samples=self.samples)
            self._msaa = (size, self.ctx.framebuffer([color], depth), color, depth)
        return self._msaa[1]

    def capture(self) -> np.ndarray:
        """Draw one frame (scene and panel) off screen and return it, ``(H, W, 3) uint8``."""
        w, h = self.framebuffer_size
        fbo = self.ctx.simple_framebuffer((w, h), components=4)  # same format as the MSAA buffer it resolves
        try:
            self.frame(0.0, target=fbo)
            data = fbo.read(components=3, alignment=1)
        finally:
            fbo.release()
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def _wake(self) -> None:
        # A few frames after any event: imgui settles hover and focus one frame late.
        self._pending_frames = 3

    @property
    def animating(self) -> bool:
        """Something moves without input: playback, recording or a handle source."""
        ed = self.editor
        return ed.handle_source is not None or ed.playback.state in ("playing", "recording")

    def run(self) -> int:
        """The main loop; returns 0 when the window closed.

        While nothing moves it sleeps in ``glfw.wait_events`` instead of redrawing at
        the display rate (a software renderer would otherwise keep a core busy).
        """
        glfw = self.glfw
        self._wake()
        while not self.should_quit:
            if self.animating or self._pending_frames > 0:
                glfw.poll_events()
            else:
                glfw.wait_events_timeout(0.5)  # the take view's thread wakes it with a result
            if glfw.window_should_close(self.window):
                self.on_close(self.window)
                if not self.should_quit:
                    self._wake()
                    continue
                break
            if self.editor.take_view.ready:
                self._wake()  # show the whole take's new evaluation (and settle imgui after it)
            if self.animating or self._pending_frames > 0:
                self._pending_frames = max(self._pending_frames - 1, 0)
                self.frame()
        return 0

    def close(self) -> None:
        glfw = self.glfw
        for view in self._take_views:
            view.close()  # joins the thread: an evaluation running ends at its next stage
        self._take_views = []
        if self.panel is not None:
            self.panel.shutdown()
            self.panel = None
        self.renderer.release()
        if self._msaa is not None:
            for obj in self._msaa[1:]:
                obj.release()
            self._msaa = None
        if self.window is not None:
            glfw.destroy_window(self.window)
            self.window = None


def run(rig, path=None, size=(1280, 720), samples: int | None = None, send=None) -> int:
    """Open the window for ``rig`` (from file ``path`` or a built-in) and run until closed.

    ``send``: the panel's Send toggle (:class:`puppet.stream.control.SendControl`), or None.
    """
    editor = Editor(rig, path)
    editor.send = send
    window = ViewerWindow(editor, size=size, samples=samples)
    try:
        return window.run()
    finally:
        window.close()
        window.glfw.terminate()
