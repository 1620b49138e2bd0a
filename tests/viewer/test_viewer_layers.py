"""Layers in the viewer: one handle and shadow per layer in its colour, the layer list, masks by clicking parts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from puppet import rigs
from puppet.errors import FileFormatError
from puppet.layers import COLORS, LayeredRig
from puppet.viewer import picking
from puppet.viewer.camera import Camera
from puppet.viewer.editor import Editor

ARM = ("r_shoulder", "r_elbow", "r_wrist")
SIZE = (800, 600)


def two_layers() -> Editor:
    """The wave rig as layer "main", and an "arm" layer over the right arm with one key of its own."""
    ed = Editor(rigs.load("wave"))
    ed.selected_joint = ed.skeleton.index("r_shoulder")
    ed.add_layer("arm")
    ed.move_handle([0.25, 1.3, 0.45])
    ed.set_joint_rotation(ed.skeleton.index("r_elbow"), np.diag([1.0, -1.0, -1.0]))
    ed.set_key()
    ed.mask_editing = False
    ed.selected_joint = None
    return ed


@pytest.fixture
def camera():
    return Camera(target=np.array([0.0, 1.0, 0.0]), distance=3.0, yaw=20.0, pitch=10.0)


# -- the editing model --------------------------------------------------------------------
def test_a_plain_rig_is_one_layer_shown_and_saved_as_before(tmp_path):
    rig = rigs.load("wave")
    ed = Editor(rig)
    assert ed.rig is rig and ed.single_layer and ed.layered.plain
    scene = ed.scene()
    assert scene.layer_handles is None and scene.mask_color is None  # one pink handle, as always
    ed.move_handle(ed.handle + [0.1, 0.0, 0.0])
    ed.set_key()
    ed.save(tmp_path / "mine.json")
    rig.save(tmp_path / "plain.json")
    assert (tmp_path / "mine.json").read_bytes() == (tmp_path / "plain.json").read_bytes()
    assert json.loads((tmp_path / "mine.json").read_text())["version"] == 1


def test_adding_a_layer_gives_it_a_handle_colour_and_mask_and_keys_go_to_it():
    ed = two_layers()
    main, arm = ed.layered.layers
    assert ed.layer is arm and arm.mask == ARM  # the selected part's joint and those below it
    assert arm.color == COLORS[1] and ed.layered.color_of(main) == COLORS[0]
    assert len(arm.rig) == 1 and len(main.rig) == 6  # Set went to the selected layer only
    np.testing.assert_allclose(arm.rig.keys[0].position, [0.25, 1.3, 0.45])
    # Each layer has its own handle; the pose is the layers composed at their handles.
    handles = ed.handles()
    assert handles.shape == (2, 3) and not np.allclose(handles[0], handles[1])
    assert ed.pose.allclose(ed.layered.pose_at(handles))
    scene = ed.scene()
    np.testing.assert_allclose(scene.layer_handles, handles)
    np.testing.assert_allclose(scene.layer_colors, [COLORS[0], COLORS[1]])
    np.testing.assert_allclose(scene.handle, handles[1])  # the selected layer's


def test_grabbing_a_layers_handle_selects_and_drives_that_layer(camera):
    ed = two_layers()
    main, arm = ed.layered.layers
    h_main, h_arm = ed.handle_of(main), ed.handle_of(arm)
    start = camera.project(h_main, SIZE)
    hit = ed.begin_drag(*start, camera, SIZE)
    assert hit.kind == "handle" and hit.index == 0 and ed.layer is main
    for s in np.linspace(0, 1, 6)[1:]:
        ed.drag_to(start[0] + 60 * s, start[1] - 20 * s)
    ed.end_drag()
    assert np.linalg.norm(ed.handle_of(main) - h_main) > 0.05
    np.testing.assert_array_equal(ed.handle_of(arm), h_arm)  # the other layer's handle stays
    assert ed.pose.allclose(ed.layered.pose_at(ed.handles()))
    # The shadow of the arm layer's handle: picking names that layer.
    shadow = camera.project([h_arm[0], 0.002, h_arm[2]], SIZE)
    hit = picking.pick(ed.scene(), *camera.ray(*shadow, SIZE))
    assert hit.kind == "shadow" and hit.index == 1


def test_keys_are_set_moved_and_deleted_on_the_selected_layer():
    ed = two_layers()
    main, arm = ed.layered.layers
    ed.select_layer("main")
    assert ed.rig is main.rig and ed.selected_key is None
    ed.select_key(2)
    ed.delete_key()
    assert len(main.rig) == 5 and len(arm.rig) == 1
    ed.select_layer(arm)
    ed.move_key(0, [0.3, 1.25, 0.45])
    np.testing.assert_allclose(arm.rig.keys[0].position, [0.3, 1.25, 0.45])
    assert len(main.rig) == 5


def test_mask_editing_by_clicking_parts_with_undo_and_redo(camera):
    ed = two_layers()
    arm = ed.layer
    ed.toggle_mask_edit()
    assert ed.mask_editing
    sk = ed.skeleton
    head = sk.index("head")
    scene = ed.scene()
    assert set(scene.mask_joints) == {sk.index(j) for j in ARM} and scene.mask_color == arm.color
    tints = scene.joint_tints()
    assert np.allclose(tints[sk.index("r_elbow"), :3], arm.color) and tints[head, 3] == 0
    # Click the head: it goes into the arm layer's mask (no rotation drag starts).
    at = camera.project(ed.scene().worlds[head, :3, 3] + [0, 0.08, 0], SIZE)
    pose = ed.pose.copy()
    hit = ed.begin_drag(*at, camera, SIZE)
    assert hit.kind == "part" and hit.index == head and ed.dragging is None
    assert "head" in arm.mask and ed.pose.allclose(ed.layered.pose_at(ed.handles()))
    assert ed.scene().joint_tints()[head, 3] > 0
    ed.undo()
    assert arm.mask == ARM
    ed.redo()
    assert "head" in arm.mask
    ed.toggle_mask_joint(head)  # click again: out
    assert arm.mask == ARM
    del pose


def test_a_mask_that_cannot_compose_is_refused_naming_the_layers():
    ed = two_layers()
    arm = ed.layer
    n = len(ed._undo)
    assert not ed.toggle_mask_joint(0)  # the root, which the layer "main" already drives
    assert ed.status_error and "'arm'" in ed.status and "'main'" in ed.status and "additive" in ed.status
    assert arm.mask == ARM and len(ed._undo) == n  # nothing changed, nothing to undo
    assert ed.set_mode(arm, "additive") and ed.toggle_mask_joint(0)  # additive layers may move the root
    assert "pelvis" in arm.mask


def test_rename_delete_solo_mute_and_their_undo():
    ed = two_layers()
    main, arm = ed.layered.layers
    full = ed.pose.copy()
    assert ed.rename_layer(arm, "right arm") and arm.name == "right arm"
    assert not ed.rename_layer(arm, "main") and "taken" in ed.status
    assert ed.set_muted(arm, True) and ed.pose.allclose(ed.layered.pose_at(ed.handles()))
    assert not ed.pose.allclose(full)
    assert ed.set_solo(arm) and ed.layered.solo == "right arm"
    # Solo the arm: every joint outside its mask is at rest.
    rest = ed.skeleton.rest_pose()
    assert np.allclose(ed.pose.rotations[ed.skeleton.index("head")], rest.rotations[ed.skeleton.index("head")])
    assert ed.set_solo(None) and ed.set_muted(arm, False)
    assert ed.pose.allclose(full)
    assert ed.delete_layer(arm) and ed.layered.names == ["main"] and ed.layer is main
    assert not ed.delete_layer(main) and "only layer" in ed.status
    ed.undo()  # the arm layer comes back, with its key and colour, selected
    assert ed.layered.names == ["main", "right arm"] and ed.layer is arm and len(arm.rig) == 1
    assert arm.color == COLORS[1]
    for _ in range(5):  # unmute, solo off, solo, mute, rename
        ed.undo()
    assert arm.name == "arm" and not arm.muted and ed.layered.solo is None


def test_a_layered_rig_saves_as_version_2_with_colours_and_opens_again(tmp_path):
    ed = two_layers()
    ed.set_color("arm", (0.1, 0.2, 0.9))
    ed.set_source("arm", "station=2")
    assert ed.dirty
    path = tmp_path / "layers.json"
    ed.save(path)
    assert not ed.dirty
    data = json.loads(path.read_text())
    assert data["version"] == 2 and [x["name"] for x in data["layers"]] == ["main", "arm"]
    assert "color" not in data["layers"][0] and data["layers"][1]["color"] == [0.1, 0.2, 0.9]
    assert data["layers"][1]["source"] == "station=2"
    again = Editor(rigs.load("wave"))
    again.open(path)
    assert again.layered.names == ["main", "arm"] and "2 layers" in again.status
    arm = again.layered.layer("arm")
    assert arm.color == (0.1, 0.2, 0.9) and arm.mask == ARM and len(arm.rig) == 1
    lr = LayeredRig.load(path)
    np.testing.assert_allclose(lr.pose_at(ed.handles()).rotations, ed.pose.rotations, atol=1e-12)


def test_moving_a_layer_changes_the_composition_order_saved_in_the_rig_file(tmp_path):
    ed = two_layers()
    # A second arm layer on top, its own key with the elbow bent the other way: it wins over "arm".
    ed.selected_joint = ed.skeleton.index("r_shoulder")
    ed.add_layer("arm 2")
    ed.move_handle([0.25, 1.3, 0.45])
    ed.set_joint_rotation(ed.skeleton.index("r_elbow"), np.diag([-1.0, 1.0, -1.0]))
    ed.set_key()
    ed.mask_editing = False
    lr = ed.layered
    elbow = ed.skeleton.index("r_elbow")
    arm, arm2 = lr.layer("arm"), lr.layer("arm 2")
    at = ed.handles()

    def elbow_from(layer):
        return layer.rig.pose_at(at[lr.layers.index(layer)]).rotations[elbow]

    assert not np.allclose(elbow_from(arm), elbow_from(arm2))
    np.testing.assert_allclose(ed.pose.rotations[elbow], elbow_from(arm2), atol=1e-12)
    colours = [lr.color_of(x) for x in lr.layers]
    # Move "arm 2" up the list (under "arm"): now "arm" is composed over it and drives the elbow.
    assert ed.move_layer("arm 2", -1)
    assert lr.names == ["main", "arm 2", "arm"] and ed.layer is arm2
    np.testing.assert_allclose(ed.pose.rotations[elbow], elbow_from(arm), atol=1e-12)
    assert ed.pose.allclose(lr.pose_at(ed.handles()))
    assert [lr.color_of(x) for x in (lr.layer("main"), arm, arm2)] == [colours[0], colours[1], colours[2]]
    assert "moved up" in ed.status and ed.dirty
    # The first layer of the list cannot go further up; the last not further down.
    assert not ed.move_layer("main", -1) and ed.status_error and "first layer" in ed.status
    assert not ed.move_layer("arm", 1) and "last layer" in ed.status
    # Saved in that order, and composed in that order when opened again.
    ed.save(tmp_path / "moved.json")
    data = json.loads((tmp_path / "moved.json").read_text())
    assert [x["name"] for x in data["layers"]] == ["main", "arm 2", "arm"]
    back = LayeredRig.load(tmp_path / "moved.json")
    assert back.names == ["main", "arm 2", "arm"]
    assert back.pose_at(ed.handles()).allclose(ed.pose, atol=1e-12)
    # One undo step: the order, the colours and the pose come back.
    assert ed.undo()
    assert lr.names == ["main", "arm", "arm 2"] and arm2.color == colours[2] and lr.layer("main").color is None
    np.testing.assert_allclose(ed.pose.rotations[elbow], elbow_from(arm2), atol=1e-12)
    assert ed.redo() and lr.names == ["main", "arm 2", "arm"]


@pytest.mark.parametrize("color", [[1.2, 0, 0], [0, 0], "red", [0, True, 0]])
def test_a_bad_layer_colour_in_a_rig_file_names_the_field(tmp_path, color):
    path = tmp_path / "bad.json"
    two_layers().save(path)
    data = json.loads(path.read_text())
    data["layers"][1]["color"] = color
    path.write_text(json.dumps(data))
    with pytest.raises(FileFormatError) as err:
        LayeredRig.load(path)
    text = str(err.value)
    assert "layers[1].color" in text and "'arm'" in text and "three numbers 0–1" in text


def test_undo_of_a_colour_drag_is_one_step():
    ed = two_layers()
    n = len(ed._undo)
    for g in np.linspace(0.2, 0.8, 5):
        ed.set_color("arm", (0.1, g, 0.9))
    assert len(ed._undo) == n + 1
    ed.undo()
    assert ed.layer.color == COLORS[1]


# -- pixels ---------------------------------------------------------------------------
@pytest.mark.gl
def test_each_layers_handle_and_shadow_are_drawn_in_its_colour():
    from puppet.viewer import golden
    from puppet.viewer.renderer import OffscreenRenderer

    ed = two_layers()
    ed.set_color("arm", (0.1, 0.35, 1.0))
    ed.move_handle([0.55, 1.0, 0.25], layer=ed.layered.layers[0])
    cam = golden.camera()
    size = (480, 270)
    r = OffscreenRenderer(size, samples=0)
    try:
        image = r.render_scene(ed.scene(), cam).astype(int)
        plain = r.render_scene(Editor(rigs.load("wave"), handle=ed.handle_of("main")).scene(), cam).astype(int)
    finally:
        r.release()

    def at(p):
        x, y = cam.project(p, size)
        return image[int(round(y)), int(round(x))]

    main, arm = ed.handles()
    red, green, blue = at(main)
    assert red > green + 60 and blue > green + 25  # pink
    red, green, blue = at(arm)
    assert blue > red + 80 and blue > green + 40  # the arm layer's blue
    # Shadows: each on the ground under its handle, tinted with its layer's colour.
    red, green, blue = at([main[0], 0.002, main[2]])
    assert red > green + 30 and red > blue
    red, green, blue = at([arm[0], 0.002, arm[2]])
    assert blue > red + 40
    # A plain rig's handle shadow stays grey (the tint is only for layers).
    x, y = cam.project([main[0], 0.002, main[2]], size)
    r0, g0, b0 = plain[int(round(y)), int(round(x))]
    assert abs(r0 - g0) < 20


@pytest.mark.gl
def test_masked_parts_are_tinted_in_the_layers_colour_while_the_mask_is_edited():
    from puppet.viewer import golden
    from puppet.viewer.renderer import OffscreenRenderer

    ed = two_layers()
    ed.set_color("arm", (0.1, 0.9, 0.2))
    cam = golden.camera()
    size = (480, 270)
    sk = ed.skeleton
    r = OffscreenRenderer(size, samples=0)
    try:
        before = r.render_scene(ed.scene(), cam).astype(int)
        ed.toggle_mask_edit()
        during = r.render_scene(ed.scene(), cam).astype(int)
    finally:
        r.release()
    worlds = ed.scene().worlds
    for joint, inside in (("r_elbow", True), ("r_shoulder", True), ("l_elbow", False), ("head", False)):
        j = sk.index(joint)
        centre = worlds[j] @ np.append(np.asarray(sk.parts[j].center, float), 1.0)
        x, y = (int(round(v)) for v in cam.project(centre[:3], size))
        a, b = before[y, x], during[y, x]
        if inside:  # greener than before, by much
            assert b[1] - b[0] > a[1] - a[0] + 40 and b[1] - b[2] > a[1] - a[2] + 40, (joint, a, b)
        else:
            np.testing.assert_array_equal(a, b)


# -- the window (real glfw under Xvfb, imgui's own input queue) ---------------------------------
WINDOW = (1100, 700)


@pytest.fixture
def layered_window(xdisplay):
    from puppet.viewer.window import ViewerWindow

    made = []

    def make(editor):
        w = ViewerWindow(editor, size=WINDOW, samples=0, visible=False)
        made.append(w)
        w.frame(1 / 60)
        w.frame(1 / 60)
        return w

    yield make
    for w in made:
        w.close()


def click(win, label):
    """Click a panel item through imgui's input queue, as a user would."""
    io = win.panel.impl.io
    win.frame(1 / 60)
    x, y = win.panel.center(label)
    io.add_mouse_pos_event(x, y)
    win.frame(1 / 60)
    io.add_mouse_button_event(0, True)
    win.frame(1 / 60)
    io.add_mouse_button_event(0, False)
    win.frame(1 / 60)


