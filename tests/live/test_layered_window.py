"""Layered sessions in the real viewer window (glfw under Xvfb): two FASTRAK stations on a pty, passes, replay,
sending and walking.

Sending: the panel's Send toggle, clicked through imgui's input queue, switches VMC + OSC on and off (the headless
layered sender, :func:`puppet.session.layered.layered_output`); python-osc servers on 127.0.0.1 receive the frames.
Walking: one device steers the walking body while a FASTRAK station on a pty waves the arm; the window shows the
session's walking pose (root motion, footfalls), every handle where the walking character carries it.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from live.helpers_live import ARM, TRACKER_CONFIG, ahead_then_left, layered_wave, steering, walk_and_wave
from puppet import devices
from puppet.engine.placement import world_points
from puppet.engine.rotation import to_quaternion
from puppet.errors import PuppetError
from puppet.session.layered import LayeredSession
from puppet.stream.control import SendControl
from puppet.takes import Take
from streaming.receiver import Receiver, bundle_messages

pytestmark = [pytest.mark.gl, pytest.mark.xvfb, pytest.mark.pty]

SIZE = (1000, 640)


def _blue_arm():
    """The two-layer wave rig with the arm's handle blue (the body's is the first layer colour, pink)."""
    lr = layered_wave()
    lr.layer("arm").color = (0.2, 0.45, 1.0)
    return lr


@pytest.fixture
def windows(live_display):
    """Windows made in a test: their reader threads stopped, then closed (and their sessions after them)."""
    made = []

    def track(window, session=None):
        made.append((window, session))
        return window

    yield track
    for w, session in made:
        if w.editor.handle_source is not None:
            w.editor.handle_source.close()
        w.close()
        if session is not None:
            session.close()


def click(win, label):
    """Click a panel item through imgui's input queue, as a user would."""
    io = win.panel.impl.io
    win.frame(1 / 60)
    x, y = win.panel.center(label)
    io.add_mouse_pos_event(x, y)
    win.frame(1 / 60)
    io.add_mouse_button_event(0, True)
    win.frame(1 / 60)
    io.add_mouse_button_event(0, False)
    win.frame(1 / 60)


def _frames(window, until, max_time=60.0):
    # A guard against hanging, not a timing check: simulators run at their devices' rates,
    # and a loaded machine may take many seconds to deliver the samples asked for.
    deadline = time.monotonic() + max_time
    while not until() and time.monotonic() < deadline:
        window.frame(1 / 60)
        time.sleep(0.005)
    assert until(), f"timed out; the window says {window.editor.status!r}"


def test_two_stations_drive_two_handles_in_the_window(sims, windows, tmp_path):
    from puppet.session.layered_view import open_window

    sim = sims(stations=(1, 2), limit=4000)
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], _blue_arm(), TRACKER_CONFIG)
    win = windows(open_window(session, size=SIZE, samples=0, visible=False), session)
    ed = win.editor
    assert ed.layered is session.rig and len(ed.layered) == 2
    _frames(win, lambda: session.samples > 60)  # read by the reader thread at the device's rate
    # Without the thread the window reads the session itself, once per frame: then the two agree exactly.
    ed.handle_source.close()
    win.frame(1 / 60)
    # Every layer's handle in the window is its station's, and the pose their composition.
    np.testing.assert_allclose(ed.handles(), session.handles)
    assert np.linalg.norm(session.handles[0] - session.handles[1]) > 1e-3
    assert ed.pose.allclose(session.rig.pose_at(ed.handles()))
    assert "body: tracker:fastrak" in ed.device_status and "arm: tracker:fastrak" in ed.device_status
    # The layer list offers the tracker's stations as sources.
    assert "station=2" in ed.source_choices() and "station=4" in ed.source_choices()
    # Each handle is drawn in its layer's colour where the camera puts it (the device held still, and
    # the handles put where the camera sees them: the raw tracker positions may be under the ground).
    ed.handle_source = None
    ed.move_handle([0.3, 1.0, 0.3], layer="body")
    ed.move_handle([-0.3, 1.1, 0.3], layer="arm")
    win.camera.frame_all(ed.handles(), aspect=win.view_size[0] / win.view_size[1])
    win.camera.distance *= 3
    image = win.capture().astype(int)
    x0 = win.view_rect[0]
    for h, want in zip(ed.handles(), ("pink", "blue")):
        x, y = win.camera.project(h, win.view_size)
        red, green, blue = image[int(round(y)), int(round(x + x0))]
        if want == "pink":
            assert red > green + 60 and blue > green + 20, (red, green, blue)
        else:
            assert blue > red + 60 and blue > green + 30, (red, green, blue)


