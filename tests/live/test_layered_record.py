"""A first pass of a layered rig: every layer recorded at once, written as it goes, repaired after a crash,
and the composited pose sent over OSC / VMC (live and replayed)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from live.helpers_live import TRACKER_CONFIG, layered_wave
from puppet import devices
from puppet.cli.live import main
from puppet.devices.devlog import LogReader
from puppet.engine.rotation import to_quaternion
from puppet.session.layered import LayeredSession
from puppet.takes import Take, repair


def _sent(sim, station):
    return np.array([e.position for e in sim.sent if e.station == station])


def _near_sent(handles, sent):
    """Largest distance of a recorded handle from the nearest position the station sent (m)."""
    return float(np.abs(sent[None] - handles[:, None]).max(axis=2).min(axis=1).max())


def test_a_first_pass_records_every_layer_and_writes_as_it_goes(sims, tmp_path):
    sim = sims(stations=(1, 2))
    lr = layered_wave()
    path = tmp_path / "first.take.jsonl"
    device = devices.open(f"tracker:fastrak:{sim.path}")
    session = LayeredSession([device], lr, TRACKER_CONFIG)
    try:
        session.start_pass(path=path)  # no playback: every layer is recorded
        deadline = time.monotonic() + 60  # a guard against hanging: 120 samples come in 1 s unloaded
        while session.samples < 120 and time.monotonic() < deadline:
            session.step(0.01)
        time.sleep(0.3)  # the writer's thread flushes at least every 0.1 s
        on_disk = path.read_text().splitlines()
        assert any('"track":0' in x for x in on_disk) and any('"track":1' in x for x in on_disk)
        session.marker("cue")
        take = session.finish_pass()
    finally:
        session.close()
    sim.stop()  # it notes a record after writing it: all noted now
    back = Take.load(path)
    assert [t.layer for t in back.tracks] == ["body", "arm"]
    body, arm = back.tracks
    assert len(body.times) > 40 and len(arm.times) > 40
    assert _near_sent(body.handles, _sent(sim, 1)) < 1e-5 and _near_sent(arm.handles, _sent(sim, 2)) < 1e-5
    assert [m.data["label"] for m in back.markers()] == ["cue"]
    assert [t.device["spec"] for t in back.tracks] == [f"tracker:fastrak:{sim.path}"] * 2
    # The rewritten take is in time order and holds what was recorded.
    times = [float(x.split('"t":')[1].split(",")[0]) for x in path.read_text().splitlines()[1:]]
    assert times == sorted(times)
    np.testing.assert_allclose(back.tracks[1].handles, take.tracks[1].handles, atol=1e-6)
    # Its poses are the composition of both layers at their tracks' handles.
    poses = back.poses()
    hs = np.stack([t.sample_at(back.times) for t in back.tracks])
    np.testing.assert_allclose(poses.rotations, lr.poses_at(hs).rotations, atol=1e-12)


def test_a_layered_take_cut_by_a_crash_is_repaired_track_by_track(tmp_path):
    from puppet.takes.layered import LayeredTakeWriter, Track

    lr = layered_wave()
    path = tmp_path / "cut.take.jsonl"
    empty = [Track("body", np.zeros(0), np.zeros((0, 3)), "station=1"),
             Track("arm", np.zeros(0), np.zeros((0, 3)), "station=2")]
    writer = LayeredTakeWriter(path, lr, empty)
    for i in range(48):
        writer.add_track_sample(i % 2, i * 0.01, (0.01 * i, 0.6, 0.2))
    writer.add_track_event(1, 0.3, "gap_start")
    writer.add_event(0.35, "marker", label="x")
    for i in range(48, 50):
        writer.add_track_sample(i % 2, i * 0.01, (0.01 * i, 0.6, 0.2))
    writer.close()
    data = path.read_bytes()
    lines = data.split(b"\n")
    damaged = b"\n".join(lines[:10] + [b'{"t": 0.1, "track": 0, "hand'] + lines[10:])
    path.write_bytes(damaged[:-25])  # a damaged line in the middle, the last line cut
    with pytest.raises(Exception, match=r"cut\.take\.jsonl:11: .*repair"):
        Take.load(path)
    report = repair(path)
    assert report.changed and report.truncated and [n for n, _ in report.dropped_lines] == [11]
    assert report.tracks == (("body", 25), ("arm", 24)) and report.events == 1
    assert "body 25, arm 24" in report.summary()
    back = Take.load(path)
    assert not back.truncated and [len(t.times) for t in back.tracks] == [25, 24]
    assert back.tracks[1].gaps == [(0.3, back.tracks[1].times[-1])]
    np.testing.assert_allclose(back.tracks[0].handles[:, 0], 0.01 * np.arange(0, 50, 2), atol=1e-9)
    assert (tmp_path / "cut.take.jsonl.orig").read_bytes() == damaged[:-25]
    assert repair(path).changed is False


@pytest.mark.slow
def test_cli_first_pass_killed_with_sigkill_keeps_every_track(sims, tmp_path, no_user_config):
    sim = sims(stations=(1, 2))
    rig = tmp_path / "two.json"
    layered_wave().save(rig)
    take = tmp_path / "killed.take.jsonl"
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "config"))
    proc = subprocess.Popen([sys.executable, "-m", "puppet", "live", "--rig", str(rig), "--device",
                             f"tracker:fastrak:{sim.path}", "--headless", "--record", str(take)],
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            text = take.read_text() if take.exists() else ""
            if text.count('"track":0') > 30 and text.count('"track":1') > 30:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode() if proc.stderr else ""
    res = subprocess.run([sys.executable, "-m", "puppet", "take", "repair", str(take)], capture_output=True,
                         text=True, timeout=60, env=env)
    assert res.returncode == 0, res.stderr
    assert "body" in res.stdout + res.stderr and "arm" in res.stdout + res.stderr
    sim.stop()  # it notes a record after writing it: all noted now
    back = Take.load(take)
    body, arm = back.tracks
    assert len(body.times) > 30 and len(arm.times) > 30
    assert _near_sent(body.handles, _sent(sim, 1)) < 1e-5 and _near_sent(arm.handles, _sent(sim, 2)) < 1e-5
    out = tmp_path / "killed.csv"
    res = subprocess.run([sys.executable, "-m", "puppet", "export", str(take), "--out", str(out)],
                         capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr
    assert out.stat().st_size > 0
    # The raw device log was kept too, up to the kill (each chunk handed to the system as it came), and
    # replayed into the rig it makes the take again: every sample the take kept, the same.
    log = tmp_path / "killed.devlog.jsonl"
    assert back.devlogs == [log] and LogReader(log).chunks()
    again = tmp_path / "again.take.jsonl"
    res = subprocess.run([sys.executable, "-m", "puppet", "replay", str(log), "--rig", str(rig), "--headless",
                          "--speed", "0", "--record", str(again)], capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr
    for kept, made in zip(back.tracks, Take.load(again).tracks):
        n = len(kept.times)
        assert len(made.times) >= n
        np.testing.assert_allclose(made.times[:n], kept.times, atol=2.5e-6)
        np.testing.assert_allclose(made.handles[:n], kept.handles, atol=1e-9)


def _osc_local(messages, sk):
    """{joint: (position, quaternion wxyz)} of one /puppet frame."""
    local = {}
    for m in messages:
        if m.address.startswith("/puppet/joint/"):
            local[m.address.rsplit("/", 1)[1]] = (np.array(m.params[:3]), np.array(m.params[3:]))
    return local


def _same_rotation(q, r):
    return min(np.abs(q - r).max(), np.abs(q + r).max())


@pytest.mark.slow
def test_cli_first_pass_sends_the_composited_pose(sims, tmp_path, no_user_config, capsys):
    from streaming.receiver import Receiver, bundle_messages

    sim = sims(stations=(1, 2))
    lr = layered_wave()
    rig = tmp_path / "two.json"
    lr.save(rig)
    take = tmp_path / "sent.take.jsonl"
    with Receiver() as osc, Receiver() as vmc:
        rc = main(["live", "--rig", str(rig), "--device", f"tracker:fastrak:{sim.path}", "--headless",
                   "--duration", "1.5", "--record", str(take), "--send", f"osc://127.0.0.1:{osc.port}",
                   "--send", f"vmc://127.0.0.1:{vmc.port}"])
        err = capsys.readouterr().err
        assert rc == 0, err
        back = Take.load(take)
        n = sum(len(t.times) for t in back.tracks)
        osc.wait(n + 3)
        vmc.wait(n)
        packets = osc.packets()
        vframes = vmc.packets()
    assert f"sending to osc://127.0.0.1:{osc.port}, vmc://127.0.0.1:{vmc.port}" in err
    frames = [p for p in packets if type(p).__name__ == "OscBundle"]
    events = [p.params for p in packets if type(p).__name__ == "OscMessage"]
    assert events == [["record_start", str(take)], ["record_stop", str(take)], ["end"]]
    assert len(frames) == n and len(vframes) == n
    # Every frame carries every layer's handle (/puppet/layer/handle, in layer order) beside /puppet/handle,
    # the moving layer's: the pose is their composition, and each is a sample its layer's track recorded
    # (or, before its first, where the layer started). Samples that came in one chunk share a time, so frames
    # are checked by what they carry rather than matched to the take's lines in order.
    sk = lr.skeleton
    checked = 0
    arm_from_arm = 0
    for frame in frames:
        msgs = bundle_messages(frame)
        per_layer = [m for m in msgs if m.address == "/puppet/layer/handle"]
        assert [m.params[0] for m in per_layer] == ["body", "arm"]
        handles = np.array([m.params[1:] for m in per_layer])
        assert min(np.abs(msgs[0].params - h).max() for h in handles) < 1e-6  # /puppet/handle: the one that moved
        if not all(_near_sent(h[None], tr.handles) < 1e-5 for h, tr in zip(handles, back.tracks)):
            continue  # a layer not yet heard from
        want = lr.pose_at(handles).exact_rotations()
        local = _osc_local(msgs, sk)
        for name in ("spine", "r_elbow", "l_shoulder"):
            q = to_quaternion(want.rotations[sk.index(name)])
            assert _same_rotation(local[name][1], q) < 1e-5, name
        body_only = lr.layers[0].rig.pose_at(handles[1]).exact_rotations()
        if _same_rotation(to_quaternion(body_only.rotations[sk.index("r_elbow")]),
                          to_quaternion(want.rotations[sk.index("r_elbow")])) > 1e-4:
            arm_from_arm += 1
        checked += 1
    assert checked >= 0.9 * len(frames)
    assert checked >= 10 and arm_from_arm > 0.5 * checked  # (how many depends on the machine's speed)
    # VMC gets the same composited frames (its bones in Unity's frame).
    bones = {m.params[0] for m in bundle_messages(vframes[-1]) if m.address == "/VMC/Ext/Bone/Pos"}
    assert {"Hips", "RightLowerArm", "LeftUpperArm"} <= bones


@pytest.mark.slow
def test_replaying_a_layered_take_sends_its_composited_poses(tmp_path, no_user_config, capsys):
    from puppet.takes.layered import Track
    from streaming.receiver import Receiver, bundle_messages

    lr = layered_wave()
    t = np.linspace(0.0, 1.0, 31)
    body = Track("body", t, np.stack([0.1 * np.sin(3 * t), 0.6 + 0 * t, 0.2 + 0 * t], axis=1), "station=1")
    arm = Track("arm", t[::2] + 0.01, np.stack([0.0 * t[::2], 0.5 + 0.1 * t[::2], 0.3 + 0 * t[::2]], axis=1),
                "station=2")
    path = Take.from_tracks(lr, [body, arm]).save(tmp_path / "two.take.jsonl")
    take = Take.load(path)
    with Receiver() as osc:
        rc = main(["replay", str(path), "--headless", "--speed", "0", "--quiet", "--send",
                   f"osc://127.0.0.1:{osc.port}"])
        err = capsys.readouterr().err
        assert rc == 0, err
        assert osc.wait(len(take)) >= len(take)
        frames = [p for p in osc.packets() if type(p).__name__ == "OscBundle"]
    poses = take.poses().exact_rotations()
    sk = lr.skeleton
    assert len(frames) == len(take.times)
    for k, frame in enumerate(frames):
        per_layer = {m.params[0]: m.params[1:] for m in bundle_messages(frame) if m.address == "/puppet/layer/handle"}
        assert list(per_layer) == ["body", "arm"]
        for tr in take.tracks:  # every layer's handle at the frame, its track's
            np.testing.assert_allclose(per_layer[tr.layer], tr.sample_at([take.times[k]])[0], atol=1e-6)
        local = _osc_local(bundle_messages(frame), sk)
        for name in ("spine", "r_elbow"):
            q = to_quaternion(poses.rotations[k, sk.index(name)])
            assert _same_rotation(local[name][1], q) < 1e-5
    edited = tmp_path / "edited.json"
    lr2 = lr.copy()
    lr2.layer("arm").muted = True
    lr2.save(edited)
    with Receiver() as osc:
        rc = main(["replay", str(path), "--headless", "--speed", "0", "--quiet", "--rig", str(edited), "--send",
                   f"osc://127.0.0.1:{osc.port}"])
        assert rc == 0, capsys.readouterr().err
        assert osc.wait(len(take)) >= len(take)
        last = [p for p in osc.packets() if type(p).__name__ == "OscBundle"][-1]
    rest = sk.rest_pose().exact_rotations()
    q = _osc_local(bundle_messages(last), sk)["r_elbow"][1]
    assert _same_rotation(q, to_quaternion(rest.rotations[sk.index("r_elbow")])) < 1e-5  # the arm muted: at rest