def click_view(win, xy):
    """A left click in the 3D view through the window's glfw callbacks."""
    import glfw

    x0, y0, _, _ = win.view_rect
    wx, wy = xy[0] + x0, xy[1] + y0
    win.on_cursor_pos(win.window, wx, wy)
    win.on_mouse_button(win.window, 0, glfw.PRESS, 0)
    win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
    win.frame(1 / 60)


@pytest.mark.xvfb
def test_the_layer_window_is_folded_for_a_plain_rig_and_lists_a_layered_rigs_layers(layered_window):
    win = layered_window(Editor(rigs.load("wave")))
    x0, y0, x1, y1 = win.panel.rects["Layers"]
    assert y1 - y0 < 40 and x0 > win.view_rect[0]  # a title bar at the top right of the 3D view
    win.do("add_layer")  # Ctrl+L / the Add layer button
    for _ in range(3):
        win.frame(1 / 60)
    x0, y0, x1, y1 = win.panel.rects["Layers"]
    assert y1 - y0 > 150  # unfolded now that the rig has two layers
    ed = win.editor
    assert ed.layered.names == ["main", "layer 2"] and ed.layer.name == "layer 2"
    click(win, "layer main")
    assert ed.layer.name == "main"
    click(win, "mute layer 2")
    assert ed.layered.layer("layer 2").muted
    click(win, "solo main")
    assert ed.layered.solo == "main"
    click(win, "Undo")
    click(win, "Undo")
    assert ed.layered.solo is None and not ed.layered.layer("layer 2").muted
    # Rename: the name field (as the file field's tests do, its text set directly), then Rename.
    win.panel.layer_list.name_text = "body"
    click(win, "Rename")
    assert ed.layered.names == ["body", "layer 2"]
    click(win, "layer layer 2")
    click(win, "Delete layer")
    assert ed.layered.names == ["body"]


