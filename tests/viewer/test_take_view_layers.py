"""The whole-take view of layered rigs and layered takes: every layer along its own track.

The view must show exactly what the exporters write (one composition, the exporters'
own call), redraw when a key of any layer moves, and change only the joints the edited
layer drives.
"""

from __future__ import annotations

import numpy as np
import pytest

from puppet import rotation
from puppet.benchmarks.core import ARMS, layered_humanoid
from puppet.export import csv as csv_export
from puppet.export.frames import Frames
from puppet.layers import LayeredRig
from puppet.session.viewer import SessionPlayback
from puppet.takes import Take
from puppet.takes.layered import Track
from puppet.viewer.editor import Editor
from puppet.viewer.take_view import TakeView, take_rate

RATE = 120.0


def _layered():
    _, lr = layered_humanoid()  # body, left arm, right arm: the wave rig's keys on each
    # The arms' keys apart from the body's, so that each layer's own handle matters.
    for name in ARMS:
        rig = lr.layer(name).rig
        for i, key in enumerate(rig.keys):
            rig.move_key(i, key.position * (1.0, 1.04, 1.0))
    return lr


def _tracks(seconds=4.0):
    # Three devices: the body at 120 Hz, the left arm at 120 Hz a third of a sample later,
    # the right arm at 90 Hz with a gap.
    t1 = np.arange(int(seconds * RATE) + 1) / RATE
    t2 = t1[:-1] + 1 / (3 * RATE)
    t3 = np.arange(int(seconds * 90)) / 90.0 + 0.01
    t3 = t3[(t3 < 1.5) | (t3 > 2.0)]
    h1 = np.stack([0.3 * np.sin(1.3 * t1), 1.3 + 0.12 * np.cos(2 * t1), 0.45 + 0.05 * np.sin(t1)], axis=1)
    h2 = np.stack([0.4 + 0.1 * np.sin(3 * t2), 1.45 + 0.2 * np.sin(2.2 * t2), 0.4 + 0 * t2], axis=1)
    h3 = np.stack([-0.4 + 0.1 * np.cos(2.5 * t3), 1.4 + 0.2 * np.cos(1.7 * t3), 0.35 + 0 * t3], axis=1)
    return [Track("body", t1, h1, "station=1"), Track("left arm", t2, h2, "station=2"),
            Track("right arm", t3, h3, "station=3", gaps=[(1.5, 2.0)])]


@pytest.fixture
def take(tmp_path):
    lr = _layered()
    path = Take.from_tracks(lr, _tracks()).save(tmp_path / "three.take.jsonl")
    return Take.load(path)


