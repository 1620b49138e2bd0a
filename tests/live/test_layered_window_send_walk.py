"""The layered live window (glfw under Xvfb) sending the composited pose over real UDP, and showing a walking layer.

Sending: the panel's Send toggle, clicked through imgui's input queue, switches VMC + OSC on and off (the headless
layered sender, :func:`puppet.session.layered.layered_output`); a python-osc server on 127.0.0.1 receives the frames.
Walking: one device steers the walking body while a FASTRAK station on a pty waves the arm; the window shows the
session's walking pose (root motion, footfalls), every handle where the walking character carries it.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from live import test_layered_window as window_tests
from live.test_layered_walk import ARM, ahead_then_left, steering, walk_and_wave
from live.test_layered_window import CONFIG, SIZE, _frames, _layered, click
from puppet import devices
from puppet.engine.placement import world_points
from puppet.engine.rotation import to_quaternion
from puppet.errors import PuppetError
from puppet.session.layered import LayeredSession
from puppet.stream.control import SendControl
from streaming.receiver import Receiver, bundle_messages

pytestmark = [pytest.mark.gl, pytest.mark.xvfb, pytest.mark.pty]

# The layered window tests' fixtures: FASTRAK simulators on ptys, windows closed with their sessions.
sims = window_tests.sims
windows = window_tests.windows

#: Tall enough for the panel's Send section under the live device status.
TALL = (1000, 800)


def _joints(bundle) -> dict[str, np.ndarray]:
    """{joint: quaternion wxyz} of one /puppet frame."""
    return {m.address.rsplit("/", 1)[1]: np.array(m.params[3:]) for m in bundle_messages(bundle)
            if m.address.startswith("/puppet/joint/")}


def _same_rotation(q, r) -> float:
    return float(min(np.abs(q - r).max(), np.abs(q + r).max()))


def _count(rx) -> int:
    with rx.lock:
        return len(rx.datagrams)


def _settled(rx, quiet=0.5, max_time=20.0) -> int:
    """How many datagrams ``rx`` holds once none has come for ``quiet`` s (its thread may lag under load)."""
    deadline = time.monotonic() + max_time
    n, since = _count(rx), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.05)
        now = _count(rx)
        if now != n:
            n, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            break
    return n


def test_the_send_toggle_sends_the_composited_pose_over_vmc_and_osc(sims, windows, tmp_path):
    from puppet.session.layered_view import open_window

    sim = sims(stations=(1, 2), limit=100000)
    lr = _layered()
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], lr, CONFIG)
    with Receiver() as osc, Receiver() as vmc:
        send = SendControl([f"osc://127.0.0.1:{osc.port}", f"vmc://127.0.0.1:{vmc.port}"], lr.skeleton)
        win = windows(open_window(session, size=TALL, samples=0, visible=False, send=send,
                                  take_path=tmp_path / "p.take.jsonl", preroll=0.0), session)
        ed = win.editor
        assert ed.send is send
        # Off at the start (no --send): the devices move the layers, nothing goes out.
        _frames(win, lambda: session.samples > 30)
        win.frame(1 / 60)
        assert osc.wait(1, timeout=0.3) == 0 and vmc.wait(1, timeout=0.1) == 0
        assert win.panel.rects["Send"][3] <= TALL[1]  # the toggle under the device status, in the window
        click(win, "Send")  # the panel's toggle, as a user clicks it
        assert send.enabled, send.status()
        _frames(win, lambda: _count(osc) > 20 and _count(vmc) > 20)
        click(win, "Send")
        assert not send.enabled
        n = _settled(osc)  # what was sent has arrived
        was = session.samples
        _frames(win, lambda: session.samples > was + 30)
        assert _settled(osc) == n  # off: the session goes on, nothing is sent
        # On again, and a pass from the window: record_start / record_stop go out around it.
        click(win, "Send")
        pb = ed.playback
        win.do("record")
        _frames(win, lambda: pb.take_time is not None and pb.take_time > 0.4)
        win.do("record")
        _frames(win, lambda: _count(osc) > n + 20)
        ed.handle_source.close()  # the reader thread stops: the session's last frame is the last one sent
        _settled(osc)
        _settled(vmc)
        packets = osc.packets()
        vframes = vmc.packets()
        handles = session.handles.copy()
    events = [p.params for p in packets if type(p).__name__ == "OscMessage"]
    take = str(tmp_path / "p.take.jsonl")
    assert events == [["record_start", take], ["record_stop", take]]
    frames = [p for p in packets if type(p).__name__ == "OscBundle"]
    # The last frame sent is the composition of both layers at their latest handles (the arm from the arm layer).
    sk = lr.skeleton
    want = lr.pose_at(handles).exact_rotations()
    got = _joints(frames[-1])
    for name in ("spine", "r_elbow", "l_shoulder"):
        assert _same_rotation(got[name], to_quaternion(want.rotations[sk.index(name)])) < 1e-5, name
    body_only = lr.layers[0].rig.pose_at(handles[1]).exact_rotations()
    assert _same_rotation(to_quaternion(body_only.rotations[sk.index("r_elbow")]),
                          to_quaternion(want.rotations[sk.index("r_elbow")])) > 1e-3  # the arm is the arm layer's
    # /puppet/handle is the handle of one of the layers (the one that moved).
    sent_handle = np.array(bundle_messages(frames[-1])[0].params)
    assert min(np.abs(sent_handle - h).max() for h in handles) < 1e-6
    # VMC got the same frames, its bones by humanoid name.
    bones = {m.params[0] for m in bundle_messages(vframes[-1]) if m.address == "/VMC/Ext/Bone/Pos"}
    assert {"Hips", "RightLowerArm", "LeftUpperArm"} <= bones


def test_the_window_shows_the_walking_layer_walk_while_a_tracker_waves_the_arm(sims, windows):
    from puppet.session.layered_view import open_window

    arm_tracker = sims("ttyARM", stations=(1,), limit=100000)
    lr = walk_and_wave()
    devs = [steering(ahead_then_left, seconds=3.0), devices.open(f"tracker:fastrak:{arm_tracker.path}")]
    session = LayeredSession(devs, lr, CONFIG)
    win = windows(open_window(session, size=SIZE, samples=0, visible=False), session)
    ed = win.editor
    root0 = ed.pose.root.copy()
    _frames(win, lambda: session.ended[0], max_time=40.0)  # the steering path walked to its end
    arm_at = session.samples
    _frames(win, lambda: session.samples > arm_at + 20)  # the arm goes on after the walk
    ed.handle_source.close()
    win.frame(1 / 60)  # without the thread the window steps the session itself: the two agree exactly
    walker = session.walkers[0].walker
    placement = walker.placement
    # The body walked where it was steered, in steps, and the window shows the session's walking pose.
    assert placement[1] > 1.5 and walker.steps >= 3
    assert ed.walking is not None
    np.testing.assert_allclose(ed.walking[1], placement)
    assert ed.pose.allclose(session.pose, atol=0)
    assert np.hypot(*(ed.pose.root - root0)[[0, 2]]) > 1.5  # the root moved in the window
    scene = ed.scene()
    np.testing.assert_allclose(scene.worlds[0, :3, 3], session.pose.root, atol=1e-12)  # drawn where it walked
    # Every handle is drawn where the walking character carries it: the body's planted under its stance foot.
    np.testing.assert_allclose(ed.handle_of("body"), walker.handle, atol=1e-9)
    np.testing.assert_allclose(ed.handles(), world_points(placement, session.handles), atol=1e-9)
    # The arm's joints follow the second device: the arm layer's keys at the tracker's handle.
    sk = lr.skeleton
    want = lr.layer("arm").rig.pose_at(session.handles[1])
    for name in ARM:
        np.testing.assert_allclose(ed.pose.rotations[sk.index(name)], want.rotations[sk.index(name)], atol=1e-12)
    assert "arm: tracker:fastrak" in ed.device_status
    # Keys of the walking layer are not set while it walks; a key of the arm layer goes in the character's frame.
    ed.select_layer("body")
    with pytest.raises(PuppetError, match="walking layer while it walks"):
        ed.set_key()
    ed.select_layer("arm")
    n = len(lr.layer("arm").rig)
    ed.set_key()
    assert len(lr.layer("arm").rig) == n + 1
    np.testing.assert_allclose(lr.layer("arm").rig.keys[-1].position, session.handles[1], atol=1e-9)


def test_moving_a_layer_in_the_window_rebinds_the_walking_session_in_the_new_order(sims, windows):
    from puppet.session.layered_view import open_window

    arm_tracker = sims("ttyARM", stations=(1,), limit=100000)
    lr = walk_and_wave()
    devs = [steering(ahead_then_left, seconds=2.0), devices.open(f"tracker:fastrak:{arm_tracker.path}")]
    session = LayeredSession(devs, lr, CONFIG)
    win = windows(open_window(session, size=SIZE, samples=0, visible=False), session)
    ed = win.editor
    _frames(win, lambda: session.samples > 60)
    before = session.walkers[0].walker.placement.copy()
    ed.select_layer("arm")
    click(win, "Move up")  # the arm layer now lowest; the walking body composed over it
    assert lr.names == ["arm", "body"]
    _frames(win, lambda: [b.layer for b in session.bindings] == ["arm", "body"])
    _frames(win, lambda: session.ended[0], max_time=40.0)
    ed.handle_source.close()
    win.frame(1 / 60)
    # The same walker walks on in its new place, and the composition follows the new order: the body's
    # layer masks every joint, so over the arm it now drives the arm too.
    assert list(session.walkers) == [1]
    walker = session.walkers[1].walker
    assert walker.placement[1] > before[1] + 0.3
    assert ed.pose.allclose(session.pose, atol=0)
    body_pose = session.walkers[1].pose
    sk = lr.skeleton
    for name in ARM:
        np.testing.assert_allclose(ed.pose.rotations[sk.index(name)], body_pose.rotations[sk.index(name)],
                                   atol=1e-12)


def test_a_walking_layered_take_plays_back_in_the_window_placed_where_it_walked(sims, windows, tmp_path):
    from puppet.session.viewer import SessionPlayback
    from puppet.takes import Take
    from puppet.viewer.editor import Editor
    from puppet.viewer.window import ViewerWindow

    arm_tracker = sims("ttyARM", stations=(1,), limit=100000)
    lr = walk_and_wave()
    devs = [steering(ahead_then_left, seconds=2.5), devices.open(f"tracker:fastrak:{arm_tracker.path}")]
    session = LayeredSession(devs, lr, CONFIG)
    try:
        session.start_pass(path=tmp_path / "stroll.take.jsonl")
        deadline = time.monotonic() + 30
        while not session.ended[0] and time.monotonic() < deadline:
            session.step(0.01)
        session.finish_pass()
    finally:
        session.close()
    take = Take.load(tmp_path / "stroll.take.jsonl")
    body = take.tracks[0]
    assert body.placements is not None and body.placements[-1, 1] > 1.0
    ed = Editor(take.final_rig())
    ed.playback = SessionPlayback(None, take=take)
    win = windows(ViewerWindow(ed, size=SIZE, samples=0, visible=False))
    win.do("play")
    for _ in range(4):
        win.frame(0.5)
    ed.playback.pause()
    win.frame(0.0)
    at = [take.times[0] + ed.playback.time]
    placement = body.placements_at(at)[0]
    assert placement[1] > 0.5  # well along the walk
    # The window shows the take's walking pose placed on the ground, and every handle where it was carried.
    assert ed.walking is not None
    np.testing.assert_allclose(ed.walking[1], placement, atol=1e-12)
    for tr in take.tracks:
        np.testing.assert_allclose(ed.handle_of(tr.layer), world_points(placement, tr.sample_at(at)[0]), atol=1e-9)
    np.testing.assert_allclose(ed.scene().worlds[0, :3, 3], ed.pose.root, atol=1e-12)
    assert np.hypot(ed.pose.root[0], ed.pose.root[2]) > 0.5


@pytest.mark.slow
def test_cli_live_with_a_layered_rig_and_send_opens_the_window_sending(sims, live_display, tmp_path):
    import os
    import signal
    import subprocess
    import sys

    sim = sims(stations=(1, 2), limit=1000000)
    rig = tmp_path / "duet.json"
    _layered().save(rig)
    env = {**os.environ, "DISPLAY": live_display, "XDG_CONFIG_HOME": str(tmp_path / "config")}
    with Receiver() as osc:
        log = tmp_path / "err.txt"
        with open(log, "w") as err:
            # Once refused ("runs --headless"): now the window, its Send toggle on for the --send target.
            proc = subprocess.Popen([sys.executable, "-m", "puppet", "live", "--rig", str(rig), "--device",
                                     f"tracker:fastrak:{sim.path}", "--send", f"osc://127.0.0.1:{osc.port}"],
                                    stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=tmp_path)
            try:
                got = osc.wait(30, timeout=120)
                assert proc.poll() is None, log.read_text()
            finally:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=60)
        assert got >= 30, log.read_text()
        assert proc.returncode == 0, log.read_text()
        _settled(osc)
        packets = osc.packets()
    text = log.read_text()
    assert f"sending to osc://127.0.0.1:{osc.port}" in text
    frames = [p for p in packets if type(p).__name__ == "OscBundle"]
    assert len(frames) >= 30 and {"r_elbow", "spine"} <= set(_joints(frames[-1]))
    assert [p.params for p in packets if type(p).__name__ == "OscMessage"] == [["end"]]