@pytest.mark.xvfb
def test_in_the_window_each_handle_has_its_colour_and_a_click_edits_the_mask(layered_window):
    import glfw

    ed = two_layers()
    ed.set_color("arm", (0.1, 0.35, 1.0))
    ed.move_handle([0.5, 1.0, 0.2], layer=ed.layered.layers[0])
    win = layered_window(ed)
    win.camera.target = np.array([0.1, 1.0, 0.2])
    win.camera.distance = 3.2
    win.frame(1 / 60)
    image = win.capture().astype(int)
    x0 = win.view_rect[0]
    for h, want in zip(ed.handles(), ("pink", "blue")):
        x, y = win.camera.project(h, win.view_size)
        red, green, blue = image[int(round(y)), int(round(x + x0))]
        if want == "pink":
            assert red > green + 60 and blue > green + 25
        else:
            assert blue > red + 80 and blue > green + 40
    # M: mask editing; a click on the head puts it in the arm layer's mask, Ctrl+Z takes it out.
    win.on_key(win.window, glfw.KEY_M, 0, glfw.PRESS, 0)
    win.frame(1 / 60)
    assert ed.mask_editing
    head = ed.skeleton.index("head")
    at = win.camera.project(ed.scene().worlds[head, :3, 3] + [0, 0.08, 0], win.view_size)
    click_view(win, at)
    assert "head" in ed.layer.mask and ed.layer.name == "arm"
    win.on_key(win.window, glfw.KEY_Z, 0, glfw.PRESS, glfw.MOD_CONTROL)
    win.frame(1 / 60)
    assert ed.layer.mask == ARM
    # Grab the main layer's handle: the main layer is selected and moves.
    h0 = ed.handle_of("main")
    start = win.camera.project(h0, win.view_size)
    win.on_cursor_pos(win.window, start[0] + x0, start[1])
    win.on_mouse_button(win.window, 0, glfw.PRESS, 0)
    for s in np.linspace(0, 1, 6)[1:]:
        win.on_cursor_pos(win.window, start[0] + x0 + 50 * s, start[1] - 20 * s)
    win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
    win.frame(1 / 60)
    assert ed.layer.name == "main" and np.linalg.norm(ed.handle_of("main") - h0) > 0.03


