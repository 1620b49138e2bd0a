"""Poses are computed from the trajectory, now, by the rig given: non-destructive editing."""

from __future__ import annotations

import numpy as np
import pytest

from puppet import rotation as R
from puppet.errors import PuppetError
from puppet.export import export
from puppet.export.bvh import motion_matrix
from puppet.export.frames import Frames
from puppet.takes import Take, TakeWriter


def test_poses_are_the_rigs_poses_at_the_recorded_handles(take, rig):
    poses = take.poses()
    expect = rig.poses_at(take.handles)
    np.testing.assert_allclose(poses.rotations, expect.rotations, atol=1e-12)
    np.testing.assert_allclose(poses.root, expect.root, atol=1e-12)


def test_editing_a_key_after_recording_changes_the_export(tmp_path, take_file, helpers):
    take = Take.load(take_file)
    before = take.poses(fps=30)
    edited = take.rig.copy()
    sk = edited.skeleton
    i = edited.nearest_key([1.0, 1.0, 0.0])
    edited.set_key(edited.keys[i].position, helpers.key_pose(sk, 1.0, 1.2, -0.4, 0.2))
    edited_path = tmp_path / "edited.rig.json"
    edited.save(edited_path)

    after = take.poses(rig=edited, fps=30)
    _, handles = take.resample(30)
    np.testing.assert_allclose(after.rotations, edited.poses_at(handles).rotations, atol=1e-12)
    moved = np.degrees(R.angle_between(before.rotations, after.rotations)).max()
    assert moved > 10

    # The take file itself is untouched, and re-exporting with the edited rig file shows the edit.
    assert Take.load(take_file).poses(fps=30).allclose(before)
    from puppet.engine.rig import Rig

    export(take, tmp_path / "orig.csv")
    export(take, tmp_path / "edit.csv", rig=Rig.load(edited_path))
    a = np.genfromtxt(tmp_path / "orig.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "edit.csv", delimiter=",", names=True)
    assert np.abs(a["upper_rx"] - b["upper_rx"]).max() > 10
    np.testing.assert_allclose(a["handle_x"], b["handle_x"])


def test_key_changes_during_the_take_apply_where_they_happened(tmp_path, rig, helpers):
    t, h = helpers.sweep(120)
    sk = rig.skeleton
    new_pose = helpers.key_pose(sk, -1.0, 0.9, 0.2)
    path = tmp_path / "live-edit.take.jsonl"
    with TakeWriter(path, rig) as w:
        for i in range(len(t)):
            if i == 60:
                w.key_set(t[i], len(rig), [0.0, 1.2, 0.3], new_pose)
            if i == 90:
                w.add_event(t[i], "settings", kernel="cubic")
            w.add_sample(t[i], h[i])
    take = Take.load(path)
    h = take.handles  # as stored (to the micrometre)
    poses = take.poses()
    first = rig.poses_at(h[:60])
    np.testing.assert_allclose(poses.rotations[:60], first.rotations, atol=1e-12)
    later = rig.copy()
    later.set_key([0.0, 1.2, 0.3], new_pose)
    np.testing.assert_allclose(poses.rotations[60:90], later.poses_at(h[60:90]).rotations, atol=1e-12)
    later.kernel = "cubic"
    np.testing.assert_allclose(poses.rotations[90:], later.poses_at(h[90:]).rotations, atol=1e-12)
    final = take.final_rig()
    assert len(final) == len(rig) + 1 and final.kernel == "cubic"
    # The embedded rig is the one at the start of the take.
    assert len(take.rig) == len(rig)


def test_bad_key_event_names_the_event(tmp_path, rig):
    path = tmp_path / "bad-event.take.jsonl"
    with TakeWriter(path, rig) as w:
        w.add_sample(0.0, [0, 1, 0])
        w.add_event(0.1, "key_removed", index=42)
        w.add_sample(0.2, [0, 1, 0])
    with pytest.raises(PuppetError, match=r"bad-event.take.jsonl: events\[0\] \(key_removed at t=0.1\)"):
        Take.load(path).poses()


def test_root_motion_places_the_character_and_its_handle(rig, helpers):
    t, h = helpers.sweep(50)
    roots = np.stack([np.linspace(0, 2, 50), np.linspace(0, -1, 50), np.linspace(0, 3.0, 50)], 1)
    take = Take.from_arrays(rig, t, h, roots)
    poses = take.poses()
    local = rig.poses_at(h)
    ground = np.zeros((50, 4, 4))
    ground[:, :3, :3] = R.rot_y(roots[:, 2])
    ground[:, :3, 3] = np.stack([roots[:, 0], np.zeros(50), roots[:, 1]], 1)
    ground[:, 3, 3] = 1
    sk = rig.skeleton
    # World joints = ground placement · the rig's own world joints.
    np.testing.assert_allclose(sk.world(poses), ground[:, None] @ sk.world(local), atol=1e-12)
    wh = take.world_handles()
    np.testing.assert_allclose(wh, (ground[:, :3, :3] @ h[:, :, None])[..., 0] + ground[:, :3, 3], atol=1e-12)


def test_resampling_interpolates_and_holds_across_device_gaps(rig):
    t = np.array([0.0, 0.1, 0.2, 1.0, 1.1])
    h = np.array([[0, 1, 0], [1, 1, 0], [2, 1, 0], [3, 1, 0], [4, 1, 0]], float)
    take = Take.from_arrays(rig, t, h, events=[{"t": 0.25, "event": "gap_start"}, {"t": 0.95, "event": "gap_end"}])
    times, handles = take.resample(20)
    assert len(times) == 23 and times[-1] == pytest.approx(1.1)
    np.testing.assert_allclose(handles[:5, 0], [0, 0.5, 1, 1.5, 2])
    # During the gap the handle held (as it did live), then it moves on.
    np.testing.assert_allclose(handles[5:20, 0], 2.0)
    np.testing.assert_allclose(handles[21:, 0], [3.5, 4.0])
    assert take.gaps() == [(0.25, 0.95)]


def test_heading_is_interpolated_the_short_way_round(rig):
    t = np.array([0.0, 1.0])
    roots = np.array([[0, 0, np.pi - 0.1], [0, 0, -np.pi + 0.1]])
    take = Take.from_arrays(rig, t, [[0, 1, 0], [0, 1, 0]], roots)
    _, r = take.sample_at([0.5])
    assert abs(np.cos(r[0, 2]) - (-1.0)) < 1e-9  # through π, not through 0


def test_frames_agree_across_formats(take):
    f = Frames(take, 24)
    assert len(f) == len(take.frame_times(24))
    m = motion_matrix(f)
    np.testing.assert_allclose(m[:, :3], f.poses.root)
    q = f.quaternions
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(R.from_quaternion(q), R.orthonormalize(f.poses.rotations, "polar"), atol=1e-9)
    assert np.all(np.sum(q[1:] * q[:-1], axis=-1) >= 0)


def test_chain_skeleton_fixture_is_valid(helpers):
    sk = helpers.chain_skeleton()
    assert len(sk) == 5 and sk.children(0) == [1]


def test_export_of_poses_made_elsewhere(tmp_path, take, rig):
    """Poses computed by another model (e.g. a walk's stance rigs) export as given."""
    from bvh import Bvh

    n = len(take.frame_times(30))
    rest = rig.skeleton.rest_pose()
    poses = type(rest)(np.tile(rest.root, (n, 1)) + [[0.0, 0.0, 0.01 * i] for i in range(n)],
                       np.tile(rest.rotations, (n, 1, 1, 1)))
    doc = Bvh(export(take, tmp_path / "given.bvh", poses=poses).read_text())
    values = np.array([[float(v) for v in frame] for frame in doc.frames])
    np.testing.assert_allclose(values[:, 3:], 0.0, atol=1e-6)
    np.testing.assert_allclose(values[:, 2], 0.01 * np.arange(n), atol=1e-6)
    with pytest.raises(ValueError, match="one per frame at 30 fps"):
        export(take, tmp_path / "bad.bvh", poses=poses[:3])


@pytest.mark.slow
def test_key_set_keeps_the_performers_key_order(tmp_path, rig, helpers):
    """A key replaced in the middle of the list (recorded as removed + set at its index)
    stays at that index, so a later event naming that index hits the same key."""
    sk = rig.skeleton
    pos1 = rig.keys[1].position.copy()
    new_pose = helpers.key_pose(sk, 0.9, -0.9)
    path = tmp_path / "order.take.jsonl"
    with TakeWriter(path, rig) as w:
        w.add_sample(0.0, [0.2, 1.0, 0.1])
        w.add_event(0.1, "key_removed", index=1)
        w.key_set(0.1, 1, pos1, new_pose)
        w.add_sample(0.2, [0.2, 1.0, 0.1])
        w.add_event(0.3, "key_moved", index=1, position=[1.0, 1.2, 0.0])
        w.add_sample(0.4, [0.2, 1.0, 0.1])
    take = Take.load(path)
    final = take.final_rig()
    assert len(final) == len(rig)
    np.testing.assert_allclose(final.keys[1].position, [1.0, 1.2, 0.0])
    assert final.keys[1].pose.allclose(new_pose)
    np.testing.assert_allclose(final.keys[4].position, rig.keys[4].position)
    expect = rig.copy()
    expect.set_key_pose(1, new_pose)
    expect.move_key(1, [1.0, 1.2, 0.0])
    np.testing.assert_allclose(take.poses().rotations[2], expect.pose_at(take.handles[2]).rotations, atol=1e-12)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(
    dts=st.lists(st.floats(0.001, 0.2), min_size=2, max_size=30),
    seed=st.integers(0, 2**31 - 1),
    fps=st.sampled_from([12.0, 24.0, 30.0, 60.0, 120.0]),
)
def test_resampling_stays_between_neighbouring_samples(dts, seed, fps):
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(dts)])
    h = rng.uniform(-1, 1, (len(t), 3))
    take = Take.from_arrays({"format": "puppet-rig", "version": 1}, t, h)
    # At the sample times, the samples themselves.
    got, _ = take.sample_at(t)
    np.testing.assert_allclose(got, h, atol=1e-12)
    times, frames = take.resample(fps)
    assert times[0] == t[0] and times[-1] <= t[-1] + 1e-9 and t[-1] - times[-1] < 1 / fps
    j = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    lo = np.minimum(h[j], h[j + 1]) - 1e-12
    hi = np.maximum(h[j], h[j + 1]) + 1e-12
    assert np.all((frames >= lo) & (frames <= hi))


