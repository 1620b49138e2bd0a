"""Several handles at once: a two-station FASTRAK on a pty drives two layers; a lost device holds its layers."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from live.helpers_live import ARM, TRACKER_CONFIG, layered_wave, run_until
from puppet import devices
from puppet.layers import LayerError
from puppet.session.layered import LayeredSession


def test_two_stations_drive_two_layers(sims, tmp_path):
    sim = sims(stations=(1, 2), limit=120)
    lr = layered_wave()
    device = devices.open(f"tracker:fastrak:{sim.path}")
    frames = []
    session = LayeredSession([device], lr, TRACKER_CONFIG)
    session.add_listener(frames.append)
    try:
        run_until(session, lambda: len(frames) >= 60)
    finally:
        session.close()
    assert len(frames) >= 60
    # The simulator notes a record just after writing it, and stops writing once the port is closed
    # (so it may never reach its limit): wait until it is done, or its list of sent records has
    # stopped growing, so the record of the last frame read is in it.
    deadline = time.monotonic() + 10
    count, still_since = -1, time.monotonic()
    while not sim.done() and time.monotonic() < deadline:
        if len(sim.sent) != count:
            count, still_since = len(sim.sent), time.monotonic()
        elif time.monotonic() - still_since > 0.5:
            break
        time.sleep(0.01)
    sent = {1: np.array([e.position for e in sim.sent if e.station == 1]),
            2: np.array([e.position for e in sim.sent if e.station == 2])}
    moved = {"body": 0, "arm": 0}
    for prev, frame in zip(frames, frames[1:]):
        i = 0 if frame.layer == "body" else 1
        moved[frame.layer] += 1
        # only the layer whose station spoke moved
        np.testing.assert_array_equal(frame.handles[1 - i], prev.handles[1 - i])
        # its handle is one of the positions its station sent
        station = 1 if frame.layer == "body" else 2
        assert np.abs(sent[station] - frame.handles[i]).max(axis=1).min() < 1e-6
        # and the pose is the composition of both layers at their handles
        want = lr.pose_at(frame.handles)
        np.testing.assert_allclose(frame.pose.rotations, want.rotations, atol=1e-12)
    assert moved["body"] > 20 and moved["arm"] > 20
    # the two layers' handles really differ (the stations do)
    assert np.linalg.norm(frames[-1].handles[0] - frames[-1].handles[1]) > 1e-3


def test_a_lost_device_holds_its_layer_while_the_other_goes_on(sims):
    a = sims("ttyA", stations=(1,))
    b = sims("ttyB", stations=(1,))
    lr = layered_wave(("device=1", "device=2"))
    devs = [devices.open(f"tracker:fastrak:{a.path}"), devices.open(f"tracker:fastrak:{b.path}")]
    frames = []
    session = LayeredSession(devs, lr, TRACKER_CONFIG)
    session.add_listener(frames.append)
    try:
        run_until(session, lambda: len(frames) >= 20)
        b.pull_after(0, down=1.5)
        run_until(session, lambda: session.lost[1])
        assert session.lost[1] and not session.lost[0]
        held = session.handles[1].copy()
        n = len(frames)
        run_until(session, lambda: len(frames) >= n + 40, max_time=1.0)
        during = frames[n:]
        if session.lost[1]:
            assert during and all(f.layer == "body" for f in during)
            for f in during:
                np.testing.assert_array_equal(f.handles[1], held)
    finally:
        session.close()
    assert any("device lost" in m and "layer arm hold" in m for m in session.messages)


def test_a_layer_moved_under_a_running_session_holds_the_pose_until_it_is_bound_again(sims):
    sim = sims(stations=(1, 2), limit=100000)
    lr = layered_wave()
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], lr, TRACKER_CONFIG)
    frames = []
    session.add_listener(frames.append)
    try:
        run_until(session, lambda: session.samples > 20)
        held = session.pose
        lr.move_layer("arm", 0)  # what the viewer does on its own thread
        n, seen = session.samples, len(frames)
        run_until(session, lambda: session.samples > n + 20)
        # The handles are still in the old order: no pose is composed from them (nor sent) until rebind.
        assert session.pose is held and len(frames) == seen
        session.rebind()
        assert [b.layer for b in session.bindings] == ["arm", "body"]
        n = session.samples
        run_until(session, lambda: session.samples > n + 20)
        assert len(frames) > seen
        assert session.pose.allclose(lr.pose_at(session.handles), atol=0)
    finally:
        session.close()


def test_a_station_the_device_lacks_names_the_layer(sims):
    sim = sims(stations=(1, 2), limit=10)
    device = devices.open(f"tracker:fastrak:{sim.path}")
    try:
        with pytest.raises(LayerError) as err:  # a FASTRAK has four stations
            LayeredSession([device], layered_wave(("station=1", "station=5")), TRACKER_CONFIG)
    finally:
        device.close()
    text = str(err.value)
    assert "'arm'" in text and "no station 5" in text and "stations: 1, 2, 3, 4" in text and "bind the layer" in text


def test_a_second_device_that_was_not_given(sims):
    sim = sims(stations=(1,), limit=10)
    device = devices.open(f"tracker:fastrak:{sim.path}")
    try:
        with pytest.raises(LayerError, match=r"layer 'arm'.*needs device 2 but 1 --device given"):
            LayeredSession([device], layered_wave(("", "device=2")), TRACKER_CONFIG)
    finally:
        device.close()


@pytest.mark.slow
def test_cli_two_stations_and_bad_station_exit_2(sims, tmp_path):
    sim = sims(stations=(1, 2), limit=2000)
    rig = tmp_path / "two.json"
    layered_wave().save(rig)
    cmd = [sys.executable, "-m", "puppet", "live", "--rig", str(rig), "--device", f"tracker:fastrak:{sim.path}",
           "--headless", "--duration", "1.5"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "body [" in res.stderr and "arm [" in res.stderr and "p99" in res.stderr
    bad = tmp_path / "bad.json"
    data = json.loads(rig.read_text())
    data["layers"][1]["source"] = "station=7"
    bad.write_text(json.dumps(data))
    res = subprocess.run(cmd[:5] + [str(bad)] + cmd[6:], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "'arm'" in lines[0] and "no station 7" in lines[0], res.stderr
    data["layers"][1]["source"] = "station=2"
    data["layers"][1]["mask"] = ["r_shoulder", "tail"]
    bad.write_text(json.dumps(data))
    res = subprocess.run(cmd[:5] + [str(bad)] + cmd[6:], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "'arm'" in lines[0] and "'tail'" in lines[0], res.stderr


def _body_take(tmp_path, lr):
    from puppet.takes import Take
    from puppet.takes.format import Event
    from puppet.takes.layered import Track

    t = np.linspace(0.0, 1.5, 91)
    body = Track("body", t, np.stack([0.1 * np.sin(3 * t), 0.6 + 0.05 * t, 0.2 + 0 * t], axis=1), "station=1")
    arm = Track("arm", np.array([0.0]), np.array([[0.0, 0.6, 0.2]]), "station=2")
    take = Take.from_tracks(lr, [body, arm], [Event(0.5, "marker", {"label": "beat"})])
    return take.save(tmp_path / "body.take.jsonl")


@pytest.mark.slow
def test_a_pass_over_a_take_records_the_arm_and_keeps_the_body(sims, tmp_path):
    from puppet.takes import Take

    sim = sims(stations=(1, 2))
    lr = layered_wave()
    first = Take.load(_body_take(tmp_path, lr))
    device = devices.open(f"tracker:fastrak:{sim.path}")
    session = LayeredSession([device], first.rig, TRACKER_CONFIG, playback={"body": first.tracks[0]})
    frames = []
    session.add_listener(frames.append)
    try:
        session.start_pass(["arm"], preroll=1.0)
        lost_at = None
        while session.take_time() < first.duration:
            session.step()
            if lost_at is None and session.take_time() > 0.6:
                sim.pull_after(0, down=0.4)  # the arm's tracker is unplugged mid-pass
                lost_at = session.take_time()
        out = session.finish_pass(tmp_path / "pass2.take.jsonl", over=first)
    finally:
        session.close()
    assert any(m == "go" for m in session.messages) and "1" in session.messages  # the count-in
    back = Take.load(out.path)
    assert [t.layer for t in back.tracks] == ["body", "arm"]
    body, arm = back.tracks
    np.testing.assert_array_equal(body.times, first.tracks[0].times)  # copied, not re-recorded
    np.testing.assert_array_equal(body.handles, first.tracks[0].handles)
    assert len(arm.times) > 20 and arm.times.min() >= 0.0
    assert [(m.t, m.data["label"]) for m in back.markers()] == [(0.5, "beat")]
    # the earlier pass's joints are unchanged in the result
    times = first.frame_times(30)
    j = [lr.skeleton.index(n) for n in lr.skeleton.joints if n not in ARM]
    before = first.poses(fps=30).rotations[:, j]
    after = back.poses(fps=30).rotations[:, j]
    # (the arm may have a sample a step past the earlier take's end: the new take may be a frame longer)
    assert len(times) == len(before) <= len(after)
    np.testing.assert_allclose(after[:len(before)], before, atol=1e-12)
    # the arm was recorded from the tracker's station 2
    sent2 = np.array([e.position for e in sim.sent if e.station == 2])
    assert np.abs(sent2[None] - arm.handles[:, None]).max(axis=2).min(axis=1).max() < 1e-6
    # while the device was lost the arm held (a gap in its track), the body played on
    if any("device lost" in m for m in session.messages):
        assert arm.gaps and arm.gaps[0][0] >= lost_at - 0.1
        playback = [f for f in frames if f.kind == "playback" and arm.gaps[0][0] < f.t < arm.gaps[0][1]]
        assert playback, "the body went on playing while the arm's device was lost"


@pytest.mark.slow
def test_cli_pass_over_a_take(sims, tmp_path):
    sim = sims(stations=(1, 2))
    lr = layered_wave()
    first = _body_take(tmp_path, lr)
    out = tmp_path / "pass.take.jsonl"
    res = subprocess.run([sys.executable, "-m", "puppet", "live", "--over", str(first), "--layer", "arm",
                          "--preroll", "1", "--record", str(out), "--device", f"tracker:fastrak:{sim.path}",
                          "--headless"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "puppet: go" in res.stderr.splitlines() and "saved" in res.stderr and "body [" in res.stderr
    res = subprocess.run([sys.executable, "-m", "puppet", "take", "info", str(out)], capture_output=True, text=True,
                         timeout=60)
    tracks = [x for x in res.stdout.splitlines() if x.startswith("track")]
    assert len(tracks) == 2 and "body: 91 samples" in tracks[0] and "arm" in tracks[1]
    res = subprocess.run([sys.executable, "-m", "puppet", "live", "--over", str(first), "--layer", "legs",
                          "--record", str(tmp_path / "x.take.jsonl"), "--device", f"tracker:fastrak:{sim.path}",
                          "--headless"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "'legs'" in res.stderr and len(res.stderr.strip().splitlines()) == 1
