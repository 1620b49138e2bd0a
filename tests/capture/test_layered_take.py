"""Layered takes: one track per layer, old takes untouched, exports composite every layer."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from puppet import rigs
from puppet.export import export
from puppet.layers import LayeredRig
from puppet.takes import Take
from puppet.takes.layered import Track


def _beside(name):
    """A test module beside this file, by path (sys.path is left alone: every folder has its conftest)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"layered_{name}", Path(__file__).parent / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_one_pose = _beside("test_one_pose")  # its readers of CSV, BVH and glTF joint positions
TOL, _bvh_positions, _csv_positions, _gltf_positions = (_one_pose.TOL, _one_pose._bvh_positions,
                                                        _one_pose._csv_positions, _one_pose._gltf_positions)

ARM = ("r_shoulder", "r_elbow", "r_wrist")
FPS = 20


def _layered_rig():
    wave = rigs.load("wave")
    lr = LayeredRig(wave.skeleton)
    body = lr.add_layer("body", [j for j in wave.skeleton.joints if j not in ARM], source="station=1")
    arm = lr.add_layer("arm", ARM, source="station=2")
    for key in wave.keys:
        body.rig.set_key(key.position, key.pose)
        arm.rig.set_key(key.position * (1, 1.05, 1), key.pose)
    return lr


def _tracks(rng):
    # Two devices at different rates, the arm's with a gap.
    t1 = np.linspace(0.0, 3.0, 181)
    t2 = np.linspace(0.02, 2.9, 117)
    t2 = t2[(t2 <= 1.0) | (t2 >= 1.6)]  # the arm's device was lost from 1.0 to 1.6 s
    h1 = np.stack([0.2 * np.sin(t1), 1.3 + 0.1 * np.cos(2 * t1), 0.5 + 0.05 * t1], axis=1)
    h2 = np.stack([-0.3 + 0.1 * t2, 1.2 + 0.2 * np.sin(3 * t2), 0.4 + 0.0 * t2], axis=1)
    return [Track("body", t1, h1, "station=1"), Track("arm", t2, h2, "station=2", gaps=[(1.0, 1.6)])]


@pytest.fixture
def take(tmp_path):
    lr = _layered_rig()
    tk = Take.from_tracks(lr, _tracks(np.random.default_rng(1)), meta={"note": "test"})
    path = tk.save(tmp_path / "two.take.jsonl")
    return Take.load(path)


def _composited(take, fps):
    times = take.frame_times(fps)
    hs = np.stack([tr.sample_at(times) for tr in take.tracks])
    lr = take.rig
    poses = [lr.pose_at(hs[:, i]) for i in range(len(times))]
    return lr, hs, poses


def test_round_trip_keeps_every_track_and_its_gap(take):
    assert take.header["version"] == 2 and [t.layer for t in take.tracks] == ["body", "arm"]
    body, arm = take.tracks
    assert len(body.times) == 181 and len(arm.times) == len(_tracks(None)[1].times) and arm.gaps == [(1.0, 1.6)]
    # the arm holds across its gap
    held = arm.sample_at([1.05, 1.3, 1.55])
    np.testing.assert_array_equal(held[0], held[2])
    assert isinstance(take.rig, LayeredRig) and take.rig.layer("arm").source == "station=2"


def test_poses_are_the_composited_layers(take):
    lr, hs, want = _composited(take, FPS)
    got = take.poses(fps=FPS)
    for i, pose in enumerate(want):
        np.testing.assert_allclose(got.rotations[i], pose.rotations, atol=1e-12)
    # both layers really move their joints
    j_arm, j_spine = lr.skeleton.index("r_elbow"), lr.skeleton.index("spine")
    assert np.ptp(got.rotations[:, j_arm], axis=0).max() > 1e-3
    assert np.ptp(got.rotations[:, j_spine], axis=0).max() > 1e-3


def test_exports_composite_every_layer(tmp_path, take):
    from puppet.export.frames import Frames

    frames = Frames(take, FPS)
    shown = frames.worlds[..., :3, 3]
    sk = take.rig.skeleton
    lr, hs, want = _composited(take, FPS)
    composed = np.stack([sk.world(p.exact_rotations())[:, :3, 3] for p in want])
    np.testing.assert_allclose(shown, composed, atol=1e-9)
    for name, read in (("csv", _csv_positions), ("bvh", _bvh_positions), ("glb", _gltf_positions)):
        got = read(export(take, tmp_path / f"two.{name}", fps=FPS), sk)
        err = float(np.abs(got - composed).max())
        assert err <= TOL, f"{name}: differs from the composited pose by {err:.2e} m"


def test_editing_a_layer_and_exporting_again_needs_no_new_performance(take):
    before = take.poses(fps=FPS)
    lr = take.rig.copy()
    lr.layer("arm").rig.remove_key(0)
    after = take.poses(rig=lr, fps=FPS)
    j = lr.skeleton.index("r_elbow")
    assert not np.allclose(before.rotations[:, j], after.rotations[:, j])
    np.testing.assert_allclose(before.rotations[:, lr.skeleton.index("spine")],
                               after.rotations[:, lr.skeleton.index("spine")], atol=1e-12)


def test_an_old_take_still_loads_replays_and_exports(tmp_path):
    wave = rigs.load("wave")
    t = np.linspace(0, 1, 31)
    old = Take.from_arrays(wave, t, np.stack([0.1 * t, 1.3 + 0 * t, 0.4 + 0 * t], axis=1))
    path = old.save(tmp_path / "old.take.jsonl")
    assert json.loads(path.read_text().splitlines()[0])["version"] == 1
    back = Take.load(path)
    assert back.tracks is None and len(back) == 31
    export(back, tmp_path / "old.csv", fps=FPS)


def test_take_info_lists_the_tracks(take):
    res = subprocess.run([sys.executable, "-m", "puppet", "take", "info", str(take.path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = [x for x in res.stdout.splitlines() if x.startswith("track")]
    assert len(lines) == 2 and "body" in lines[0] and "181 samples" in lines[0]
    assert "arm" in lines[1] and f"{len(take.tracks[1].times)} samples" in lines[1] and "gap" in lines[1]


def test_a_rig_without_a_layer_for_a_track_is_one_line_exit_2_and_muting_it_leaves_its_motion_out(take, tmp_path):
    # A track no layer follows would silently drop its motion from the export.
    lr = take.rig.copy()
    lr.remove_layer("arm")
    edited = tmp_path / "no-arm.json"
    lr.save(edited)
    out = tmp_path / "out.csv"
    res = subprocess.run([sys.executable, "-m", "puppet", "export", str(take.path), "--out", str(out),
                          "--rig", str(edited)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "'arm'" in res.stderr and "mute" in res.stderr
    assert "Traceback" not in res.stderr and not out.exists()
    # what the message says to do works: the layer kept and muted, its joints fall to the rest pose
    muted = take.rig.copy()
    muted.layer("arm").muted = True
    got = take.poses(rig=muted, fps=FPS)
    j = muted.skeleton.index("r_elbow")
    rest = np.broadcast_to(muted.skeleton.rest_rotations[j], got.rotations[:, j].shape)
    np.testing.assert_allclose(got.rotations[:, j], rest, atol=1e-9)
