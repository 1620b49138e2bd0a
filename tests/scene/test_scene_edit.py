"""puppet edit SCENE: every character shown, one selected; the handle, keys and posing act on it in its own
frame; saving writes the scene and each edited rig (the editing model without a window, then the real window
under Xvfb)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from puppet.scene import Scene
from puppet.viewer.camera import Camera
from puppet.viewer.scene_editor import SceneEditor

SIZE = (860, 540)


def _camera(se):
    return Camera().frame_all(se.bounds_points(), aspect=SIZE[0] / SIZE[1])


def test_dragging_a_character_s_handle_follows_the_cursor_in_the_world(duet):
    se = SceneEditor(Scene.load(duet))
    se.select("bob")
    ed, bob = se.editor, se.scene.actor("bob")
    cam = _camera(se)
    h0 = ed.handle.copy()
    start = cam.project(bob.world_handle(h0), SIZE)
    hit = ed.begin_drag(*start, cam, SIZE)
    assert hit is not None and hit.kind == "handle"
    # the grabbed point (in bob's frame) is under the cursor, seen by the world camera
    np.testing.assert_allclose(cam.project(bob.world_handle(hit.point), SIZE), start, atol=1e-6)
    end = start + [40.0, -25.0]
    ed.drag_to(*end)
    ed.end_drag()
    # the handle moved with the grabbed point, which stays under the cursor; bob's pose followed it
    np.testing.assert_allclose(cam.project(bob.world_handle(hit.point + ed.handle - h0), SIZE), end, atol=1e-6)
    np.testing.assert_allclose(ed.pose.rotations, bob.main.pose_at(ed.handle).rotations, atol=1e-12)
    # alice did not move
    alice = se.editors[0]
    np.testing.assert_allclose(alice.handle, se.scene.actor("alice").main.keys[0].position)


def test_a_key_set_on_the_selected_character_goes_into_its_rig_in_its_frame(duet):
    se = SceneEditor(Scene.load(duet))
    ed = se.select(1)
    n = len(ed.rig)
    ed.move_handle([0.1, 1.1, 0.5])
    ed.set_key()
    assert len(se.scene.actor("bob").main) == n + 1 and len(se.scene.actor("alice").main) == n
    assert se.dirty and ed.rig_dirty and not se.editors[0].rig_dirty
    np.testing.assert_allclose(se.scene.actor("bob").main.keys[-1].position, [0.1, 1.1, 0.5])


def test_clicking_a_character_picks_it(duet):
    se = SceneEditor(Scene.load(duet))
    cam = _camera(se)
    for name in ("bob", "alice"):
        actor = se.scene.actor(name)
        sk = actor.main.skeleton
        chest = sk.world(actor.pose_at(se.editors[se.scene.index(name)].handle))[sk.index("chest"), :3, 3]
        assert se.pick(*cam.project(chest, SIZE), cam, SIZE) == se.scene.index(name)
    assert se.pick(2.0, 2.0, cam, SIZE) is None  # the sky


def test_posing_a_part_turns_that_joint_in_the_character_s_frame(duet):
    se = SceneEditor(Scene.load(duet))
    ed = se.select("bob")
    bob = se.scene.actor("bob")
    cam = _camera(se)
    sk = bob.main.skeleton
    j = sk.index("l_elbow")
    worlds = sk.world(bob.pose_at(ed.handle))
    grab = (worlds[j, :3, 3] + worlds[sk.index("l_wrist"), :3, 3]) / 2
    px = cam.project(grab, SIZE)
    hit = ed.begin_drag(*px, cam, SIZE)
    assert hit is not None and hit.kind == "part" and hit.index in (j, sk.index("l_wrist"))
    before = ed.pose.rotations[hit.index].copy()
    ed.drag_to(*(px + [0, -30]))
    ed.end_drag()
    assert ed.posed and np.abs(ed.pose.rotations[hit.index] - before).max() > 0.05


def test_save_writes_the_scene_and_each_edited_rig(duet, tmp_path):
    se = SceneEditor(Scene.load(duet))
    bob_file = tmp_path / "rigs" / "bob.rig.json"
    se.select("bob").delete_key(0)
    se.select("alice").delete_key(0)
    path = se.editor.save()
    assert path == duet and not se.dirty
    assert "saved" in se.editor.status and "bob.rig.json" in se.editor.status
    again = Scene.load(duet)
    assert len(again.actor("bob").main) == 5 and len(again.actor("alice").main) == 5
    assert again.actor("alice").path == tmp_path / "alice.rig.json"  # the built-in rig saved beside the scene
    assert json.loads(bob_file.read_text())["format"] == "puppet-rig"
    with pytest.raises(Exception, match="saves as a .scene.json"):
        se.editor.save(tmp_path / "x.json")


# -- the real window --------------------------------------------------------------------------------
@pytest.mark.xvfb
def test_window_shows_every_character_and_selects_by_click_key_and_list(duet, xdisplay):
    import glfw

    from puppet.viewer.scene_window import SceneWindow

    se = SceneEditor(Scene.load(duet))
    win = SceneWindow(se, size=SIZE, samples=0, visible=False)
    try:
        win.frame(1 / 60)
        image = win.capture()
        x0, y0, _, _ = win.view_rect
        chests = {}
        for name in se.names:
            actor = se.scene.actor(name)
            sk = actor.main.skeleton
            chests[name] = sk.world(actor.pose_at(se.editors[se.scene.index(name)].handle))[sk.index("chest"), :3, 3]
            x, y = win.camera.project(chests[name], win.view_size)
            px = image[int(round(y + y0)), int(round(x + x0))].astype(int)
            assert np.abs(px - [212, 219, 230]).max() > 40, (name, px)  # a character there, not the sky
        assert win.editor is se.editors[0] and "[alice]" in win._title()
        # a click on bob selects him
        bx, by = win.camera.project(chests["bob"], win.view_size)
        win.on_cursor_pos(win.window, bx + x0, by + y0)
        win.on_mouse_button(win.window, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
        win.on_mouse_button(win.window, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
        win.frame(1 / 60)
        assert win.editor is se.editors[1] and se.selected == 1 and "[bob]" in win._title()
        # C and Shift+C cycle
        win.on_key(win.window, glfw.KEY_C, 0, glfw.PRESS, 0)
        assert win.editor is se.editors[0]
        win.on_key(win.window, glfw.KEY_C, 0, glfw.PRESS, glfw.MOD_SHIFT)
        assert win.editor is se.editors[1]
        # the panel's character list is there, and S sets a key on the selected one
        win.frame(1 / 60)
        assert "character alice" in win.panel.rects and "character bob" in win.panel.rects
        n = len(se.scene.actor("bob").main)
        win.editor.move_handle([0.05, 1.05, 0.45])
        win.on_key(win.window, glfw.KEY_S, 0, glfw.PRESS, 0)
        assert len(se.scene.actor("bob").main) == n + 1 and "*" in win._title()
        win.on_key(win.window, glfw.KEY_S, 0, glfw.PRESS, glfw.MOD_CONTROL)
        win.frame(1 / 60)
        assert not se.dirty and len(Scene.load(duet).actor("bob").main) == n + 1
        # F1 lists the scene window's own keys after the shortcut table.
        win.on_key(win.window, glfw.KEY_F1, 0, glfw.PRESS, 0)
        win.frame(1 / 60)
        assert win.show_help and "C / Shift+C" in win.panel.help_shown and "Ctrl+Q" in win.panel.help_shown
        assert win.ctx.error == "GL_NO_ERROR"
    finally:
        win.close()
