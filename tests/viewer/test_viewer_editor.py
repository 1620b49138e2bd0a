"""The editing model without OpenGL: picking, drags, keys, undo, playback, files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from puppet import characters, rigs
from puppet.engine.rig import Rig
from puppet.engine.rotation import from_axis_angle
from puppet.errors import PuppetError
from puppet.viewer import picking
from puppet.viewer.camera import Camera
from puppet.viewer.editor import Editor
from puppet.viewer.handle_source import HandleSource
from puppet.viewer.playback import PathRecorder
from puppet.viewer.scene import SHADOW_HEIGHT

SIZE = (800, 600)


@pytest.fixture
def camera():
    return Camera(target=np.array([0.0, 1.0, 0.0]), distance=3.0, yaw=20.0, pitch=10.0)


@pytest.fixture
def editor():
    return Editor(rigs.load("wave"))


def empty_editor(handle=(0.4, 1.2, 0.4)):
    return Editor(Rig(characters.load("humanoid")), handle=handle)


def drag(ed, camera, start, end, steps=5, **mods):
    hit = ed.begin_drag(*start, camera, SIZE, **mods)
    for s in np.linspace(0, 1, steps + 1)[1:]:
        ed.drag_to(*(np.asarray(start) + s * (np.asarray(end) - np.asarray(start))))
    kind = ed.end_drag()
    return hit, kind


def test_handle_drag_moves_in_screen_plane_by_the_cursor_motion(editor, camera):
    h0 = editor.handle.copy()
    start = camera.project(h0, SIZE)
    end = start + np.array([60.0, -35.0])
    hit, kind = drag(editor, camera, start, end)
    assert hit.kind == "handle" and kind == "handle"
    # The handle stays in the plane through it parallel to the screen ...
    assert np.dot(editor.handle - h0, camera.forward) == pytest.approx(0.0, abs=1e-9)
    # ... and lands under the cursor (the grab offset is kept, and grabbing happened
    # at the ball's front surface, so compare the displacement with the plane's).
    o, d = camera.ray(*end, SIZE)
    expected = picking.on_plane(o, d, picking.screen_plane(camera, hit.point)) - hit.point
    np.testing.assert_allclose(editor.handle - h0, expected, atol=1e-9)
    # The displacement equals pixels × metres-per-pixel at the grabbed depth.
    depth = np.dot(hit.point - camera.eye, camera.forward)
    per_px = 2 * depth * np.tan(np.radians(camera.fov) / 2) / SIZE[1]
    right, up, _ = camera.basis()
    np.testing.assert_allclose(editor.handle - h0, (60 * right + 35 * up) * per_px, atol=1e-9)
    assert editor.pose.allclose(editor.rig.pose_at(editor.handle))


def test_shadow_drag_keeps_the_height(editor, camera):
    h0 = editor.handle.copy()
    shadow = np.array([h0[0], SHADOW_HEIGHT, h0[2]])
    start = camera.project(shadow, SIZE)
    hit, kind = drag(editor, camera, start, start + [-50.0, 30.0])
    assert hit.kind == "shadow" and kind == "shadow"
    assert editor.handle[1] == h0[1]
    assert np.linalg.norm(editor.handle[[0, 2]] - h0[[0, 2]]) > 0.05
    # The shadow is now under the cursor.
    np.testing.assert_allclose(
        camera.project([editor.handle[0], SHADOW_HEIGHT, editor.handle[2]], SIZE),
        start + [-50.0, 30.0], atol=1.0,
    )


def test_part_drag_rotates_only_its_joint_about_the_pivot(camera):
    ed = empty_editor(handle=(0.6, 1.9, 0.6))
    sk = ed.skeleton
    j = sk.index("l_elbow")
    worlds = sk.world(ed.pose)
    grab = worlds[j] @ np.array([0.0, -0.2, 0.0, 1.0])  # on the forearm, below the elbow
    start = camera.project(grab[:3], SIZE)
    end = start + np.array([45.0, -20.0])
    hit, kind = drag(ed, camera, start, end)
    assert hit.kind == "part" and hit.index == j and kind == "rotate"
    rest = sk.rest_pose()
    changed = [i for i in range(len(sk)) if not np.allclose(ed.pose.rotations[i], rest.rotations[i])]
    assert changed == [j]
    np.testing.assert_allclose(ed.pose.rotations[j] @ ed.pose.rotations[j].T, np.eye(3), atol=1e-9)
    # The elbow did not move, and the grabbed point now lies on the line from the pivot
    # towards where the cursor ray meets the drag plane.
    new = sk.world(ed.pose)
    np.testing.assert_allclose(new[j, :3, 3], worlds[j, :3, 3], atol=1e-12)
    moved = new[j] @ np.linalg.inv(worlds[j]) @ np.append(hit.point, 1.0)
    o, d = camera.ray(*end, SIZE)
    q = picking.on_plane(o, d, picking.screen_plane(camera, hit.point))
    a, b = moved[:3] - new[j, :3, 3], q - new[j, :3, 3]
    assert np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b) == pytest.approx(1.0, abs=1e-9)
    assert ed.posed and ed.selected_joint == j
    # One drag, one undo step.
    assert ed.undo()
    assert ed.pose.allclose(rest)
    assert ed.redo()
    assert not ed.pose.allclose(rest)


def test_ctrl_drag_spins_a_part_about_its_axis(camera):
    ed = empty_editor()
    sk = ed.skeleton
    j = sk.index("l_knee")
    p = sk.world(ed.pose)[j] @ np.array([0.0, -0.2, 0.0, 1.0])
    start = camera.project(p[:3], SIZE)
    hit, kind = drag(ed, camera, start, start + [50.0, 0.0], ctrl=True)
    assert hit.index == j and kind == "spin"
    r = ed.pose.rotations[j]
    # The knee's part hangs along -Y: spinning about it keeps +Y fixed.
    np.testing.assert_allclose(r @ [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], atol=1e-9)
    assert np.degrees(np.arccos((np.trace(r) - 1) / 2)) == pytest.approx(np.degrees(0.5), abs=1e-6)


def test_shift_drag_on_a_part_moves_the_root(camera):
    ed = empty_editor()
    root0 = ed.pose.root.copy()
    p = ed.skeleton.world(ed.pose)[ed.skeleton.index("chest")] @ np.array([0.0, 0.12, 0.0, 1.0])
    start = camera.project(p[:3], SIZE)
    hit, kind = drag(ed, camera, start, start + [30.0, 0.0], shift=True)
    assert kind == "root"
    right = camera.basis()[0]
    delta = ed.pose.root - root0
    assert np.dot(delta, right) > 0.02 and np.dot(delta, camera.forward) == pytest.approx(0, abs=1e-9)
    np.testing.assert_allclose(ed.pose.rotations, ed.skeleton.rest_pose().rotations)


def test_set_adds_a_key_with_the_current_pose_and_replaces_at_the_same_spot():
    ed = empty_editor()
    rot = from_axis_angle([0.0, 0.0, 1.0], 1.2)
    ed.set_joint_rotation(ed.skeleton.index("l_shoulder"), rot)
    pose = ed.pose.copy()
    i = ed.set_key()
    assert len(ed.rig) == 1 and i == 0
    assert ed.rig.keys[0].pose.allclose(pose)
    np.testing.assert_allclose(ed.rig.keys[0].position, ed.handle)
    assert ed.dirty
    ed.set_joint_rotation(ed.skeleton.index("l_shoulder"), np.eye(3))
    assert ed.set_key() == 0 and len(ed.rig) == 1
    assert ed.rig.keys[0].pose.allclose(ed.skeleton.rest_pose())
    ed.undo()
    assert ed.rig.keys[0].pose.allclose(pose)


def test_delete_move_and_jump_to_keys(editor, camera):
    n = len(editor.rig)
    key = editor.rig.keys[2]
    start = camera.project(key.position, SIZE)
    editor.move_handle(editor.rig.keys[0].position + [0.0, -0.4, 0.0])  # out of the way
    hit, kind = drag(editor, camera, start, start + [0.0, -40.0])
    assert hit.kind == "key" and hit.index == 2 and kind == "key"
    moved = editor.rig.keys[2].position
    assert moved[1] > key.position[1] + 0.05
    assert np.dot(moved - key.position, camera.forward) == pytest.approx(0.0, abs=1e-9)
    assert editor.selected_key == 2
    assert editor.jump_to_key()
    np.testing.assert_allclose(editor.handle, moved)
    assert editor.pose.allclose(editor.rig.keys[2].pose)
    assert editor.delete_key()
    assert len(editor.rig) == n - 1 and editor.selected_key is None
    assert not editor.delete_key()  # nothing selected: refused with a message
    assert "select a key" in editor.status
    editor.undo()
    assert len(editor.rig) == n


def test_handle_drag_after_posing_is_undoable(editor, camera):
    j = editor.skeleton.index("head")
    editor.set_joint_rotation(j, from_axis_angle([0, 1, 0], 0.7))
    posed = editor.pose.copy()
    start = camera.project(editor.handle, SIZE)
    drag(editor, camera, start, start + [30.0, 0.0])
    assert not editor.pose.allclose(posed)
    editor.undo()
    assert editor.pose.allclose(posed)


def test_reset_joint_and_pose(editor):
    editor.selected_joint = editor.skeleton.index("l_elbow")
    editor.set_joint_rotation(editor.selected_joint, from_axis_angle([1, 0, 0], 0.5))
    assert editor.reset_joint()
    np.testing.assert_allclose(editor.pose.rotations[editor.selected_joint], np.eye(3))
    editor.reset_pose()
    assert editor.pose.allclose(editor.skeleton.rest_pose())


def test_settings_refit_and_undo(editor):
    p0 = editor.pose.copy()
    editor.move_handle(editor.handle + [0.3, -0.2, 0.1])
    linear = editor.pose.copy()
    editor.set_setting("kernel", "cubic")
    assert editor.rig.kernel == "cubic" and not editor.pose.allclose(linear)
    editor.undo()
    assert editor.rig.kernel == "linear" and editor.pose.allclose(linear)
    with pytest.raises(PuppetError, match="kernel"):
        editor.set_setting("kernel", "quintic")
    assert editor.rig.kernel == "linear"
    del p0


def test_click_without_motion_selects_but_changes_nothing(editor, camera):
    key = editor.rig.keys[1]
    editor.move_handle(key.position + [0.0, -0.5, 0.0])
    before = editor.rig.keys
    hit, kind = drag(editor, camera, camera.project(key.position, SIZE), camera.project(key.position, SIZE))
    assert kind == "click" and editor.selected_key == 1
    assert all(np.array_equal(a.position, b.position) for a, b in zip(before, editor.rig.keys))
    assert not editor.can_undo


def test_path_recorder_records_plays_loops_and_seeks():
    rec = PathRecorder()
    with pytest.raises(PuppetError, match="Record"):
        rec.play()
    rec.record()
    for i in range(11):
        rec.update(0.1, np.array([i * 0.1, 1.0, 0.0]))
    rec.stop()
    assert rec.duration == pytest.approx(1.0)
    assert rec.path.shape == (11, 3)
    rec.play()
    np.testing.assert_allclose(rec.update(0.25, None), [0.25, 1.0, 0.0])
    rec.pause()
    np.testing.assert_allclose(rec.update(0.5, None), [0.25, 1.0, 0.0])  # paused: holds
    rec.play()
    np.testing.assert_allclose(rec.update(0.85, None), [0.1, 1.0, 0.0], atol=1e-12)  # looped
    rec.loop = False
    rec.seek(0.9)
    out = rec.update(0.5, None)
    np.testing.assert_allclose(out, [1.0, 1.0, 0.0])
    assert rec.state == "paused"
    rec.speed = 2.0
    rec.seek(0.0)
    rec.play()
    np.testing.assert_allclose(rec.update(0.2, None), [0.4, 1.0, 0.0])


def test_a_long_recorded_path_grows_in_place_and_a_path_handed_out_never_changes():
    rec = PathRecorder()
    rec.record()
    for i in range(3000):  # past the first buffers' size, so they grow twice
        rec.update(0.01, np.array([i * 1e-3, 1.0, -i * 1e-3]))
        if i == 10:
            early, early_times = rec.path, rec.times
    assert rec.path.shape == (3000, 3) and rec.times.shape == (3000,)
    np.testing.assert_array_equal(rec.path[:, 0], np.arange(3000) * 1e-3)
    np.testing.assert_array_equal(rec.path[:, 2], -np.arange(3000) * 1e-3)
    np.testing.assert_allclose(rec.times, np.arange(3000) * 0.01, atol=1e-9)
    assert rec.duration == pytest.approx(29.99)
    with pytest.raises(ValueError):
        rec.path[0, 0] = 5.0  # read-only: every frame shares it
    rec.stop()
    rec.record()  # a new recording starts from nothing, and leaves the old path as it was
    rec.update(0.01, np.array([9.0, 9.0, 9.0]))
    assert rec.path.shape == (1, 3) and rec.duration == 0.0
    assert early.shape == (11, 3) and early_times.shape == (11,)
    np.testing.assert_array_equal(early[:, 0], np.arange(11) * 1e-3)


def test_editor_playback_moves_the_handle_and_the_pose(editor):
    start = editor.handle.copy()
    editor.playback.record()
    for k in range(5):
        editor.move_handle(start + [0.05 * k, 0.0, 0.0])
        editor.update(0.1)
    editor.playback.stop()
    editor.move_handle(start + [0.0, -0.3, 0.0])
    editor.playback.play()
    editor.update(0.2)
    np.testing.assert_allclose(editor.handle, start + [0.1, 0.0, 0.0], atol=1e-12)
    assert editor.pose.allclose(editor.rig.pose_at(editor.handle))
    assert editor.scene().path.shape == (5, 3)


def test_handle_source_is_polled_each_frame(editor):
    positions = iter([np.array([0.1, 1.3, 0.3]), None, np.array([0.2, 1.4, 0.3])])
    editor.handle_source = lambda: next(positions)
    editor.update(1 / 60)
    np.testing.assert_allclose(editor.handle, [0.1, 1.3, 0.3])
    editor.update(1 / 60)
    np.testing.assert_allclose(editor.handle, [0.1, 1.3, 0.3])  # None: left alone
    editor.update(1 / 60)
    np.testing.assert_allclose(editor.handle, [0.2, 1.4, 0.3])
    assert editor.pose.allclose(editor.rig.pose_at(editor.handle))

    class Device(HandleSource):
        status = "SpaceMouse: connected"

        def poll(self):
            return None

    editor.handle_source = Device()
    assert editor.device_status == "SpaceMouse: connected"
    with pytest.raises(TypeError):
        editor.handle_source = 42


def test_save_then_open_round_trips_and_bad_files_change_nothing(editor, tmp_path):
    with pytest.raises(PuppetError, match="path"):
        editor.save()  # built-in rig: no file yet
    editor.set_key()
    assert editor.dirty
    out = editor.save(tmp_path / "mine")
    assert out.name == "mine.json" and not editor.dirty
    saved = out.read_text()
    editor.move_handle([0.0, 0.5, 0.9])
    editor.set_key()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "puppet-rig", "version": 1, "character": "humanoid",
                               "keys": [{"position": [0, 1]}]}))
    n = len(editor.rig)
    with pytest.raises(PuppetError, match="bad.json"):
        editor.open(bad)
    assert len(editor.rig) == n and editor.path == out and editor.dirty
    assert out.read_text() == saved
    editor.open(out)
    assert len(editor.rig) == n - 1 and not editor.dirty and editor.path == out


def test_ray_primitives_agree_with_geometry():
    o, d = np.array([0.0, 0.0, 5.0]), np.array([0.0, 0.0, -1.0])
    assert picking.ray_spheres(o, d, [[0, 0, 0], [3, 0, 0]], [1.0, 1.0])[0] == pytest.approx(4.0)
    assert np.isinf(picking.ray_spheres(o, d, [[3, 0, 0]], 1.0)[0])
    assert picking.ray_box(o, d, np.zeros(3), (2, 2, 2)) == pytest.approx(4.0)
    assert np.isinf(picking.ray_box(o, d, np.array([2.0, 0, 0]), (1, 1, 1)))
    # A capsule along X: hits the cylinder side, then a cap from the end.
    assert picking.ray_capsule(o, d, [-1, 0, 0], [1, 0, 0], 0.5) == pytest.approx(4.5)
    hit = picking.ray_capsule(np.array([3.0, 0, 0]), np.array([-1.0, 0, 0]), [-1, 0, 0], [1, 0, 0], 0.5)
    assert hit == pytest.approx(1.5)
    assert np.isinf(picking.ray_capsule(o, d, [-1, 2, 0], [1, 2, 0], 0.5))
    assert picking.ray_plane(o, d, np.zeros(3), np.array([0, 0, 1.0])) == pytest.approx(5.0)
    assert np.isinf(picking.ray_plane(o, -d, np.zeros(3), np.array([0, 0, 1.0])))


def test_camera_rays_project_back_to_their_pixels(camera):
    for px in ([0.0, 0.0], [400.0, 300.0], [799.0, 12.0]):
        o, d = camera.ray(*px, SIZE)
        np.testing.assert_allclose(camera.project(o + 2.5 * d, SIZE), px, atol=1e-6)
    np.testing.assert_allclose(camera.project(camera.target, SIZE), [400, 300], atol=1e-9)


def test_camera_parse_and_frame_all():
    cam = Camera.parse("yaw=30, pitch=-10,distance=5,target=0,1.2,0.5,fov=50")
    assert (cam.yaw, cam.pitch, cam.distance, cam.fov) == (30, -10, 5, 50)
    np.testing.assert_allclose(cam.target, [0, 1.2, 0.5])
    assert Camera.parse(cam.to_string()).to_string() == cam.to_string()
    for bad in ("yaw", "zoom=3", "target=1,2", "distance=-1", "pitch=abc"):
        with pytest.raises(PuppetError, match="--camera"):
            Camera.parse(bad)
    pts = np.array([[-1.0, 0, 0], [1.0, 2.0, 0.5]])
    cam = Camera().frame_all(pts, aspect=16 / 9)
    px = cam.project(pts, (1600, 900))
    assert np.all((px >= 0) & (px <= [1600, 900]))


def test_edit_command_opens_builtins_files_and_new_rigs(tmp_path):
    from puppet.cli.viewer import open_for_edit

    rig, path = open_for_edit(None, "lamp")
    assert len(rig) == 0 and path is None and rig.skeleton.name == "lamp"
    rig, path = open_for_edit("wave", "humanoid")
    assert len(rig) == 6 and path is None
    new = tmp_path / "new.json"
    rig, path = open_for_edit(str(new), "humanoid")
    assert len(rig) == 0 and path == new and not new.exists()  # created on Save only
    ed = Editor(rig, path)
    ed.set_key()
    ed.save()
    rig, path = open_for_edit(str(new), "lamp")
    assert len(rig) == 1 and rig.skeleton.name == "humanoid"
    with pytest.raises(PuppetError, match="does not exist"):
        open_for_edit(str(tmp_path / "no" / "x.json"), "humanoid")
    with pytest.raises(PuppetError, match="nosuch"):
        open_for_edit("nosuch", "humanoid")


def test_ik_effector_pulls_onto_the_handle():
    ed = Editor(rigs.load("wave"))
    target = ed.rig.keys[0].position + np.array([0.05, -0.05, 0.05])
    ed.move_handle(target)
    ed.set_ik("l_wrist")
    assert ed.rig.ik.effector == "l_wrist"
    wrist = ed.skeleton.positions(ed.pose)[ed.skeleton.index("l_wrist")]
    free = Editor(rigs.load("wave"), handle=target)
    free_wrist = free.skeleton.positions(free.pose)[free.skeleton.index("l_wrist")]
    assert np.linalg.norm(wrist - target) < np.linalg.norm(free_wrist - target)
    with pytest.raises(PuppetError, match="IK"):
        ed.set_ik("tail")
    ed.set_ik(None)
    assert ed.rig.ik is None and "IK off" in ed.status


def test_ik_chain_can_be_chosen():
    ed = Editor(rigs.load("wave"))
    ed.set_ik("l_wrist")
    assert ed.rig.ik.chain == ("l_shoulder", "l_elbow")
    ed.set_ik("l_wrist", ["spine", "chest", "l_shoulder", "l_elbow"])
    assert ed.rig.ik.chain == ("spine", "chest", "l_shoulder", "l_elbow")
    with pytest.raises(PuppetError, match="IK"):
        ed.set_ik("l_wrist", ["r_shoulder"])
