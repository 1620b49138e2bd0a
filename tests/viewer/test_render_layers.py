"""``puppet render`` of rigs with layers (version-2 rig files) and of layered takes at a moment (EGL)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from puppet.layers import LayeredRig
from puppet.takes.layered import evaluate
from puppet.viewer import golden, stills
from puppet.viewer.renderer import OffscreenRenderer

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def flat():
    r = OffscreenRenderer((480, 270), samples=0)
    yield r
    r.release()


def _near(image, rgb, tol=30):
    return (np.abs(image.astype(int) - np.asarray(rgb) * 255).sum(axis=-1) < tol).sum()


def test_a_layered_still_has_every_layer_s_handle_and_keys_in_its_colour(flat):
    lr = golden.layered_rig()
    scene, ed = stills.rig_scene(lr, handles={"left arm": np.array([0.7, 1.6, 0.45])})
    np.testing.assert_array_equal(scene.layer_handles, ed.handles())
    np.testing.assert_array_equal(scene.keys, [k.position for k in lr.layer("body").rig.keys])  # the selected
    others = [k.position for name in ("left arm", "breath") for k in lr.layer(name).rig.keys]
    np.testing.assert_array_equal(scene.layer_keys, others)
    np.testing.assert_array_equal(scene.layer_key_colors[:3], [lr.color_of(lr.layer("left arm"))] * 3)
    np.testing.assert_allclose(ed.pose.rotations, lr.pose_at(ed.handles()).rotations)
    cam = golden.camera()
    shown = flat.render_scene(scene, cam)
    scene.layer_keys = None
    without = flat.render_scene(scene, cam)
    changed = (shown != without).any(axis=-1)
    assert changed.sum() > 60  # five more key balls
    px = shown[changed].astype(int)
    bluish = (px[:, 2] > px[:, 0] + 60).sum()  # the arm's (0.3, 0.7, 0.95)
    greenish = ((px[:, 1] > px[:, 0] + 40) & (px[:, 1] > px[:, 2] + 40)).sum()  # the breath's (0.55, 0.85, 0.35)
    assert bluish > 20 and greenish > 10, (bluish, greenish)
    blue, green = lr.color_of(lr.layer("left arm")), lr.color_of(lr.layer("breath"))
    assert _near(without, blue, 60) > 5 and _near(without, green, 60) > 5  # the handles
    # Selecting another layer makes its keys the yellow ones, as in the window.
    scene2, _ = stills.rig_scene(lr, layer="left arm")
    np.testing.assert_array_equal(scene2.keys, [k.position for k in lr.layer("left arm").rig.keys])


def test_a_layered_take_s_moment_is_the_exporters_composited_pose():
    take = golden.layered_take()
    scene, ed = stills.take_scene(take, 0.6, layer="left arm")
    t = take.times[0] + 0.6
    want = evaluate(take.rig, take.tracks, np.array([t]))[0]
    np.testing.assert_allclose(scene.worlds, take.rig.skeleton.world(want.exact_rotations()), rtol=0, atol=1e-12)
    for tr in take.tracks:
        np.testing.assert_allclose(ed.handle_of(tr.layer), tr.sample_at([t])[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(scene.path, take.tracks[1].handles)  # the selected layer's track
    assert scene.path_color == take.rig.color_of(take.rig.layer("left arm"))
    late, _ = stills.take_scene(take, 99.0)  # clamped to the end
    np.testing.assert_allclose(late.layer_handles[0], take.tracks[0].handles[-1])


# -- the command line ------------------------------------------------------------------
def puppet(*args):
    code = ("import sys, puppet.cli as c; c.COMMAND_MODULES = ('puppet.cli.viewer',); "
            "sys.exit(c.main(sys.argv[1:]))")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}  # render needs no display
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=180)


@pytest.fixture
def files(tmp_path):
    lr = golden.layered_rig()
    lr.save(tmp_path / "layers.rig.json")
    take = golden.layered_take()
    take.save(tmp_path / "layers.take.jsonl")
    return tmp_path


@pytest.mark.slow
def test_cli_renders_a_version_2_rig_and_a_layered_take(files):
    assert LayeredRig.load(files / "layers.rig.json").to_dict()["version"] == 2
    out = files / "rig.png"
    res = puppet("render", files / "layers.rig.json", "--handle", "left arm=0.7,1.6,0.45", "--out", out,
                 "--size", "240x135", "--samples", "0")
    assert res.returncode == 0, res.stderr
    assert "left arm 0.700, 1.600, 0.450" in res.stdout
    image = golden.load_png(out)
    lr = golden.layered_rig()
    for x in lr.layers:
        assert _near(image, lr.color_of(x), 80) > 3, x.name
    out2 = files / "take.png"
    res = puppet("render", files / "layers.take.jsonl", "--time", "0.6", "--layer", "left arm", "--out", out2,
                 "--size", "240x135", "--samples", "0")
    assert res.returncode == 0, res.stderr
    assert golden.load_png(out2).std() > 10 and "handles body" in res.stdout


@pytest.mark.slow
def test_cli_render_of_layers_bad_input_is_one_line(files):
    rig, take, out = files / "layers.rig.json", files / "layers.take.jsonl", files / "x.png"
    cases = [
        ((rig, "--handle", "leg=0,1,0"), "'leg'"),
        ((rig, "--layer", "leg"), "'leg'"),
        ((rig, "--time", "1"), "--time"),
        ((take, "--handle", "0,1,0"), "--handle"),
        ((take, "--time", "-1"), "--time"),
        (("wave", "--layer", "arm"), "no layers"),
        (("wave", "--handle", "body=0,1,0"), "--handle"),
    ]
    for args, needle in cases:
        res = puppet("render", *args, "--out", out)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], (args, res.stderr)
        assert "Traceback" not in res.stderr
    assert not out.exists()
