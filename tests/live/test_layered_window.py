"""Layered sessions in the real viewer window (glfw under Xvfb): two FASTRAK stations on a pty, passes, replay."""

from __future__ import annotations

import time

import numpy as np
import pytest

from live.helpers_live import TRACKER_CONFIG, layered_wave
from puppet import devices
from puppet.session.layered import LayeredSession
from puppet.takes import Take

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


def _frames(window, until, max_time=10.0):
    deadline = time.monotonic() + max_time
    while not until() and time.monotonic() < deadline:
        window.frame(1 / 60)
        time.sleep(0.005)
    assert until(), "timed out"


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

    sim = sims(stations=(1, 2), limit=4000)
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
    win.frame(1 / 60)
    assert "no station 9" in ed.status and "holds" in ed.status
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
