"""The viewer's frame rate while a key is dragged over a long take, the take view in the frame or beside it.

Opens the real window (glfw, needs a display: run under ``xvfb-run -a``) on the wave rig
with a take of ``--samples`` handle samples at 120 Hz (default 72,000: 10 minutes), or
the same as three layers (``--layered``), grabs key 1 and drags it, one cursor step per
frame, and reports in turns:

- ``no take``: the same drag with no take shown (the frame rate's ceiling here);
- ``in frame``: the whole-take view evaluated inside each frame (the viewer before it
  had a thread of its own for it: :meth:`puppet.viewer.take_view.TakeView.start` is
  not called);
- ``background``: as the window runs it now, evaluated on the view's own thread.

For each: frames per second while dragging (wall clock), how many times a second the
view showed a newer evaluation (a preview or the whole take), the seconds from releasing
the key until the view showed the whole take with the rig as it is then (the window
idle meanwhile, as its loop is when nothing moves), and a frame's wall time beside the
CPU time the window's thread spent in it (the rest is waiting: for a core, for the
GIL, for the software renderer's threads). Medians over ``--rounds``.
A measurement, not a test: it depends on the machine and its load (say what ``uptime``
was beside the figures).

    xvfb-run -a python tools/drag_fps.py [--samples 72000] [--frames 60] [--rounds 3] [--layered]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _take(samples: int, layered: bool):
    from puppet.benchmarks.core import layered_humanoid
    from puppet.takes import Take
    from puppet.takes.layered import Track

    rig, lr = layered_humanoid()
    t = np.arange(samples) / 120.0

    def path(a: float, b: float) -> np.ndarray:
        return np.stack([0.35 * np.sin(a * t + b), 1.3 + 0.15 * np.cos(0.7 * a * t), 0.4 + 0.05 * np.sin(0.3 * t)], 1)

    if not layered:
        return rig, Take.from_arrays(rig, t, path(0.5, 0.0))
    take = Take.from_tracks(lr, [Track("body", t, path(0.5, 0.0)), Track("left arm", t + 1 / 360, path(0.8, 1.0)),
                                 Track("right arm", t + 2 / 360, path(0.6, 2.0))])
    return lr, take


def _drag(samples: int, layered: bool, frames: int, background: bool) -> dict:
    import glfw

    from puppet.session.viewer import SessionPlayback
    from puppet.viewer.editor import Editor
    from puppet.viewer.window import ViewerWindow

    rig, take = _take(max(samples, 2), layered)
    ed = Editor(rig)
    if samples:
        ed.playback = SessionPlayback(take=take)  # else no take: nothing to evaluate (the frame rate's ceiling)
    if layered:
        ed.select_layer("left arm")
    win = ViewerWindow(ed, size=(1280, 720), samples=0, visible=False)
    if not background:
        win._background = lambda view: None  # the view evaluates inside the frame, as before
    try:
        view = ed.take_view
        win.frame(1 / 60)
        view.settle()
        win.frame(1 / 60)
        key = ed.rig.keys[1].position
        start = np.asarray(win.camera.project(key, win.view_size)) + win.view_rect[:2]
        win.on_cursor_pos(win.window, *start)
        win.on_mouse_button(win.window, 0, glfw.PRESS, 0)
        shown, seen = 0, view.angles
        t0, c0 = time.perf_counter(), time.thread_time()
        for i in range(frames):
            step = 3.0 + 60.0 * (i + 1) / frames  # past the click slop at once, then a steady drag
            win.on_cursor_pos(win.window, *(start + step * np.array([1.0, -0.35])))
            win.frame(1 / 60)
            if view.angles is not seen:
                shown, seen = shown + 1, view.angles
        dragging, gui = time.perf_counter() - t0, time.thread_time() - c0
        assert ed.dragging == "key", "the drag did not grab the key"
        win.on_mouse_button(win.window, 0, glfw.RELEASE, 0)
        t1 = time.perf_counter()
        win.frame(1 / 60)
        view.settle()  # the window's loop sleeps meanwhile, until the view's thread wakes it
        win.frame(1 / 60)
        settled = time.perf_counter() - t1
        return {"fps": frames / dragging, "updates_per_s": shown / dragging, "settle_s": settled,
                "frame_ms": 1e3 * dragging / frames, "gui_cpu_ms": 1e3 * gui / frames}
    finally:
        win.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=72_000)
    ap.add_argument("--frames", type=int, default=60, help="frames of the drag in the background mode")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--layered", action="store_true", help="three layers (body, left arm, right arm)")
    args = ap.parse_args()
    _drag(2_000, args.layered, 5, True)  # warm: JIT, first allocation, the window's first frames
    runs: dict[str, list[dict]] = {"no take": [], "in frame": [], "background": []}
    for _ in range(args.rounds):
        runs["no take"].append(_drag(0, args.layered, args.frames, True))
        # In the frame each frame costs a whole evaluation: fewer frames give the same figure.
        runs["in frame"].append(_drag(args.samples, args.layered, max(args.frames // 6, 6), False))
        runs["background"].append(_drag(args.samples, args.layered, args.frames, True))
    load = os.getloadavg()
    what = "three layers" if args.layered else "plain rig"
    print(f"{args.samples:,} samples, {what}, {args.rounds} rounds in turns, load average "
          f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}")
    for name, rows in runs.items():
        med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
        each = ", ".join(f"{r['fps']:.1f}" for r in rows)
        print(f"  {name:10s}: {med['fps']:5.1f} frames/s while dragging ({each}); "
              f"view updated {med['updates_per_s']:.1f}/s; up to date {med['settle_s']:.2f} s after release; "
              f"a frame {med['frame_ms']:.0f} ms, of it {med['gui_cpu_ms']:.0f} ms CPU of the window's thread")


if __name__ == "__main__":
    main()
