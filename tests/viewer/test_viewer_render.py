"""The off-screen renderer (EGL, no display): golden images, pixels where things are, CLI."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from puppet import characters, rigs
from puppet.engine.rig import Rig
from puppet.errors import PuppetError
from puppet.viewer import golden
from puppet.viewer.camera import Camera
from puppet.viewer.renderer import OffscreenRenderer, save_png
from puppet.viewer.scene import SHADOW_HEIGHT, build_scene

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def renderer():
    r = OffscreenRenderer(golden.GOLDEN_SIZE, samples=golden.GOLDEN_SAMPLES)
    yield r
    r.release()


@pytest.fixture(scope="module")
def flat():
    """No multisampling: pixel probes see pure colours."""
    r = OffscreenRenderer((400, 300), samples=0)
    yield r
    r.release()


@pytest.mark.parametrize("name", golden.names())
def test_golden_images(renderer, name, tmp_path):
    image = golden.render_case(renderer, name)
    ref_path = golden.reference_dir() / f"golden_{name}.png"
    reference = golden.load_png(ref_path)
    mean, outliers = golden.compare(image, reference)
    if mean > golden.MEAN_TOLERANCE or outliers > golden.OUTLIER_FRACTION:
        save_png(image, tmp_path / f"actual_{name}.png")
        pytest.fail(
            f"{name}: differs from {ref_path.name} (mean {mean:.2f}, {outliers:.2%} pixels off); "
            f"actual image in {tmp_path}; regenerate with python -m puppet.viewer.golden if intended"
        )


def test_golden_comparison_detects_a_change(renderer):
    reference = golden.load_png(golden.reference_dir() / "golden_handle.png")
    rig, handle, options = golden.cases()["handle"]
    moved = renderer.render(rig, handle + [0.0, 0.15, 0.0], camera=golden.camera(), size=golden.GOLDEN_SIZE, **options)
    mean, outliers = golden.compare(moved, reference)
    assert outliers > golden.OUTLIER_FRACTION


def test_frames_are_deterministic(renderer):
    a = golden.render_case(renderer, "keys")
    b = golden.render_case(renderer, "keys")
    assert np.array_equal(a, b)


def probe(image, xy):
    x, y = (int(round(v)) for v in xy)
    return image[y, x].astype(int)


def test_handle_shadow_and_keys_are_drawn_where_they_are(flat):
    rig = golden.keyed_rig()
    handle = np.array([0.55, 1.2, 0.6])
    cam = Camera(target=np.array([0.0, 0.7, 0.3]), distance=3.6, yaw=35.0, pitch=25.0)
    size = (400, 300)
    image = flat.render(rig, handle, camera=cam, size=size)
    r, g, b = probe(image, cam.project(handle, size))
    assert r > g + 50 and b > g + 15  # pink
    shadow = probe(image, cam.project([handle[0], SHADOW_HEIGHT, handle[2]], size))
    beside = probe(image, cam.project([handle[0] + 0.2, 0.0, handle[2] + 0.2], size))
    assert shadow.sum() < 0.6 * beside.sum()  # the shadow is clearly darker than the ground
    for key in rig.keys:
        r, g, b = probe(image, cam.project(key.position, size))
        assert r > 80 and g > 60 and b < 0.6 * g  # yellow, darker when far from the handle
    empty = flat.render(rig, None, camera=cam, size=size, show_keys=False)
    assert not np.array_equal(probe(empty, cam.project(handle, size)), probe(image, cam.project(handle, size)))


def test_pose_argument_overrides_the_rig_and_selection_tints_one_part(flat):
    rig = rigs.load("wave")
    cam = Camera(target=np.array([0.0, 1.0, 0.0]), distance=3.0, yaw=0.0, pitch=5.0)
    rest = rig.skeleton.rest_pose()
    a = flat.render(rig, rig.keys[0].position, pose=rest, camera=cam)
    b = flat.render(Rig(rig.skeleton), None, camera=cam, show_keys=False)
    head = rig.skeleton.index("head")
    px = cam.project((rig.skeleton.world(rest)[head] @ [0.0, 0.11, 0.1, 1.0])[:3], (400, 300))
    assert np.array_equal(probe(a, px), probe(b, px))  # same pose: the head looks the same
    c = flat.render(rig, rig.keys[0].position, pose=rest, camera=cam, selected_joint=head)
    before, after = probe(a, px), probe(c, px)
    assert after[0] < before[0] - 40 and after[2] > after[0]  # the selected head turns cyan
    far = cam.project(rig.skeleton.world(rest)[rig.skeleton.index("l_ankle")][:3, 3], (400, 300))
    assert np.array_equal(probe(c, far), probe(a, far))  # other parts unchanged


def test_many_keys_and_resizing(flat):
    rig = Rig(characters.load("lamp"))
    rng = np.random.default_rng(3)
    for p in rng.uniform([-1, 0.2, -1], [1, 1.5, 1], (150, 3)):
        rig.set_key(p, rig.skeleton.rest_pose())
    cam = Camera().frame_all(build_scene(rig, [0, 1, 0]).bounds_points())
    small = flat.render(rig, [0, 1, 0], camera=cam, size=(64, 48))
    big = flat.render(rig, [0, 1, 0], camera=cam, size=(320, 200))
    assert small.shape == (48, 64, 3) and big.shape == (200, 320, 3)
    hidden = flat.render(rig, [0, 1, 0], camera=cam, size=(320, 200), show_keys=False)
    yellow = lambda im: (im[..., 0] > 80) & (im[..., 1] > 70) & (im[..., 2] < 0.6 * im[..., 1])  # noqa: E731
    assert yellow(big).sum() - yellow(hidden).sum() > 450  # all 150 keys drawn (the instance buffer grew)
    with pytest.raises(PuppetError, match="size"):
        flat.render(rig, None, size=(0, 10))


def test_save_png_is_atomic_and_readable(tmp_path):
    img = np.zeros((4, 5, 3), np.uint8)
    img[1, 2] = (255, 10, 20)
    out = save_png(img, tmp_path / "a.png")
    assert np.array_equal(golden.load_png(out), img)
    assert os.listdir(tmp_path) == ["a.png"]
    with pytest.raises(PuppetError, match="does not exist"):
        save_png(img, tmp_path / "missing" / "a.png")


# -- the command line ------------------------------------------------------------------
def puppet(*args):
    code = ("import sys, puppet.cli as c; c.COMMAND_MODULES = ('puppet.cli.viewer',); "
            "sys.exit(c.main(sys.argv[1:]))")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}  # render needs no display
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.slow
def test_cli_render_writes_a_png(tmp_path):
    out = tmp_path / "frame.png"
    res = puppet("render", "wave", "--handle", "0.3,1.5,0.4", "--out", str(out), "--size", "160x90",
                 "--camera", "frame,yaw=40", "--samples", "0")
    assert res.returncode == 0, res.stderr
    image = golden.load_png(out)
    assert image.shape == (90, 160, 3) and image.std() > 10
    assert "yaw=40" in res.stdout


@pytest.mark.slow
def test_cli_render_bad_input_is_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "puppet-rig", "version": 7}')
    cases = [
        (["render", str(bad), "--out", str(tmp_path / "x.png")], "bad.json"),
        (["render", "wave", "--out", str(tmp_path / "no" / "x.png")], "does not exist"),
        (["render", "wave", "--out", str(tmp_path / "x.png"), "--camera", "zoom=3"], "--camera"),
        (["render", "nosuchrig", "--out", str(tmp_path / "x.png")], "nosuchrig"),
    ]
    for args, needle in cases:
        res = puppet(*args)
        assert res.returncode == 2, (args, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in res.stderr
    assert not (tmp_path / "x.png").exists()
    assert bad.read_text() == '{"format": "puppet-rig", "version": 7}'


@pytest.mark.slow
def test_cli_render_names_the_opengl_found_when_older_than_33(tmp_path):
    env_override = dict(os.environ, MESA_GL_VERSION_OVERRIDE="3.0")
    env_override.pop("DISPLAY", None)
    code = ("import sys, puppet.cli as c; c.COMMAND_MODULES = ('puppet.cli.viewer',); "
            "sys.exit(c.main(sys.argv[1:]))")
    res = subprocess.run([sys.executable, "-c", code, "render", "wave", "--out", str(tmp_path / "x.png")],
                         capture_output=True, text=True, env=env_override, timeout=120)
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "\n" not in line and "3.3" in line and "found OpenGL 3.0" in line
    assert not (tmp_path / "x.png").exists()


@pytest.mark.slow
def test_render_benchmark_section_reports_frame_times():
    from puppet.benchmarks import render as bench

    res = bench.run(quick=True)
    assert res["title"] and len(res["rows"]) == 11
    assert all(len(row) == 3 for row in res["rows"])
    for field in ("scene_us", "draw_nomsaa_ms", "draw_msaa4_ms", "frame_readback_nomsaa_ms", "frame_readback_msaa4_ms",
                  "skinned_draw_ms", "skinned_vs_box", "skinned_double_sided_vs_box", "skinned_cpu_ms",
                  "skinned_vs_box_cpu", "skinned_double_sided_vs_box_cpu", "import_5mb_glb_ms",
                  "take_view_plain_cpu_ms", "take_view_layered_cpu_ms", "take_view_layered_vs_plain",
                  "take_view_plain_wall_ms", "take_view_layered_wall_ms", "take_view_layered_sampling_cpu_ms",
                  "take_view_layered_kernels_cpu_ms", "take_view_layered_angles_cpu_ms"):
        assert res["json"][field] > 0
    assert res["json"]["take_view_layered_composing_cpu_ms"] >= 0


def test_frames_of_a_handle_path_match_single_renders(flat):
    rig = rigs.load("wave")
    path = np.array([rig.keys[0].position, rig.keys[2].position, [0.1, 1.2, 0.5]])
    cam = Camera().frame_all(build_scene(rig, path[0]).bounds_points(), aspect=4 / 3)
    frames = list(flat.frames(rig, path, camera=cam, size=(160, 120)))
    assert len(frames) == 3 and frames[0].shape == (120, 160, 3)
    for h, frame in zip(path, frames):
        single = flat.render(rig, h, camera=cam, size=(160, 120))
        assert np.abs(frame.astype(int) - single).max() <= 1  # batched poses = one-by-one poses
    assert not np.array_equal(frames[0], frames[1])


def test_long_recorded_paths_are_drawn(flat):
    rig = Rig(characters.load("humanoid"))
    # 11000 samples standing still, then a sweep: only the tail (beyond the line
    # buffer's first allocation) is visible, so it must have been uploaded.
    still = np.tile([[0.8, 0.05, -2.0]], (11000, 1))
    sweep = np.linspace([-0.8, 1.7, 0.3], [0.8, 1.7, 0.3], 1000)
    path = np.vstack([still, sweep])
    cam = Camera(target=np.array([0.0, 1.0, 0.0]), distance=3.5, yaw=0.0, pitch=10.0)
    with_path = flat.render(rig, None, camera=cam, path=path)
    without = flat.render(rig, None, camera=cam)
    pinkish = lambda im: (im[..., 0] > im[..., 1] + 60) & (im[..., 2] > im[..., 1] + 20)  # noqa: E731
    assert pinkish(with_path).sum() > pinkish(without).sum() + 150