def test_a_layer_added_in_the_window_is_bound_to_the_device(sims, windows):
    from puppet.session.layered_view import open_window

    # The simulator must outlast the test: once it stops, a later notice can replace the status
    # line this test reads (4,000 records are 17 s at 120 Hz with two stations; a loaded CI
    # machine once took longer than that to get here, and the status never showed the reason).
    sim = sims(stations=(1, 2), limit=100000)
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], _blue_arm(), TRACKER_CONFIG)
    win = windows(open_window(session, size=SIZE, samples=0, visible=False), session)
    ed = win.editor
    _frames(win, lambda: session.samples > 10)
    ed.selected_joint = ed.skeleton.index("head")
    new = ed.add_layer("head")
    assert ed.set_mode(new, "additive") and ed.set_source(new, "station=2")
    _frames(win, lambda: len(session.bindings) == 3 and session.samples > 40)
    assert [b.layer for b in session.bindings] == ["body", "arm", "head"]
    n = session.samples
    _frames(win, lambda: session.samples > n + 20)
    win.frame(1 / 60)
    np.testing.assert_allclose(ed.handle_of("head"), ed.handle_of("arm"))  # both on station 2
    # A station the tracker lacks: the layer holds, and the window says why.
    assert ed.set_source(new, "station=9")
    _frames(win, lambda: "no station 9" in ed.status)  # once the reader thread has bound the layers again
    assert "holds" in ed.status
    assert session.bindings[2].source.device is None


