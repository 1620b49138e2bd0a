"""Batches evaluated into arrays the caller keeps (``out=``, :class:`puppet.engine.scratch.Scratch`).

A whole take is re-evaluated after every key edit; filling the same arrays again must give
exactly what fresh arrays give, whatever they held before, and a result kept from an
earlier call must not change when the arrays are filled again.
"""

from __future__ import annotations

import numpy as np
import pytest

from puppet import Pose
from puppet.engine.scratch import Scratch
from puppet.layers import LayeredRig

ARM = ("r_shoulder", "r_elbow", "r_wrist")


def _path(n, shift=0.0):
    t = np.linspace(0, 2 * np.pi, n)
    return np.stack([0.35 * np.sin(t + shift), 1.3 + 0.15 * np.cos(0.7 * t), 0.4 + 0.05 * np.sin(0.3 * t)], 1)


def _garbage(pose):
    pose.root[...] = np.nan
    pose.rotations[...] = 1e300
    return pose


def _layered(wave, modes=("override", "override")):
    lr = LayeredRig(wave.skeleton)
    body = lr.add_layer("body", [j for j in wave.skeleton.joints if j not in ARM], mode=modes[0])
    arm = lr.add_layer("arm", ARM, mode=modes[1])
    for key in wave.keys:
        body.rig.set_key(key.position, key.pose)
        arm.rig.set_key(key.position * (1, 1.05, 1), key.pose)
    return lr


def test_a_rig_fills_the_pose_it_is_given_exactly_as_a_fresh_one(wave):
    xs = _path(700)
    n, m = len(xs), len(wave.skeleton)
    out = _garbage(Pose(np.empty((n, 3)), np.empty((n, m, 3, 3)), copy=False))
    fresh = wave.poses_at(xs)
    got = wave.poses_at(xs, out=out)
    assert got is out
    np.testing.assert_array_equal(out.root, fresh.root)
    np.testing.assert_array_equal(out.rotations, fresh.rotations)
    # Masked rigs (rest outside the mask) and IK rigs fill it too.
    masked = wave.copy()
    masked.set_mask(ARM)
    np.testing.assert_array_equal(masked.poses_at(xs, out=_garbage(out)).rotations, masked.poses_at(xs).rotations)
    ik = wave.copy()
    ik.set_ik("r_wrist")
    want = ik.poses_at(xs)
    got = ik.poses_at(xs, out=_garbage(out))
    np.testing.assert_array_equal(got.rotations, want.rotations)
    np.testing.assert_array_equal(got.root, want.root)


def test_masked_rows_go_into_the_arrays_given(wave):
    rig = wave.copy()
    rig.set_mask(ARM)
    xs = _path(300)
    root, rot = np.full((300, 3), np.nan), np.full((300, 3, 3, 3), np.nan)
    want = rig.masked_poses_at(xs)
    got = rig.masked_poses_at(xs, out=(root, rot))
    assert got[0] is root and got[1] is rot
    np.testing.assert_array_equal(rot, want[1])
    np.testing.assert_array_equal(root, want[0])


@pytest.mark.parametrize("bad", [
    lambda n, k: (np.empty((n, 3)), np.empty((n + 1, k, 3, 3))),
    lambda n, k: (np.empty((n, 3)), np.empty((n, k, 3, 3), dtype=np.float32)),
    lambda n, k: (np.empty((n, 3)), np.empty((n, k, 3, 3), order="F")),
    lambda n, k: (np.empty((n, 3)), np.broadcast_to(np.empty((1, k, 3, 3)), (n, k, 3, 3))),
    lambda n, k: (np.empty((n, 4)), np.empty((n, k, 3, 3))),
])
def test_a_bad_out_is_one_line_naming_out(wave, bad):
    xs = _path(50)
    m = len(wave.skeleton)
    root, rot = bad(50, m)
    with pytest.raises(ValueError, match=r"^out: must be writeable C-contiguous float64 arrays of shapes "
                                         r"\(50, 3\) and \(50, 17, 3, 3\)$"):
        wave.masked_poses_at(xs, out=(root, rot))


def test_a_bad_out_pose_is_one_line_naming_out(wave):
    xs = _path(50)
    m = len(wave.skeleton)
    frozen = Pose(np.empty((50, 3)), np.empty((50, m, 3, 3)), copy=False)
    frozen.rotations.flags.writeable = False
    for bad in (Pose(np.empty((50, 3)), np.empty((50, m + 1, 3, 3)), copy=False),
                Pose(np.empty((49, 3)), np.empty((49, m, 3, 3)), copy=False), frozen):
        with pytest.raises(ValueError, match=r"^out: must be writeable C-contiguous float64 arrays of shapes "
                                             r"\(50, 3\) and \(50, 17, 3, 3\)$"):
            wave.poses_at(xs, out=bad)
        with pytest.raises(ValueError, match=r"^out: must be a Pose of 50 poses of 17 joints in writeable "
                                             r"C-contiguous float64 arrays$"):
            _layered(wave).poses_at(np.stack([xs, xs]), out=bad)


@pytest.mark.parametrize("modes", [("override", "override"), ("override", "additive"), ("additive", "override")])
def test_a_layered_rig_filled_again_after_an_edit_is_a_fresh_evaluation_and_leaves_kept_results(wave, modes):
    lr = _layered(wave, modes)
    n, m = 900, len(wave.skeleton)
    hs = np.stack([_path(n), _path(n, 0.7)])
    work = Scratch()
    out = Pose(np.empty((n, 3)), np.empty((n, m, 3, 3)), copy=False)
    first = lr.poses_at(hs, out=_garbage(out), work=work)
    assert first is out
    fresh = lr.poses_at(hs)
    np.testing.assert_array_equal(first.rotations, fresh.rotations)
    np.testing.assert_array_equal(first.root, fresh.root)
    held = {k: a for k, a in work._arrays.items()}
    kept = fresh.rotations.copy()
    arm = lr.layer("arm").rig
    arm.move_key(1, arm.keys[1].position + (0.0, 0.0, 0.2))
    again = lr.poses_at(hs, out=out, work=work)
    np.testing.assert_array_equal(again.rotations, lr.poses_at(hs).rotations)
    assert np.abs(again.rotations - kept).max() > 1e-3  # the edit shows
    np.testing.assert_array_equal(fresh.rotations, kept)  # a fresh result is its own
    assert all(work._arrays[k] is a for k, a in held.items())  # the layers' arrays were reused
    assert not np.shares_memory(again.rotations, fresh.rotations)


def test_scratch_hands_out_the_same_array_until_the_shape_changes():
    s = Scratch()
    a = s.array("x", (4, 3))
    assert s.array("x", (4, 3)) is a
    b = s.array("x", (5, 3))
    assert b is not a and b.shape == (5, 3) and b.flags.c_contiguous and b.dtype == np.float64
    p = s.pose("poses", 5, 2)
    assert p.root.shape == (5, 3) and p.rotations.shape == (5, 2, 3, 3)
    assert s.pose("poses", 5, 2).rotations is p.rotations
    assert s.nbytes == b.nbytes + p.root.nbytes + p.rotations.nbytes
    s.clear()
    assert s.nbytes == 0 and s.array("x", (5, 3)) is not b
