"""The whole take re-evaluated as keys move: ghosts along the path and joint-angle curves.

Headless parts (the view, the editor) run anywhere; the ghosts are drawn through the
real renderer (Mesa's EGL), and the panel's curves in the real window under Xvfb.
"""

from __future__ import annotations

import numpy as np
import pytest

from puppet import rigs, rotation
from puppet.viewer import take_view
from puppet.viewer.editor import Editor
from puppet.viewer.take_view import TakeView, bone_segments, curve_points, ghost_frames


@pytest.fixture
def path():
    t = np.linspace(0, 1, 240)[:, None]
    return np.hstack([0.35 * np.sin(2 * np.pi * t), 1.3 + 0.15 * np.cos(2 * np.pi * t), 0.4 + 0 * t])


def test_the_view_is_the_rig_evaluated_along_the_whole_path(wave, path):
    view = TakeView(ghosts=5)
    assert view.update(wave, path)
    poses = wave.poses_at(path).exact_rotations()
    np.testing.assert_array_equal(view.angles, np.degrees(rotation.angle_of(poses.rotations)))
    np.testing.assert_array_equal(view.frames, [0, 60, 120, 179, 239])
    # The same poses, bit for bit, as evaluating just those frames (lanes are independent),
    # drawn as the viewer draws the character (exact rotations).
    shown = wave.poses_at(path[view.frames]).exact_rotations()
    np.testing.assert_array_equal(view.ghosts, wave.skeleton.world(shown))
    assert view.samples == len(path) and view.seconds > 0


def test_it_re_evaluates_only_when_the_rig_or_the_path_changes(wave, path):
    view = TakeView()
    assert view.update(wave, path)
    assert not view.update(wave, path)
    old = view.angles.copy()
    wave.move_key(1, wave.keys[1].position + [0.0, 0.0, 0.3])
    assert view.update(wave, path)
    assert np.abs(view.angles - old).max() > 1.0
    assert not view.update(wave, path)
    assert view.update(wave, path[:-1])
    assert view.evaluations == 3


def test_holding_keeps_the_curves_from_before_the_drag(wave, path):
    view = TakeView()
    view.update(wave, path)
    start = view.angles
    view.update(wave, path, holding=True)
    wave.move_key(1, wave.keys[1].position + [0.0, 0.0, 0.3])
    view.update(wave, path, holding=True)
    assert view.before is start
    assert np.abs(view.angles - view.before).max() > 1.0
    view.update(wave, path, holding=False)
    assert view.before is None


def test_redraws_into_the_same_arrays_equal_fresh_views_and_leave_earlier_results_alone(wave, path):
    view = TakeView()
    shown = []
    for dz in (0.0, 0.3, -0.2, 0.3):  # back to an earlier state too
        wave.move_key(1, wave.keys[1].position + [0.0, 0.0, dz])
        assert view.update(wave, path)
        fresh = TakeView()
        fresh.update(wave, path)
        np.testing.assert_array_equal(view.angles, fresh.angles)
        np.testing.assert_array_equal(view.ghosts, fresh.ghosts)
        shown.append((view.angles, view.angles.copy(), view.ghosts, view.ghosts.copy()))
    # Each redraw's results are its own arrays, unchanged by the redraws after it.
    for angles, angles_then, ghosts, ghosts_then in shown:
        np.testing.assert_array_equal(angles, angles_then)
        np.testing.assert_array_equal(ghosts, ghosts_then)
    assert not any(np.shares_memory(a[0], b[0]) for i, a in enumerate(shown) for b in shown[i + 1:])
    assert np.abs(shown[1][0] - shown[0][0]).max() > 1.0
    # The whole take's poses went into the same arrays each time.
    assert view._scratch.nbytes >= len(path) * len(wave.skeleton) * 9 * 8
    view.clear()  # nothing shown: the arrays go
    assert view._scratch.nbytes == 0


def test_no_keys_or_no_path_means_nothing_to_show(path):
    from puppet import characters
    from puppet.engine.rig import Rig

    view = TakeView()
    assert not view.update(Rig(characters.load("humanoid")), path)
    assert view.ghosts is None and view.angles is None
    assert not view.update(rigs.load("wave"), path[:1])
    assert view.ghosts is None