def test_a_pass_over_a_take_in_the_window_with_its_count_in(sims, windows, tmp_path):
    from puppet.session.layered_view import open_window

    sim = sims(stations=(1, 2), limit=100000)
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], _blue_arm(), TRACKER_CONFIG)
    # The first pass: both layers, no take under it.
    win = windows(open_window(session, size=SIZE, samples=0, visible=False, take_path=tmp_path / "p.take.jsonl",
                              preroll=0.0), session)
    ed, pb = win.editor, win.editor.playback
    assert pb.record_layers == {"body", "arm"}
    win.do("record")
    _frames(win, lambda: pb.take_time is not None and pb.take_time > 1.2)
    win.do("record")
    first = Take.load(tmp_path / "p.take.jsonl")
    assert [t.layer for t in first.tracks] == ["body", "arm"] and all(len(t.times) > 50 for t in first.tracks)
    assert pb.over == "p.take.jsonl" and pb.takes == [tmp_path / "p.take.jsonl"]
    # The second pass over it records the arm only (untick R beside the body in the layer window),
    # after a pre-roll counted in over the view; the Record pass button starts it.
    click(win, "record body")
    assert pb.record_layers == {"arm"}
    pb.preroll = 2.5
    click(win, "Record pass")
    assert pb.take_time is not None and pb.take_time < 2.5
    counts, red = set(), []
    x0, y0, w, h = win.view_rect

    def counted():
        shown = win.panel.shown_count_in
        counts.add(shown)
        if shown in ("2", "1") and not red:
            middle = win.capture()[y0 + h // 2 - 60:y0 + h // 2 + 60, x0 + w // 2 - 60:x0 + w // 2 + 60].astype(int)
            red.append(int(((middle[..., 0] > 180) & (middle[..., 1] < 90) & (middle[..., 2] < 110)).sum()))
        return pb.take_time > 0.3

    _frames(win, counted)
    assert {"2", "1", "go"} <= counts
    assert red and red[0] > 200  # the count drawn large in red over the middle of the view
    ed.add_layer("not now")  # the layer list is locked while a pass records
    assert ed.status_error and "pass is being recorded" in ed.status and len(ed.layered) == 2
    # The body plays back from the first pass (its handle on the first pass's path) while the arm is recorded.
    body = ed.handle_of("body")
    path = first.tracks[0].sample_at(np.arange(0.0, first.duration + 1e-3, 1e-4))
    assert np.linalg.norm(path - body, axis=1).min() < 1e-3
    _frames(win, lambda: pb.state != "recording")  # it ends with the take played over
    second = Take.load(tmp_path / "p-2.take.jsonl")
    tracks = {t.layer: t for t in second.tracks}
    np.testing.assert_array_equal(tracks["body"].times, first.tracks[0].times)  # copied, unchanged
    np.testing.assert_array_equal(tracks["body"].handles, first.tracks[0].handles)
    assert len(tracks["arm"].times) > 30 and tracks["arm"].times.min() >= 0
    assert not np.array_equal(tracks["arm"].handles[:5], first.tracks[1].handles[:5])
    # Play it in the window: both handles at their tracks.
    assert pb.take is not None


def test_replaying_a_layered_take_shows_every_handle(windows, tmp_path):
    from puppet.session.viewer import SessionPlayback
    from puppet.takes.layered import Track
    from puppet.viewer.editor import Editor
    from puppet.viewer.window import ViewerWindow

    lr = _blue_arm()
    t = np.linspace(0, 2, 121)
    body = np.column_stack([0.2 * np.sin(t), 0.6 + 0.1 * t, np.full_like(t, 0.3)])
    arm = np.column_stack([-0.3 + 0.1 * t, 0.8 + 0.05 * np.cos(t), np.full_like(t, 0.25)])
    take = Take.from_tracks(lr, [Track("body", t, body, "station=1"), Track("arm", t, arm, "station=2")])
    take.save(tmp_path / "two.take.jsonl")
    take = Take.load(tmp_path / "two.take.jsonl")
    ed = Editor(take.final_rig())
    ed.playback = SessionPlayback(None, take=take)
    win = windows(ViewerWindow(ed, size=SIZE, samples=0, visible=False))
    win.do("play")
    win.frame(0.5)
    win.frame(0.5)
    ed.playback.pause()
    win.frame(0.0)
    at = ed.playback.time
    np.testing.assert_allclose(ed.handle_of("body"), take.tracks[0].sample_at([at])[0], atol=1e-9)
    np.testing.assert_allclose(ed.handle_of("arm"), take.tracks[1].sample_at([at])[0], atol=1e-9)
    scene = ed.scene()
    assert scene.layer_handles is not None and len(scene.layer_handles) == 2


@pytest.mark.slow
def test_cli_live_and_a_pass_open_the_window_and_sigterm_saves_the_pass(sims, live_display, tmp_path):
    import os
    import shutil
    import signal
    import subprocess
    import sys

    from conftest import missing_tool
    from puppet.takes.layered import Track

    if shutil.which("xdotool") is None:
        missing_tool("xdotool")
    sim = sims(stations=(1, 2), limit=1000000)
    lr = _blue_arm()
    rig = tmp_path / "duet.json"
    lr.save(rig)
    t = np.linspace(0, 30, 301)
    body = np.column_stack([0.2 * np.sin(t), 0.6 + 0.01 * t, np.full_like(t, 0.3)])
    first = Take.from_tracks(lr, [Track("body", t, body, "station=1"), Track("arm", t, body + 0.1, "station=2")])
    first.save(tmp_path / "first.take.jsonl")
    env = {**os.environ, "DISPLAY": live_display}
    spec = f"tracker:fastrak:{sim.path}"

    def run(args, ready):
        """Start ``puppet live ARGS``, wait until ``ready(stderr so far)``, give it a moment, then SIGTERM it."""
        log = tmp_path / "err.txt"
        with open(log, "w") as err:
            proc = subprocess.Popen([sys.executable, "-m", "puppet", "live", *args], stdout=subprocess.DEVNULL,
                                    stderr=err, text=True, env=env, cwd=tmp_path)
            deadline = time.monotonic() + 120
            while not ready(log.read_text()) and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.2)
            assert proc.poll() is None, log.read_text()
            time.sleep(1.5)
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=60)
        return proc.returncode, log.read_text()

    def window_up(_text):
        found = subprocess.run(["xdotool", "search", "--name", "puppet — "], env=env, capture_output=True, text=True)
        return bool(found.stdout.strip())

    # A layered rig without --headless: the window (it used to be refused).
    code, err = run(["--rig", str(rig), "--device", spec], window_up)
    assert code == 0, err
    # A pass over the first take in the window: it starts at once, counted in; SIGTERM closes the window and
    # saves the pass.
    out = tmp_path / "second.take.jsonl"
    code, err = run(["--over", str(tmp_path / "first.take.jsonl"), "--layer", "arm", "--preroll", "0.5",
                     "--record", str(out), "--device", spec], lambda text: "go" in text.split())
    assert code == 0, err
    assert f"saved {out}" in err, err
    second = Take.load(out)
    tracks = {tr.layer: tr for tr in second.tracks}
    was = Take.load(tmp_path / "first.take.jsonl").tracks[0]
    np.testing.assert_array_equal(tracks["body"].handles, was.handles)  # copied as read
    assert len(tracks["arm"].times) > 10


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
    lr = layered_wave()
    session = LayeredSession([devices.open(f"tracker:fastrak:{sim.path}")], lr, TRACKER_CONFIG)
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
    session = LayeredSession(devs, lr, TRACKER_CONFIG)
    win = windows(open_window(session, size=SIZE, samples=0, visible=False), session)
    ed = win.editor
    root0 = ed.pose.root.copy()
    _frames(win, lambda: session.ended[0], max_time=120.0)  # the steering path walked to its end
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
    session = LayeredSession(devs, lr, TRACKER_CONFIG)
    win = windows(open_window(session, size=SIZE, samples=0, visible=False), session)
    ed = win.editor
    _frames(win, lambda: session.samples > 60)
    before = session.walkers[0].walker.placement.copy()
    ed.select_layer("arm")
    click(win, "Move up")  # the arm layer now lowest; the walking body composed over it
    assert lr.names == ["arm", "body"]
    _frames(win, lambda: [b.layer for b in session.bindings] == ["arm", "body"])
    _frames(win, lambda: session.ended[0], max_time=120.0)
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
    from puppet.viewer.editor import Editor
    from puppet.viewer.window import ViewerWindow

    arm_tracker = sims("ttyARM", stations=(1,), limit=100000)
    lr = walk_and_wave()
    devs = [steering(ahead_then_left, seconds=2.5), devices.open(f"tracker:fastrak:{arm_tracker.path}")]
    session = LayeredSession(devs, lr, TRACKER_CONFIG)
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
def test_cli_live_with_a_layered_rig_and_send_opens_the_window_sending(sims, live_display, no_user_config,
                                                                      tmp_path):
    import os
    import signal
    import subprocess
    import sys

    sim = sims(stations=(1, 2), limit=1000000)
    rig = tmp_path / "duet.json"
    layered_wave().save(rig)
    env = {**os.environ, "DISPLAY": live_display}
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