def test_poses_fill_the_arrays_given_as_fresh_ones_would_be(tmp_path, rig, helpers):
    from puppet import Pose

    t, h = helpers.sweep(9000)  # longer than a chunk of the evaluation
    roots = np.stack([np.linspace(0, 2, 9000), np.linspace(0, -1, 9000), np.linspace(0, 3.0, 9000)], 1)
    path = tmp_path / "edit.take.jsonl"
    with TakeWriter(path, rig) as w:
        for i in range(len(t)):
            if i == 5000:
                w.add_event(t[i], "settings", kernel="cubic")  # a rig change: two stretches
            w.add_sample(t[i], h[i])
    for take in (Take.load(path), Take.from_arrays(rig, t, h, roots)):
        for fps in (None, 47.0):
            want = take.poses(fps=fps)
            n, m = want.rotations.shape[:2]
            out = Pose(np.full((n, 3), np.nan), np.full((n, m, 3, 3), np.nan), copy=False)
            assert take.poses(fps=fps, out=out) is out
            np.testing.assert_array_equal(out.rotations, want.rotations)
            np.testing.assert_array_equal(out.root, want.root)
            with pytest.raises(ValueError, match="out: must be a Pose of"):
                take.poses(fps=fps, out=Pose(np.empty((n + 1, 3)), np.empty((n + 1, m, 3, 3)), copy=False))