def test_the_view_of_a_layered_take_is_what_bvh_and_csv_export(take, tmp_path):
    lr = take.rig
    rate = take_rate(take)  # the fastest track's (times are stored to the microsecond)
    assert rate == pytest.approx(RATE, rel=1e-3)
    view = TakeView()
    assert view.update_take(lr, take)
    frames = Frames(take, rate, lr)  # what every exporter writes (BVH, CSV, glTF)
    assert view.samples == len(frames) and view.layers == ("body", "left arm", "right arm") and view.rate == rate
    want = np.degrees(rotation.angle_of(frames.poses.rotations))
    np.testing.assert_allclose(view.angles, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(view.ghosts, frames.worlds[view.frames], rtol=0, atol=1e-9)
    # The CSV's own numbers: every joint's world position at the ghost frames.
    table = csv_export.table(frames)
    cols = csv_export.columns(lr.skeleton)
    for j, name in enumerate(lr.skeleton.joints):
        at = [cols.index(f"{name}_{a}") for a in "xyz"]
        np.testing.assert_allclose(view.ghosts[:, j, :3, 3], table[view.frames][:, at], rtol=0, atol=1e-9)
    # ... and the file written, to its six decimals.
    out = csv_export.write(take, tmp_path / "three.csv", fps=rate, rig=lr)
    data = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_allclose(view.ghosts[:, 0, :3, 3],
                               np.stack([data[f"{lr.skeleton.joints[0]}_{a}"][view.frames] for a in "xyz"], 1),
                               rtol=0, atol=2e-6)
    assert not view.update_take(lr, take)  # nothing changed: nothing re-evaluated


def test_a_key_of_one_layer_changes_only_the_joints_that_layer_drives(take):
    lr = take.rig
    view = TakeView()
    view.update_take(lr, take)
    old_angles, old_ghosts = view.angles.copy(), view.ghosts.copy()
    arm = lr.layer("left arm")
    arm.rig.move_key(2, arm.rig.keys[2].position + [0.05, 0.1, 0.0])
    assert view.update_take(lr, take, holding=True)
    sk = lr.skeleton
    driven = [sk.index(j) for j in arm.mask]
    others = [j for j in range(len(sk)) if j not in driven]
    assert np.abs(view.angles[:, driven] - old_angles[:, driven]).max() > 0.5
    np.testing.assert_array_equal(view.angles[:, others], old_angles[:, others])
    # In the world, only the arm and what hangs from it moved.
    below = _below(sk, driven)
    still = [j for j in range(len(sk)) if j not in below]
    np.testing.assert_array_equal(view.ghosts[:, still], old_ghosts[:, still])
    assert np.abs(view.ghosts[:, below] - old_ghosts[:, below]).max() > 1e-3
    # The drag began after the first evaluation: the curves from before it are kept.
    np.testing.assert_array_equal(view.before, old_angles)
    # A body key moves the body's joints and, through the root and the spine, the arms' world positions.
    body = lr.layer("body")
    body.rig.move_key(1, body.rig.keys[1].position + [0.0, 0.0, 0.2])
    assert view.update_take(lr, take)
    assert view.before is None
    now = Frames(take, take_rate(take), lr).poses
    np.testing.assert_array_equal(view.angles[:, driven], np.degrees(rotation.angle_of(now.rotations))[:, driven])


def _below(sk, joints):
    out = set(joints)
    for j, p in enumerate(sk.parents):  # parents come before their children
        if p in out:
            out.add(j)
    return sorted(out)


def test_layered_redraws_into_the_same_arrays_equal_the_exports_and_do_not_alias_earlier_ones(take):
    lr = take.rig
    view = TakeView()
    arm = lr.layer("left arm").rig
    start = arm.keys[1].position.copy()
    shown = []
    for dz in (0.0, 0.25, -0.15):
        arm.move_key(1, start + [0.0, 0.0, dz])
        assert view.update_take(lr, take)
        # The exporters' own call with fresh arrays, true rotations' angles as the view draws them.
        want = take.poses(rig=lr, fps=view.rate)
        np.testing.assert_array_equal(view.angles, np.degrees(want.exact_angles()))
        np.testing.assert_array_equal(view.ghosts, lr.skeleton.world(want[view.frames].exact_rotations()))
        shown.append((view.angles, view.angles.copy()))
    for angles, then in shown:
        np.testing.assert_array_equal(angles, then)
    assert np.abs(shown[1][0] - shown[0][0]).max() > 1.0


def test_a_rig_whose_layers_the_take_lacks_says_so(take):
    lr = _layered()
    lr.add_layer("head", ["head"])
    lr.layer("head").rig.set_key([0, 1.5, 0.4], lr.skeleton.rest_pose())
    view = TakeView()
    assert not view.update_take(lr, take)
    assert view.angles is None and view.ghosts is None
    assert "head" in view.problem and "track" in view.problem


def test_the_editor_shows_a_layered_take_and_redraws_when_any_layer_s_key_moves(take):
    lr = take.rig
    ed = Editor(lr)
    ed.playback = SessionPlayback(take=take)
    ed.update(0.0)
    view = ed.take_view
    assert view.samples == len(Frames(take, take_rate(take), lr))
    ghosts = ed.scene().ghosts.copy()
    ed.select_layer("right arm")
    scene = ed.scene()
    np.testing.assert_array_equal(scene.path, take.tracks[2].handles)  # the selected layer's own track
    assert scene.path_color == pytest.approx(lr.color_of(lr.layer("right arm")))
    ed.move_key(0, ed.rig.keys[0].position + [0.1, 0.0, 0.0])
    ed.update(0.0)
    assert view.evaluations == 2
    assert not np.allclose(ed.scene().ghosts, ghosts)
    exported = Frames(take, take_rate(take), lr).worlds[view.frames]
    np.testing.assert_allclose(ed.scene().ghosts, exported, rtol=0, atol=1e-9)


def test_a_path_recorded_in_the_window_drives_the_selected_layer_the_others_hold():
    lr = _layered()
    ed = Editor(lr)
    ed.select_layer("left arm")
    t = np.linspace(0, 1, 40)[:, None]
    path = np.hstack([0.4 + 0.1 * np.sin(6 * t), 1.45 + 0.15 * np.cos(6 * t), 0.4 + 0 * t])
    ed.playback.record()
    for p in path:
        ed.move_handle(p)
        ed.update(1 / 60)
    ed.playback.stop()
    ed.update(0.0)
    view = ed.take_view
    recorded = ed.playback.path
    held = {x.name: ed.handle_of(x) for x in lr.layers if x.name != "left arm"}
    want = lr.poses_at({"left arm": recorded, **{k: np.tile(v, (len(recorded), 1)) for k, v in held.items()}})
    np.testing.assert_array_equal(view.angles, np.degrees(rotation.angle_of(want.exact_rotations().rotations)))
    assert ed.scene().path_color == pytest.approx(lr.color_of(lr.layer("left arm")))
    # Moving another layer's handle moves what that layer holds: the view follows.
    before = view.evaluations
    ed.move_handle(held["body"] + [0.1, 0, 0], layer="body")
    ed.update(0.0)
    assert view.evaluations == before + 1


def test_a_plain_rig_s_path_keeps_its_own_colour(wave):
    ed = Editor(wave)
    ed.playback.record()
    for x in np.linspace(0, 0.3, 5):
        ed.move_handle(wave.keys[0].position + [x, 0, 0])
        ed.update(1 / 60)
    ed.playback.stop()
    ed.update(0.0)
    assert ed.scene().path is not None and ed.scene().path_color is None


def test_a_one_layer_layered_rig_is_evaluated_through_the_composition(wave):
    lr = LayeredRig(wave.skeleton)
    layer = lr.add_layer("arm", ARMS["left arm"])
    for key in wave.keys:
        layer.rig.set_key(key.position, key.pose)
    ed = Editor(lr)
    assert not ed.single_layer
    t = np.linspace(0, 1, 30)[:, None]
    ed.playback.record()
    for p in np.hstack([0.3 * t, 1.3 + 0 * t, 0.4 + 0 * t]):
        ed.move_handle(p)
        ed.update(1 / 60)
    ed.playback.stop()
    ed.update(0.0)
    want = lr.poses_at(ed.playback.path)
    np.testing.assert_array_equal(ed.take_view.angles,
                                  np.degrees(rotation.angle_of(want.exact_rotations().rotations)))


@pytest.mark.xvfb
def test_window_redraws_a_layered_take_while_a_key_of_the_selected_layer_is_dragged(xdisplay, take):
    import glfw

    from puppet.viewer.window import ViewerWindow

    lr = take.rig
    ed = Editor(lr)
    ed.playback = SessionPlayback(take=take)
    ed.select_layer("left arm")
    win = ViewerWindow(ed, size=(860, 540), samples=0, visible=False)
    try:
        win.frame(1 / 60)
        assert ed.take_view.background and ed.take_view.settle(60.0)
        win.frame(1 / 60)
        assert "take curve" in win.panel.rects and ed.take_view.samples == len(Frames(take, take_rate(take), lr))
        old = ed.take_view.angles.copy()
        key = ed.rig.keys[1].position
        start = np.asarray(win.camera.project(key, win.view_size)) + win.view_rect[:2]
        win.on_cursor_pos(win.window, *start)
        win.on_mouse_button(win.window, 0, glfw.PRESS, 0)
        for s in np.linspace(0, 1, 4)[1:]:
            win.on_cursor_pos(win.window, *(start + s * np.array([50.0, -30.0])))
            win.frame(1 / 60)
        assert ed.dragging == "key" and ed.take_view.before is not None
        win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
        win.frame(1 / 60)
        assert ed.take_view.settle(60.0)
        win.frame(1 / 60)
        sk = lr.skeleton
        driven = [sk.index(j) for j in lr.layer("left arm").mask]
        others = [j for j in range(len(sk)) if j not in driven]
        assert np.abs(ed.take_view.angles[:, driven] - old[:, driven]).max() > 0.1
        np.testing.assert_array_equal(ed.take_view.angles[:, others], old[:, others])
        np.testing.assert_allclose(ed.take_view.ghosts, Frames(take, take_rate(take), lr).worlds[ed.take_view.frames],
                                   rtol=0, atol=1e-9)
    finally:
        win.close()


@pytest.mark.xvfb
def test_window_names_a_layer_the_take_has_no_track_for(xdisplay, take):
    from puppet.viewer.window import ViewerWindow

    lr = take.rig
    ed = Editor(lr)
    ed.playback = SessionPlayback(take=take)
    ed.add_layer("head", mask=["head"])
    ed.set_key()
    win = ViewerWindow(ed, size=(860, 540), samples=0, visible=False)
    try:
        win.frame(1 / 60)
        assert ed.take_view.settle(60.0)
        win.frame(1 / 60)
        assert ed.take_view.angles is None
        assert "head" in ed.take_view.problem and "take problem" in win.panel.rects
        x0, y0, x1, y1 = win.panel.rects["take problem"]
        assert x1 > x0 and y1 > y0 + 14  # wrapped over more than one line in the panel
    finally:
        win.close()