def test_helpers():
    assert ghost_frames(0).size == 0
    np.testing.assert_array_equal(ghost_frames(3, 5), [0, 1, 2])
    worlds = np.tile(np.eye(4), (2, 3, 1, 1))
    worlds[:, :, :3, 3] = np.arange(3)[None, :, None]
    segs = bone_segments([-1, 0, 1], worlds)
    np.testing.assert_array_equal(segs.reshape(2, 2, 2, 3)[0, :, :, 0], [[0, 1], [1, 2]])
    pts = curve_points(np.array([0.0, 10.0]), 0.0, 10.0, 5.0, 20.0, 100.0, 50.0)
    assert pts == [(5.0, 70.0), (105.0, 20.0)]


def record(ed, path):
    ed.playback.record()
    for p in path:
        ed.move_handle(p)
        ed.update(1 / 60)
    ed.playback.stop()
    ed.update(0.0)


def test_the_editor_redraws_the_take_as_a_key_moves(wave, path):
    ed = Editor(wave)
    record(ed, path[::6])
    ghosts = ed.scene().ghosts
    assert ghosts is not None and ghosts.shape == (5, len(wave.skeleton), 4, 4)
    ed.move_key(1, wave.keys[1].position + [0.0, 0.0, 0.3])
    ed.update(0.0)
    assert not np.allclose(ed.scene().ghosts, ghosts)
    shown = wave.poses_at(ed.playback.path[ed.take_view.frames]).exact_rotations()
    np.testing.assert_array_equal(ed.scene().ghosts, wave.skeleton.world(shown))
    # The panel's convergence message is the handle's again, not the take's.
    wave.world_at(ed.handle)
    expected = wave.unconverged
    ed.move_key(1, wave.keys[1].position + [0.0, 0.0, 0.01])
    ed.update(0.0)
    assert wave.unconverged == expected


def test_recording_shows_no_ghosts(wave, path):
    ed = Editor(wave)
    record(ed, path[::6])
    ed.playback.record()
    ed.update(1 / 60)
    assert ed.scene().ghosts is None


def test_ghosts_are_drawn_by_the_real_renderer(wave, path):
    from puppet.viewer.renderer import OffscreenRenderer
    from puppet.viewer.scene import build_scene

    view = TakeView()
    view.update(wave, path)
    r = OffscreenRenderer((320, 240), samples=0)
    try:
        r.camera.frame_all(np.vstack([path, view.ghosts[:, :, :3, 3].reshape(-1, 3)]), aspect=320 / 240)
        handle = path[0]
        plain = r.render_scene(build_scene(wave, handle))
        ghosted = r.render_scene(build_scene(wave, handle, ghosts=view.ghosts))
    finally:
        r.release()
    blue = np.abs(ghosted.astype(int) - np.array(take_view.GHOST_COLOR) * 255).sum(axis=-1) < 40
    assert blue.sum() > 150
    assert (np.abs(plain.astype(int) - np.array(take_view.GHOST_COLOR) * 255).sum(axis=-1) < 40).sum() == 0
    assert (ghosted != plain).any(axis=-1).sum() > blue.sum() / 2


@pytest.mark.xvfb
def test_window_panel_draws_the_curves_while_a_key_is_dragged(xdisplay, path):
    import glfw

    from puppet.viewer.window import ViewerWindow

    win = ViewerWindow(Editor(rigs.load("wave")), size=(860, 540), samples=0, visible=False)
    try:
        ed = win.editor
        record(ed, path[::6])
        win.frame(1 / 60)
        assert ed.take_view.background  # the window evaluates the take on its own thread
        assert ed.take_view.settle(60.0)
        win.frame(1 / 60)
        assert "take curve" in win.panel.rects
        key = ed.rig.keys[1].position
        start = np.asarray(win.camera.project(key, win.view_size)) + win.view_rect[:2]
        win.on_cursor_pos(win.window, *start)
        win.on_mouse_button(win.window, 0, glfw.PRESS, 0)
        for s in np.linspace(0, 1, 5)[1:]:
            win.on_cursor_pos(win.window, *(start + s * np.array([60.0, -20.0])))
            win.frame(1 / 60)
        assert ed.dragging == "key"
        assert ed.take_view.before is not None
        assert ed.take_view.settle(60.0)
        win.frame(1 / 60)
        assert np.abs(ed.take_view.angles - ed.take_view.before).max() > 0.1
        # What is shown is the rig as it is now (the newest revision), not an older one.
        now = ed.rig.poses_at(ed.playback.path).exact_rotations()
        np.testing.assert_array_equal(ed.take_view.angles, np.degrees(rotation.angle_of(now.rotations)))
        win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
        win.frame(1 / 60)
        assert ed.take_view.before is None
        assert not np.allclose(ed.rig.keys[1].position, key)
    finally:
        win.close()
