"""A walking body as a layer (paper §3.2): one device steers the walk, a tracker on a pty waves the arm.

The walking layer places the character and poses the legs; the arm layer overrides its joints on top. The take
holds both tracks (the walk's with its placements and footfalls); replayed and exported, the planted foot does not
slide (measured as the single-rig walk tests do: ≤ 1 mm per stance).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from live.helpers_live import ARM, TRACKER_CONFIG, ahead_then_left, steering, walk_and_wave
from puppet import devices, rigs
from puppet.layers import LayeredRig, LayerError
from puppet.session.layered import LayeredSession
from puppet.takes import Take

FEET = ("l_ankle", "r_ankle")


def stance_slide(sk, poses, sides) -> float:
    """Largest distance a stance foot moves while it is planted (metres)."""
    pos = sk.positions(poses)
    feet = [sk.index(f) for f in FEET]
    worst, start = 0.0, 0
    for i in range(1, len(sides) + 1):
        if i == len(sides) or sides[i] != sides[start]:
            seg = pos[start:i, feet[sides[start]]]
            worst = max(worst, float(np.abs(seg - seg[0]).max()))
            start = i
    return worst


@pytest.mark.slow
def test_walk_with_one_device_while_a_tracker_waves_the_arm(sims, tmp_path):
    arm_tracker = sims("ttyARM", stations=(1,))
    lr = walk_and_wave()
    path = tmp_path / "walkwave.take.jsonl"
    devs = [steering(ahead_then_left), devices.open(f"tracker:fastrak:{arm_tracker.path}")]
    session = LayeredSession(devs, lr, TRACKER_CONFIG)
    frames = []
    session.add_listener(frames.append)
    try:
        session.start_pass(path=path)
        deadline = time.monotonic() + 30
        while not session.ended[0] and time.monotonic() < deadline:
            session.step(0.01)
        take = session.finish_pass()
    finally:
        session.close()
    assert session.ended[0]
    sk = lr.skeleton
    walker = session.walkers[0].walker
    # Live: the body went where it was steered, round to the left, in steps.
    assert walker.placement[1] > 2.0 and walker.placement[0] > 0.3 and walker.steps >= 4
    # The arm's joints are the arm layer's at its handle, on top of the walking body.
    last = frames[-1]
    want_arm = lr.layer("arm").rig.pose_at(last.handles[1])
    for name in ARM:
        np.testing.assert_allclose(last.pose.rotations[sk.index(name)], want_arm.rotations[sk.index(name)],
                                   atol=1e-12)
    body_pose = session.walkers[0].pose
    for name in ("pelvis", "l_knee", "r_hip", "spine"):
        np.testing.assert_allclose(last.pose.rotations[sk.index(name)], body_pose.rotations[sk.index(name)],
                                   atol=1e-12)
    np.testing.assert_allclose(last.pose.root, body_pose.root, atol=1e-12)  # placed by the walk
    # The take: the walking track with its placements and footfalls, the arm's from the tracker.
    back = Take.load(path)
    body, arm = back.tracks
    assert body.walk == {"feet": list(FEET)} and body.placements is not None
    assert len(body.stances) >= 4 and any(m for _, m in body.stances)
    assert len(arm.times) > 50 and np.ptp(arm.handles, axis=0).max() > 1e-3
    np.testing.assert_allclose(body.placements[-1], walker.placement, atol=1e-5)
    assert [m for _, m in take.tracks[0].stances] == [m for _, m in body.stances]
    np.testing.assert_allclose([t for t, _ in take.tracks[0].stances], [t for t, _ in body.stances], atol=1e-6)
    # Replayed at every sample of either track, the planted foot stays put (≤ 1 mm per stance).
    times = back.times
    poses = back.poses()
    assert stance_slide(sk, poses, body.sides_at(times)) <= 1e-3
    # and the arm is the tracker's all along
    j = [sk.index(n) for n in ARM]
    arm_only = lr.layer("arm").rig.poses_at(arm.sample_at(times))
    np.testing.assert_allclose(poses.rotations[:, j], arm_only.rotations[:, j], atol=1e-12)
    # Exported (CSV at 60 fps): the composited positions, the foot still planted.
    from puppet.export import export

    out = export(back, tmp_path / "walkwave.csv", fps=60)
    table = np.genfromtxt(out, delimiter=",", names=True)
    frame_t = table["time"] + back.times[0]  # the CSV's time starts at the first sample
    pos = np.stack([np.stack([table[f"{f}_x"], table[f"{f}_y"], table[f"{f}_z"]], axis=1) for f in FEET], axis=1)
    sides = body.sides_at(frame_t)
    worst, start = 0.0, 0
    for i in range(1, len(sides) + 1):
        if i == len(sides) or sides[i] != sides[start]:
            seg = pos[start:i, sides[start]]
            worst = max(worst, float(np.abs(seg - seg[0]).max()))
            start = i
    assert worst <= 1e-3, f"the planted foot slides {worst * 1e3:.2f} mm in the export"
    assert float(np.hypot(table["root_x"][-1], table["root_z"][-1])) > 2.0  # the export walks too


def test_a_walking_layer_must_place_the_character(tmp_path):
    lr = walk_and_wave()
    lr.layer("body").rig.set_mask([j for j in lr.skeleton.joints if j != "pelvis"])
    with pytest.raises(LayerError, match=r"layer 'body': a walking layer places the character.*'pelvis'"):
        lr.check()
    lr = walk_and_wave()
    lr.layer("body").rig.set_ik(None)
    with pytest.raises(LayerError, match=r"layer 'body': a walking layer needs a walking rig"):
        lr.check()
    lr = walk_and_wave()
    lr.layer("arm").walk = True
    with pytest.raises(LayerError, match=r"layer 'arm': layer 'body' already walks"):
        lr.check()


def test_a_walking_layer_saves_and_loads(tmp_path):
    lr = walk_and_wave()
    lr.save(tmp_path / "ww.json")
    back = LayeredRig.load(tmp_path / "ww.json")
    assert back.layer("body").walk and not back.layer("arm").walk
    assert '"walk": true' in (tmp_path / "ww.json").read_text()
    plain = LayeredRig.from_rig(rigs.load("walk"))
    assert "walk" not in plain.to_dict()  # plain rigs save unchanged


def test_a_pass_over_a_walking_take_plays_the_walk_back(tmp_path):
    from puppet.takes.layered import Track, walking_poses
    from puppet.walk import demo_walk

    w = demo_walk(seconds=2.0, fps=60.0)
    starts = np.flatnonzero(np.r_[True, np.diff(w.plants) != 0])
    stances = [(float(w.times[i]), bool(w.stance[i])) for i in starts]
    lr = walk_and_wave()
    lr.layer("arm").source = "mouse"
    body = Track("body", w.times, w.local_handles, "device=1", None, [], w.placements, stances, {"feet": list(FEET)})
    session = LayeredSession([], lr, TRACKER_CONFIG, playback={"body": body})
    frames = []
    session.add_listener(frames.append)
    session.start_pass(["arm"], path=tmp_path / "pass2.take.jsonl")
    session.set_handle("arm", np.array([0.1, 0.6, 0.3]))
    while session.take_time() < 1.9 and sum(f.kind == "playback" for f in frames) < 12:
        session.step(0.01)
        time.sleep(0.005)
    take = session.finish_pass()
    played = [f for f in frames if f.kind == "playback"]
    assert len(played) >= 3
    for f in played[::5]:  # the walk as recorded, placed on the ground, under the mouse's arm
        want = walking_poses(lr.layer("body").rig, body, [f.t])
        np.testing.assert_allclose(f.pose.root, want.root[0], atol=1e-9)
        np.testing.assert_allclose(f.pose.rotations[lr.skeleton.index("l_knee")],
                                   want.rotations[0, lr.skeleton.index("l_knee")], atol=1e-9)
    back = Take.load(take.path)
    copied, arm = back.tracks
    np.testing.assert_allclose(copied.placements, body.placements, atol=1e-6)
    assert [m for _, m in copied.stances] == [m for _, m in stances] and copied.walk == {"feet": list(FEET)}
    assert len(arm.times) == 2 and np.allclose(arm.handles[-1], (0.1, 0.6, 0.3))  # its start, then the move
    assert stance_slide(lr.skeleton, back.poses(), copied.sides_at(back.times)) <= 1e-3
    from puppet.cli.capture import root_text, take_summary

    summary = take_summary(back)  # what take info and replay say
    assert summary["tracks"][0]["walk"] and summary["tracks"][0]["footfalls"] == len(stances)
    assert root_text(summary).startswith("moved") and summary["root_path_m"] > 0.5


@pytest.mark.slow
def test_cli_walk_marks_the_lowest_layer_and_records_the_walk(tmp_path, monkeypatch, capsys):
    from pathlib import Path

    from puppet.cli.live import main

    repo = Path(__file__).resolve().parents[2]
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    lr = walk_and_wave()
    lr.layer("body").walk = False  # --walk says it
    rig = tmp_path / "ww.json"
    lr.save(rig)
    take = tmp_path / "cli.take.jsonl"
    steer = f"replay:{repo / 'devices/spacemouse/spacenavigator-wave.jsonl'}?speed=4"
    arm = f"replay:{repo / 'devices/fastrak/wave-ascii.jsonl'}?speed=4"
    rc = main(["live", "--rig", str(rig), "--walk", "--device", steer, "--device", arm, "--headless",
               "--duration", "2", "--record", str(take)])
    err = capsys.readouterr().err
    assert rc == 0, err
    back = Take.load(take)
    body, arm_track = back.tracks
    assert back.rig.layer("body").walk and body.placements is not None and body.walk == {"feet": list(FEET)}
    assert len(body.times) > 20 and len(arm_track.times) > 20
    assert stance_slide(lr.skeleton, back.poses(), body.sides_at(back.times)) <= 1e-3
    # a walking layer that does not hold the root: one line naming it, exit 2
    lr.layer("body").rig.set_mask([j for j in lr.skeleton.joints if j != "pelvis"])
    lr.save(rig)
    rc = main(["live", "--rig", str(rig), "--walk", "--device", steer, "--device", arm, "--headless",
               "--duration", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "layer 'body'" in err[0] and "places the character" in err[0], err
