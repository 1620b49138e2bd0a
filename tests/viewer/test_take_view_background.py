"""The whole-take view evaluated beside the window: the newest state wins, the window keeps drawing.

A 10-minute take at 120 Hz is 72,000 poses, more than a frame's time to evaluate; the
window hands each change of the rig to the view's own thread (:meth:`TakeView.start`)
and shows the last finished result meanwhile. These tests drive the real thread (and,
under Xvfb, the real window and OpenGL); none of them measures time: they count frames
and compare results with the rig's own evaluation.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from puppet import rigs, rotation
from puppet.session.viewer import SessionPlayback
from puppet.takes import Take
from puppet.viewer.background import LatestWins
from puppet.viewer.editor import Editor
from puppet.viewer.take_view import TakeView

# -- the worker ---------------------------------------------------------------------------


def test_a_job_waiting_is_replaced_by_a_newer_one_and_the_running_one_hears_of_it():
    gate, started = threading.Event(), threading.Event()
    seen = []

    def slow(job):
        started.set()
        gate.wait(30.0)
        seen.append(job.superseded())
        job.publish("first")

    w = LatestWins("test-latest")
    try:
        w.submit(1, slow)
        assert started.wait(30.0)
        for seq in (2, 3, 4):  # while job 1 runs: only the newest of these is worth running
            w.submit(seq, lambda job, seq=seq: job.publish(seq))
        assert w.busy
        gate.set()
        assert w.wait(30.0)
        assert w.results() == [(1, "first"), (4, 4)]
        assert seen == [True]
        assert not w.ready and not w.busy
    finally:
        assert w.close(30.0)
    assert not w.alive


def test_a_job_waiting_for_the_state_to_rest_hears_of_a_newer_one():
    started, rested = threading.Event(), []

    def preview_then_rest(job):
        job.publish("preview")
        started.set()
        rested.append(job.rests(60.0))  # returns as soon as a newer job comes, not after a minute
        if rested[-1]:
            job.publish("whole")

    w = LatestWins("test-latest")
    try:
        w.submit(1, preview_then_rest)
        assert started.wait(30.0)
        w.submit(2, lambda job: (job.publish("next"), rested.append(job.rests(0.0))))
        assert w.wait(30.0)
        assert w.results() == [(1, "preview"), (2, "next")] and rested == [False, True]
    finally:
        w.close()


def test_a_failure_on_the_thread_is_handed_back_and_close_ends_a_running_job():
    w = LatestWins("test-latest")
    w.submit(1, lambda job: 1 / 0)
    assert w.wait(30.0)
    ((seq, err),) = w.results()
    assert seq == 1 and isinstance(err, ZeroDivisionError)
    started, stopped = threading.Event(), []

    def long(job):
        started.set()
        while not job.superseded():  # a job's stages check between them
            threading.Event().wait(0.001)
        stopped.append(job.seq)

    w.submit(2, long)
    assert started.wait(30.0)
    assert w.close(30.0) and not w.alive
    assert stopped == [2]
    with pytest.raises(RuntimeError):
        w.submit(3, long)


# -- the view -------------------------------------------------------------------------------


def _path(n):
    t = np.arange(n) / 120.0
    return np.stack([0.35 * np.sin(0.5 * t), 1.3 + 0.15 * np.cos(0.35 * t), 0.4 + 0.05 * np.sin(0.3 * t)], 1)


def _angles(rig, path):
    return np.degrees(rotation.angle_of(rig.poses_at(path).exact_rotations().rotations))


def test_the_view_never_goes_back_to_an_older_revision_and_ends_at_the_newest(wave):
    path = _path(20_000)
    view = TakeView()
    view.start()
    try:
        key = wave.keys[1].position
        moves = [key + [0.0, 0.0, 0.02 * i] for i in range(12)]
        expected = []  # every revision's whole take, evaluated beforehand on this thread
        for at in moves:
            rig = wave.copy()
            rig.move_key(1, at)
            expected.append(_angles(rig, path))
        shown = []
        for at in moves:  # a drag: a new revision every frame, faster than the take is evaluated
            wave.move_key(1, at)
            view.update(wave, path, holding=True)
            shown.append((view.angles, view.at))
        assert view.settle(120.0)
        view.update(wave, path)
        shown.append((view.angles, view.at))
        assert not view.updating and not view.preview  # at rest: the whole take, not its preview
        np.testing.assert_array_equal(view.angles, expected[-1])
        # Each thing shown is one revision's result (a preview: at its samples), and revisions shown never go back.
        order = []
        for angles, at in shown:
            if angles is not None:
                order.append(next(i for i, e in enumerate(expected)
                                  if np.array_equal(e if at is None else e[at], angles)))
        assert order == sorted(order) and order[-1] == len(expected) - 1
    finally:
        view.close()
    assert not view.thread_alive and not view.background


def test_clearing_drops_a_result_still_being_evaluated(wave):
    view = TakeView()
    view.start()
    try:
        view.update(wave, _path(20_000))
        assert view.updating
        view.clear()  # e.g. recording began
        assert not view.updating
        view.settle(120.0)
        assert view.angles is None and view.ghosts is None
    finally:
        view.close()


def test_the_editor_s_rig_keeps_the_handle_s_convergence_report(wave):
    # The view evaluates a copy of the rig (as it must on another thread), never the editor's own.
    ed = Editor(wave)
    ed.playback = SessionPlayback(take=_plain_take(wave, 2_000))
    ed.take_view.start()
    try:
        ed.update(0.0)
        ed.move_key(1, wave.keys[1].position + [0.0, 0.0, 0.05])
        expected = wave.unconverged
        revision = wave.revision
        ed.update(0.0)
        assert ed.take_view.settle(120.0)
        ed.update(0.0)
        assert wave.unconverged == expected and wave.revision == revision
        np.testing.assert_array_equal(ed.take_view.angles, _angles(wave, ed.playback.path))
    finally:
        ed.take_view.close()


def _plain_take(rig, n):
    return Take.from_arrays(rig, np.arange(n) / 120.0, _path(n))


# -- the window (Xvfb, real OpenGL) -------------------------------------------------------------


def _press_key(win, i):
    import glfw

    ed = win.editor
    start = np.asarray(win.camera.project(ed.rig.keys[i].position, win.view_size)) + win.view_rect[:2]
    win.on_cursor_pos(win.window, *start)
    win.on_mouse_button(win.window, 0, glfw.PRESS, 0)
    return start


def _frames_while_updating(win, limit=100_000):
    """Frames drawn until the view is up to date (the count is the point, not the time)."""
    n = 0
    while win.editor.take_view.updating and n < limit:
        win.frame(1 / 60)
        n += 1
    return n


@pytest.mark.xvfb
def test_window_keeps_drawing_while_a_long_take_is_evaluated_and_ends_at_the_newest(xdisplay):
    import glfw

    from puppet.viewer.window import ViewerWindow

    wave = rigs.load("wave")
    ed = Editor(wave)
    ed.playback = SessionPlayback(take=_plain_take(wave, 72_000))  # 10 minutes at 120 Hz
    win = ViewerWindow(ed, size=(860, 540), samples=0, visible=False)
    try:
        win.frame(1 / 60)
        view = ed.take_view
        assert view.background and view.updating
        win.frame(1 / 60)
        assert "take updating" in win.panel.rects  # the panel says the view is being brought up to date
        assert _frames_while_updating(win) >= 2  # frames went on while the first evaluation ran
        win.panel.rects.clear()
        win.frame(1 / 60)
        assert "take curve" in win.panel.rects and "take updating" not in win.panel.rects
        first = view.angles
        start = _press_key(win, 1)
        for s in np.linspace(0, 1, 6)[1:]:
            win.on_cursor_pos(win.window, *(start + s * np.array([60.0, -20.0])))
            win.frame(1 / 60)
        assert ed.dragging == "key" and view.before is first  # grey: the take before the drag
        win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
        win.frame(1 / 60)
        assert view.updating
        # Frames go on while the newest revision is evaluated, and it is what is shown at the end.
        assert _frames_while_updating(win) >= 2
        np.testing.assert_array_equal(view.angles, _angles(ed.rig, ed.playback.path))
        assert np.abs(view.angles - first).max() > 0.1
    finally:
        win.close()


@pytest.mark.xvfb
def test_closing_the_window_while_the_take_is_evaluated_ends_the_thread(xdisplay):
    from puppet.viewer.window import ViewerWindow

    wave = rigs.load("wave")
    ed = Editor(wave)
    ed.playback = SessionPlayback(take=_plain_take(wave, 72_000))
    win = ViewerWindow(ed, size=(640, 400), samples=0, visible=False)
    try:
        win.frame(1 / 60)
        assert ed.take_view.updating and ed.take_view.thread_alive
    finally:
        win.close()
    assert not ed.take_view.thread_alive and not ed.take_view.background
    ed.update(0.0)  # the editor goes on without the window: the view is evaluated here, at once
    assert not ed.take_view.updating and ed.take_view.samples == 72_000


@pytest.mark.xvfb
def test_window_shows_a_layered_take_s_newest_revision_after_a_drag(xdisplay):
    import glfw

    from puppet.benchmarks.core import layered_humanoid
    from puppet.export.frames import Frames
    from puppet.takes.layered import Track
    from puppet.viewer.take_view import take_rate
    from puppet.viewer.window import ViewerWindow

    _, lr = layered_humanoid()
    n = 24_000
    t = np.arange(n) / 120.0
    take = Take.from_tracks(lr, [Track("body", t, _path(n)), Track("left arm", t + 1 / 360, _path(n) + [0.4, 0.1, 0]),
                                 Track("right arm", t + 2 / 360, _path(n) - [0.4, -0.1, 0])])
    ed = Editor(lr)
    ed.playback = SessionPlayback(take=take)
    ed.select_layer("left arm")
    win = ViewerWindow(ed, size=(860, 540), samples=0, visible=False)
    try:
        win.frame(1 / 60)
        view = ed.take_view
        assert view.updating and _frames_while_updating(win) >= 2
        old = view.angles
        start = _press_key(win, 1)
        for s in np.linspace(0, 1, 4)[1:]:
            win.on_cursor_pos(win.window, *(start + s * np.array([50.0, -30.0])))
            win.frame(1 / 60)
        assert ed.dragging == "key"
        win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
        win.frame(1 / 60)
        assert _frames_while_updating(win) >= 1
        frames = Frames(take, take_rate(take), lr)  # what the exporters write with the rig now
        np.testing.assert_allclose(view.ghosts, frames.worlds[view.frames], rtol=0, atol=1e-9)
        sk = lr.skeleton
        driven = [sk.index(j) for j in lr.layer("left arm").mask]
        assert np.abs(view.angles[:, driven] - old[:, driven]).max() > 0.1
    finally:
        win.close()
    assert not ed.take_view.thread_alive


# -- the preview ------------------------------------------------------------------------------


def test_a_preview_draws_the_whole_take_s_curve_and_ghosts_from_a_few_samples(wave):
    from puppet.viewer.background import run_here
    from puppet.viewer.take_view import PREVIEW_MIN, _path_job, curve_points, preview_samples

    n = 3 * PREVIEW_MIN + 17
    path = _path(n)
    (s1, preview), (s2, full) = run_here(1, _path_job(wave.copy(), path, None, {}, 5, True))
    assert s1 == s2 == 1 and preview.preview and not full.preview
    np.testing.assert_array_equal(preview.at, preview_samples(n))
    assert preview.samples == len(preview.at) < n / 8 and preview.total == full.total == full.samples == n
    np.testing.assert_array_equal(preview.angles, full.angles[preview.at])  # the same poses, bit for bit
    np.testing.assert_array_equal(preview.frames, full.frames)
    np.testing.assert_array_equal(preview.ghosts, full.ghosts)
    for j in range(len(wave.skeleton)):  # the curve drawn from the preview is the whole take's
        drawn = curve_points(preview.angles[:, j], 0.0, 90.0, 0.0, 0.0, 300.0, 70.0, at=preview.at, total=n)
        np.testing.assert_allclose(drawn, curve_points(full.angles[:, j], 0.0, 90.0, 0.0, 0.0, 300.0, 70.0),
                                   rtol=0, atol=1e-9)
    # Short takes need no preview; a view evaluated on this thread never shows one.
    assert len(run_here(2, _path_job(wave.copy(), path[:PREVIEW_MIN], None, {}, 5, True))) == 1
    assert len(run_here(3, _path_job(wave.copy(), path, None, {}, 5, False))) == 1


def test_a_layered_take_s_preview_is_the_exporters_poses_at_its_frames():
    from puppet.benchmarks.core import layered_humanoid
    from puppet.takes.layered import Track
    from puppet.viewer.background import run_here
    from puppet.viewer.take_view import _take_job, take_rate

    _, lr = layered_humanoid()
    n = 12_000
    t = np.arange(n) / 120.0
    take = Take.from_tracks(lr, [Track("body", t, _path(n)), Track("left arm", t + 1 / 360, _path(n) + [0.4, 0.1, 0]),
                                 Track("right arm", t + 2 / 360, _path(n) - [0.4, -0.1, 0])])
    (_, preview), (_, full) = run_here(1, _take_job(lr.copy(), take, take_rate(take), 5, True))
    assert preview.preview and preview.layers == full.layers == tuple(lr.names) and preview.rate == full.rate
    np.testing.assert_array_equal(preview.angles, full.angles[preview.at])
    np.testing.assert_array_equal(preview.ghosts, full.ghosts)