@pytest.mark.xvfb
def test_move_up_and_down_in_the_layer_window_and_ctrl_brackets_from_xdotool(xdisplay, xdotool):
    import subprocess
    import time

    import glfw

    from puppet.viewer.window import ViewerWindow

    ed = two_layers()
    win = ViewerWindow(ed, size=WINDOW, samples=0, visible=True)
    try:
        for _ in range(3):
            win.frame(1 / 60)
        assert ed.layer.name == "arm" and ed.layered.names == ["main", "arm"]
        click(win, "Move up")  # the Move up button under the list
        assert ed.layered.names == ["arm", "main"]
        click(win, "Move down")
        assert ed.layered.names == ["main", "arm"]
        # Ctrl+[ / Ctrl+] as real X key events (xdotool through XTEST to the focused window).
        xid = str(glfw.get_x11_window(win.window))
        subprocess.run([xdotool, "windowfocus", "--sync", xid], check=True, timeout=10)

        def press(keys, want):
            subprocess.run([xdotool, "key", keys], check=True, timeout=10)
            deadline = time.monotonic() + 5.0
            while ed.layered.names != want and time.monotonic() < deadline:
                glfw.wait_events_timeout(0.02)
                win.frame(1 / 60)
            assert ed.layered.names == want, f"the window never saw xdotool key {keys}"

        press("ctrl+bracketleft", ["arm", "main"])
        press("ctrl+bracketright", ["main", "arm"])
        assert ed.undo() and ed.layered.names == ["arm", "main"]
    finally:
        win.close()


