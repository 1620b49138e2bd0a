"""``puppet plot`` of layered takes and with layered rigs (version-2 rig files)."""

from __future__ import annotations

import numpy as np
import pytest

from puppet import rigs, rotation
from puppet.export.frames import Frames
from puppet.export.plot import angle_curves, check_layers, figure, write
from puppet.layers import LayeredRig
from puppet.takes import Take
from puppet.takes.layered import Track
from puppet.takes.layered import evaluate as evaluate_layered

ARM = ("l_shoulder", "l_elbow", "l_wrist")
FPS = 30


def _rig():
    wave = rigs.load("wave")
    lr = LayeredRig(wave.skeleton)
    body = lr.add_layer("body", [j for j in wave.skeleton.joints if j not in ARM], source="station=1")
    arm = lr.add_layer("arm", ARM, source="station=2")
    for key in wave.keys:
        body.rig.set_key(key.position, key.pose)
        arm.rig.set_key(key.position * (1, 1.05, 1), key.pose)
    return lr


@pytest.fixture
def take(tmp_path):
    t1 = np.linspace(0.0, 3.0, 361)
    t2 = np.linspace(0.01, 2.95, 250)
    h1 = np.stack([0.25 * np.sin(2 * t1), 1.3 + 0.1 * np.cos(2 * t1), 0.45 + 0 * t1], axis=1)
    h2 = np.stack([0.35 + 0.1 * np.sin(3 * t2), 1.45 + 0.2 * np.sin(2 * t2), 0.4 + 0 * t2], axis=1)
    tracks = [Track("body", t1, h1, "station=1"), Track("arm", t2, h2, "station=2", gaps=[(1.2, 1.5)])]
    return Take.load(Take.from_tracks(_rig(), tracks).save(tmp_path / "two.take.jsonl"))


def _angles(poses):
    return np.degrees(rotation.angle_of(poses.exact_rotations().rotations))


def test_an_edited_layered_rig_s_curves_are_the_composited_exports_over_the_take_s_own(take):
    edited = take.rig.copy()
    arm = edited.layer("arm").rig
    arm.move_key(2, arm.keys[2].position + [0.05, 0.1, 0.0])
    ft, angles, own = angle_curves(take, edited, fps=FPS)
    np.testing.assert_allclose(angles, _angles(Frames(take, FPS, edited).poses), rtol=0, atol=1e-9)
    np.testing.assert_allclose(own, _angles(Frames(take, FPS).poses), rtol=0, atol=1e-9)
    sk = edited.skeleton
    driven = [sk.index(j) for j in ARM]
    others = [j for j in range(len(sk)) if j not in driven]
    assert np.abs(angles[:, driven] - own[:, driven]).max() > 1.0
    np.testing.assert_array_equal(angles[:, others], own[:, others])


def test_every_layer_s_track_is_drawn_in_its_colour_with_every_layer_s_keys(take, tmp_path):
    from matplotlib.colors import to_rgb
    from PIL import Image

    lr = take.rig
    fig = figure(take, fps=FPS)
    labels = sorted(a.get_text() for a in fig.findobj(match=lambda a: a.get_gid() == "key label"))
    assert labels == sorted([f"body key {i}" for i in range(len(lr.layer("body").rig))]
                            + [f"arm key {i}" for i in range(len(lr.layer("arm").rig))])
    per_axis = {line.get_label() for line in fig.axes[1].get_lines()}
    assert {"body x", "body y", "body z", "arm x", "arm y", "arm z"} <= per_axis
    img = np.asarray(Image.open(write(take, tmp_path / "two.png", fps=FPS)).convert("RGB")).astype(int)
    for layer in lr.layers:  # each track's end mark is in the layer's colour (the viewer's)
        rgb = np.array(to_rgb(lr.color_of(layer))) * 255
        assert (np.abs(img - rgb).sum(axis=2) < 30).sum() > 20, layer.name


def test_layers_that_do_not_match_the_tracks_are_one_line_exit_2(take, tmp_path, run):
    renamed = take.rig.copy()
    renamed.rename_layer("arm", "left arm")
    renamed.save(tmp_path / "renamed.rig.json")
    fewer = take.rig.copy()
    fewer.remove_layer("arm")
    fewer.save(tmp_path / "fewer.rig.json")
    cases = {
        "renamed.rig.json": ("'left arm'", "no track", "rename"),
        "fewer.rig.json": ("'arm'", "no layer", "add a layer"),
        "wave": ("body, arm", "one key set", "layers"),
    }
    for rig, words in cases.items():
        spec = rig if rig == "wave" else tmp_path / rig
        code, out, err = run("plot", take.path, "--rig", spec, "--out", tmp_path / "x.png", "-q")
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "Traceback" not in err, (rig, err)
        assert all(w in lines[0] for w in words), (rig, lines[0])
    assert not (tmp_path / "x.png").exists()
    code, out, err = run("plot", take.path, "--rig", tmp_path / "renamed.rig.json", "--out", tmp_path / "x.png", "-q")
    assert "--rig" in err


def test_the_cli_plots_a_layered_take_with_an_edited_layered_rig(take, tmp_path, run):
    edited = take.rig.copy()
    body = edited.layer("body").rig
    body.move_key(1, body.keys[1].position + [0.0, 0.0, 0.2])
    edited.save(tmp_path / "edited.rig.json")
    code, out, err = run("plot", take.path, "--out", tmp_path / "own.png", "-q")
    assert code == 0, err
    code, out, err = run("plot", take.path, "--rig", tmp_path / "edited.rig.json", "--out", tmp_path / "ed.png", "-q")
    assert code == 0, err
    assert (tmp_path / "ed.png").read_bytes() != (tmp_path / "own.png").read_bytes()


def test_a_plain_take_with_a_layered_rig_is_its_one_layer_main(tmp_path, wave):
    t = np.linspace(0, 2, 121)
    h = np.stack([0.3 * np.sin(2 * t), 1.3 + 0 * t, 0.4 + 0 * t], axis=1)
    take = Take.from_arrays(wave, t, h, events=[{"t": 0.8, "event": "gap_start"}, {"t": 1.0, "event": "gap_end"}])
    lr = LayeredRig(wave.skeleton)
    main = lr.add_layer("main", [j for j in wave.skeleton.joints if j not in ARM])
    for key in wave.keys:
        main.rig.set_key(key.position, key.pose)
    check_layers(take, lr)
    ft, angles, own = angle_curves(take, lr, fps=FPS)
    times = take.frame_times(FPS)
    want = evaluate_layered(lr, [Track("main", t, h, gaps=take.gaps())], times)
    np.testing.assert_array_equal(angles, _angles(want))
    sk = wave.skeleton
    assert np.all(angles[:, [sk.index(j) for j in ARM]] < 1e-6)  # the arm is in no mask: at rest
    np.testing.assert_allclose(own, _angles(Frames(take, FPS).poses), rtol=0, atol=1e-9)
    lr.add_layer("arm", ARM).rig.set_key([0, 1.4, 0.4], sk.rest_pose())
    with pytest.raises(Exception, match="layer 'arm' has no track.*layer 'main'"):
        check_layers(take, lr)