def test_the_readme_keys_table_is_the_shortcut_table():
    from pathlib import Path

    from puppet.viewer.shortcuts import MOUSE_HELP, SHORTCUTS

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = readme[readme.index("| key | what it does |"):]
    table = table[:table.index("\n\n")]
    rows = [line.split(" | ") for line in table.splitlines()[2:]]
    assert [(a.lstrip("| "), b.rstrip(" |")) for a, b in rows] == [(s.label, s.description) for s in SHORTCUTS
                                                                   if s.label]
    mouse = readme[readme.index("| mouse | what it does |"):]
    mouse = mouse[:mouse.index("\n\n")]
    rows = [line.split(" | ") for line in mouse.splitlines()[2:]]
    assert [(a.lstrip("| "), b.rstrip(" |")) for a, b in rows] == list(MOUSE_HELP)


def test_puppet_edit_opens_a_layered_rig_file_as_layers(tmp_path):
    from puppet.cli.viewer import open_for_edit

    path = tmp_path / "duet.json"
    two_layers().save(path)
    rig, where = open_for_edit(str(path), "humanoid")
    assert isinstance(rig, LayeredRig) and rig.names == ["main", "arm"] and where == path
    plain = tmp_path / "plain.json"
    rigs.load("wave").save(plain)
    rig, _ = open_for_edit(str(plain), "humanoid")
    assert not isinstance(rig, LayeredRig) and len(rig) == 6  # a plain rig file stays a plain rig
