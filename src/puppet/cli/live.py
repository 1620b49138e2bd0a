"""Live performance commands: ``puppet live``, ``puppet replay`` and ``puppet perform``.

- ``puppet live --device SPEC [--rig RIG] [--record TAKE] [--headless --duration S]``:
  the device drives the rig at its own rate, in the viewer window, or headless with
  a status line (rate, dropped samples, device state, recording time). Record / Stop
  with a device button (the SpaceMouse right button, 1, by default), the R key, or the GUI.
- ``puppet replay LOG|TAKE [--rig RIG] [--headless] [--speed S] [--record TAKE]``:
  a device log replayed through the same loop (``--record`` turns it into a take),
  or a take played back.
- ``puppet perform (--script PATH | --path FILE | --bounce) --out TAKE``: a take
  whose handle motion comes from a script, a path file or a bouncing ball.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import zlib
from pathlib import Path
from typing import Any

DEFAULT_RIG = "wave"


def register(sub) -> None:
    add_live(sub)
    add_replay(sub)
    add_perform(sub)


# -- parsers ---------------------------------------------------------------------------
def _common(p) -> None:
    p.add_argument("--rig", help=f"rig file or built-in rig name (default: {DEFAULT_RIG})")
    p.add_argument("--headless", action="store_true",
                   help="no window: run the loop and print a status line (capture rigs, scripts, tests)")
    p.add_argument("--status-interval", type=float, default=0.5, metavar="S",
                   help="seconds between status lines in headless mode (default 0.5)")
    p.add_argument("--config", action="append", metavar="FILE",
                   help="mapping config file(s) to use instead of the user and project config")
    p.add_argument("--walk", action="store_true",
                   help="walking (paper §3.2): the device steers the body over the ground, the handle stays "
                        "planted under the stance foot (default rig: walk)")
    p.add_argument("--send", action="append", nargs="?", const="", metavar="URL",
                   help="stream every frame to another program: vmc://HOST:PORT (VMC protocol, to VSeeFace, "
                        "Warudo, EVMC4U...; --send alone: the config's [stream] target, else "
                        "vmc://127.0.0.1:39539) or osc://HOST:PORT (puppet's OSC namespace); ?rate=HZ caps "
                        "the frame rate; repeat for several targets (needs puppet[stream])")


def add_live(sub) -> None:
    p = sub.add_parser(
        "live", help="perform live: a device drives the character (record takes)",
        description="Drive the rig live from a device. Record/Stop: a device button (SpaceMouse right button, 1), "
                    "R in the window or in a headless terminal; Set key: left button (0), S (window) or K (terminal).",
    )
    p.add_argument("--device", required=True, metavar="SPEC", action="append",
                   help="device spec, e.g. spacemouse, tracker:fastrak:/dev/ttyUSB0, replay:LOG (see puppet devices); "
                        "repeat it for a layered rig whose layers name several devices (source device=N)")
    _common(p)
    p.add_argument("--record", metavar="TAKE",
                   help="start recording this take at once (NAME.take.jsonl; the raw device log goes beside it)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (headless)")
    p.add_argument("--over", metavar="TAKE",
                   help="record a pass over TAKE: it plays back in real time while the --layer layers are "
                        "recorded; the result (--record) holds every layer's track")
    p.add_argument("--layer", action="append", metavar="NAME",
                   help="with --over: a layer to record (repeatable); without --over a layered rig's --record "
                        "records every layer")
    p.add_argument("--preroll", type=float, default=0.0, metavar="S",
                   help="with --record: seconds before the take starts, counted in (a layered rig, or --over)")
    _scene_options(p)
    p.set_defaults(func=cmd_live)


def _scene_options(p) -> None:
    p.add_argument("--scene", metavar="SCENE",
                   help="drive a scene (NAME.scene.json: several characters): one --device drives the --drive "
                        "character, or --device NAME=SPEC (repeated) gives each character its device; "
                        "a recording is a scene take")
    p.add_argument("--drive", metavar="NAME", help="with --scene and one unnamed device: the character it drives "
                   "(default: the scene's first)")


def add_replay(sub) -> None:
    p = sub.add_parser(
        "replay", help="replay a device log through the live loop, or play a take",
        description="Replay a device log (puppet-devlog) through the same mapping and rig as live input, or "
                    "play a take (puppet-take) back.",
    )
    p.add_argument("file", metavar="LOG|TAKE", nargs="+",
                   help="a device log (.jsonl / .jsonl.gz) or a take (.take.jsonl); several device logs (one per "
                        "device of a layered or scene take) replay together, each as a device, into a layered "
                        "--rig (in the order given: device=1, device=2…) or a --scene")
    _common(p)
    p.add_argument("--speed", type=float, default=1.0, metavar="S",
                   help="playback speed (1 = as recorded, 2 = twice as fast, 0 = as fast as possible)")
    p.add_argument("--loop", action="store_true", help="start again at the end (window)")
    p.add_argument("--record", metavar="TAKE", help="record the replayed log as a take (device logs only)")
    p.add_argument("--actions", action="store_true",
                   help="carry out the log's button actions (set key, record, marker); without it (or --record) "
                        "a replay is read-only: presses are reported, nothing is written, no key is added")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _scene_options(p)
    p.set_defaults(func=cmd_replay)


def add_perform(sub) -> None:
    p = sub.add_parser(
        "perform", help="make a take from a script, a path file or a bouncing ball (no person needed)",
        description="Generate a take whose handle motion is not performed by a person (paper §5). "
                    "--script RUNS THE PYTHON FILE you give (it must define handle(t) -> (x, y, z) in metres, "
                    "and may define DURATION and FPS): only use scripts you trust.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--script", metavar="PATH", help="Python file defining handle(t) -> (x, y, z) (it is run)")
    src.add_argument("--path", metavar="FILE", help="path file: CSV t,x,y,z or JSON [[t, x, y, z], ...]")
    src.add_argument("--bounce", action="store_true", help="a ball under gravity bouncing on the ground")
    p.add_argument("--out", required=True, metavar="TAKE", help="the take to write (NAME.take.jsonl)")
    p.add_argument("--rig", help=f"rig file or built-in rig name (default: {DEFAULT_RIG})")
    p.add_argument("--duration", type=float, metavar="S", help="seconds (script: its DURATION, bounce: 5)")
    p.add_argument("--fps", type=float, metavar="N",
                   help="samples per second (script/bounce: 120; a path file is resampled only if given)")
    p.add_argument("--restitution", type=float, default=0.8, help="bounce: vertical speed kept per bounce (0..1)")
    p.add_argument("--floor", type=float, metavar="Y",
                   help="bounce: ground height in metres (default: the lowest key, so the ball sweeps the keys)")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=cmd_perform)


# -- shared helpers -------------------------------------------------------------------
def load_rig(spec):
    from ..rigs import open_rig

    return open_rig(spec or DEFAULT_RIG)


def load_mapping_config(paths):
    from ..devices.config import load_config

    if paths:
        for p in paths:
            if not Path(p).is_file():
                from ..errors import PuppetError

                raise PuppetError(f"{p}: no such config file")
    return load_config(paths) if paths else load_config()


class StatusPrinter:
    """Prints status lines and notices on stderr: redrawn in place on a terminal, one per line otherwise."""

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", None) and self.stream.isatty())
        self._drawn = False

    def status(self, status) -> None:
        line = status.line()
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
            self._drawn = True
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        if self._drawn:
            self.stream.write("\r\x1b[K")
            self._drawn = False
        self.stream.write(f"puppet: {text}\n")
        self.stream.flush()

    def done(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


class TerminalKeys:
    """Single keys from a terminal without Enter (R record/stop, K set key, M marker, Q quit).

    Does nothing when stdin is not a terminal (pipes, tests, services).
    """

    def __init__(self):
        self._old = None
        self.fd = None
        try:
            if sys.stdin is not None and sys.stdin.isatty():
                import termios
                import tty

                self.fd = sys.stdin.fileno()
                self._old = termios.tcgetattr(self.fd)
                tty.setcbreak(self.fd)
        except (OSError, ImportError, ValueError):
            self.fd = None

    def read(self) -> str:
        """Keys typed since the last call (lowercase), '' if none."""
        if self.fd is None:
            return ""
        import select

        out = ""
        while select.select([self.fd], [], [], 0)[0]:
            ch = os.read(self.fd, 1)
            if not ch:
                break
            out += ch.decode(errors="ignore").lower()
        return out

    def close(self) -> None:
        if self._old is not None and self.fd is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._old)
            self._old = None


class _Stop:
    """SIGTERM / SIGINT set a flag so the loop ends cleanly and the take is saved."""

    def __init__(self):
        self.flag = False
        self._old = {}
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not the main thread
                pass

    def _handler(self, signum, frame) -> None:
        self.flag = True

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_headless(session, duration=None, status_interval=0.5, printer=None, progress=None) -> bool:
    """Run ``session`` without a window until ``duration``, the end of a replay, Q, or a signal.

    Returns True if it was interrupted (signal or Q).
    """
    printer = printer or StatusPrinter()
    keys = TerminalKeys()
    stop = _Stop()
    quit_ = False

    def should_stop() -> bool:
        nonlocal quit_
        for ch in keys.read():
            if ch == "r":
                session.perform("record")
            elif ch in ("k", " "):
                session.set_key()
            elif ch == "m":
                session.marker()
            elif ch == "q":
                quit_ = True
        if progress is not None:
            progress(session.samples)
        return stop.flag or quit_

    try:
        session.run(duration=duration, on_status=None if progress is not None else printer.status,
                    status_interval=status_interval, should_stop=should_stop)
    finally:
        keys.close()
        stop.restore()
        printer.done()
    return stop.flag or quit_


def summary_lines(session) -> list[str]:
    """What a finished session prints: samples, latency, takes."""
    lat = session.latency.summary()
    st = session.device.stats
    lines = [f"{session.samples} samples, dropped {st.dropped}, skipped {st.skipped}, "
             f"reconnects {st.reconnects}"]
    if lat["samples"]:
        line = (f"added latency arrival→pose: p50 {lat['pose_p50_ms']:.3f} ms, p99 {lat['pose_p99_ms']:.3f} ms, "
                f"max {lat['pose_max_ms']:.3f} ms")
        if lat["shown_p50_ms"] == lat["shown_p50_ms"]:  # not NaN: a window showed frames
            line += f"; arrival→shown p50 {lat['shown_p50_ms']:.1f} ms, p99 {lat['shown_p99_ms']:.1f} ms"
        lines.append(line)
    for p in session.takes:
        lines.append(f"take: {p}")
    return lines


def run_window(rig, session=None, take=None, speed: float = 1.0, loop: bool = True, title="puppet live",
               send=None) -> int:
    """The viewer window with the session as handle source and a take-recording playback.

    ``send``: the panel's Send toggle (:class:`puppet.stream.control.SendControl`), or None.
    """
    from ..session.viewer import SessionPlayback, SessionSource
    from ..viewer.editor import Editor
    from ..viewer.window import ViewerWindow

    editor = Editor(rig, handle=session.handle if session is not None else None)
    playback = SessionPlayback(session, take=take)
    playback.speed = speed
    playback.loop = loop
    editor.playback = playback
    editor.send = send
    window = ViewerWindow(editor, title=title)
    if session is not None:
        editor.handle_source = SessionSource(session, camera=lambda: window.camera, threaded=True)
    if take is not None:
        playback.play()
    # SIGTERM / Ctrl+C in the terminal close the window cleanly (the take is saved).
    stop = _Stop()
    window.on_frame.append(_follow(window, stop))
    try:
        return window.run()
    finally:
        stop.restore()
        window.close()
        window.glfw.terminate()


def _follow(window, stop):
    """A per-frame hook: close the window on SIGTERM / Ctrl+C, and keep a walking body in view.

    The camera's target moves with the body's ground position (the editor's
    ``walking`` placement), so the character stays where the user put it on screen.
    """
    followed: list[tuple[float, float]] = []  # the body's last ground position

    def follow(dt: float) -> None:
        if stop.flag:
            window.should_quit = True
        walking = window.editor.walking
        if walking is not None:
            x, z = float(walking[1][0]), float(walking[1][1])
            if followed:
                window.camera.target = window.camera.target + [x - followed[0][0], 0.0, z - followed[0][1]]
            followed[:] = [(x, z)]

    return follow


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _make_session(device, rig, config, take_path, printer, button_record=True, walk=False, button_actions=True):
    from ..session import LiveSession

    walker = None
    if walk:
        from ..walk import Walker, walking_feet

        if rig.ik is None:
            from ..errors import PuppetError

            raise PuppetError("--walk needs a walking rig with a foot as its IK effector (e.g. --rig walk)")
        walker = Walker(rig, walking_feet(rig))
    return LiveSession(device, rig, config=config, take_path=take_path, on_message=printer.message,
                       button_record=button_record, button_actions=button_actions, walker=walker)


def send_targets(args, config) -> list:
    """The ``--send`` targets, parsed (``--send`` alone: the config's default target)."""
    from ..stream.targets import default_target, parse_target

    return [parse_target(url) if url else default_target(config) for url in (getattr(args, "send", None) or [])]


def stream_output(targets, rig, weights=None):
    """A :class:`puppet.stream.StreamOutput` for ``targets`` (None when there are none)."""
    if not targets:
        return None
    from ..stream import StreamOutput

    return StreamOutput(targets, rig.skeleton, weights=weights)


def send_control(targets, config, rig, weights=None, per_frame: bool = False):
    """The viewer's Send toggle: on for ``targets``, else off with the config's default target."""
    from ..stream.control import SendControl
    from ..stream.targets import default_target

    return SendControl(targets or [default_target(config)], rig.skeleton, weights=weights,
                       enabled=bool(targets), per_frame=per_frame)


def _run_session(args, spec: str, rig, printer, duration=None, progress=None) -> int:
    from .. import devices

    config = load_mapping_config(args.config)
    targets = send_targets(args, config)
    if targets:
        from ..stream import StreamOutput

        StreamOutput.check(targets, rig.skeleton)  # refuse a character without a humanoid map before opening
    device = devices.open(spec)
    record = getattr(args, "record", None)
    replaying = device.transport.finite
    # A replayed log recorded as a take is recorded whole: its own record presses do not cut it.
    button_record = not (record and replaying)
    # `puppet replay` is read-only unless asked: the log's presses are reported, not carried out.
    # --record TAKE asks for the log as performed (its key presses become the take's key events,
    # its record presses do not cut it); `puppet live --device replay:LOG` acts like a live device.
    button_actions = getattr(args, "actions", True) or bool(record)
    send = None
    try:
        session = _make_session(device, rig, config, record, printer, button_record,
                                walk=getattr(args, "walk", False), button_actions=button_actions)
        if args.headless:
            output = stream_output(targets, rig, weights=session.weights)
        else:  # the window's Send toggle: on for --send targets, else off with the config's default target
            output = send = send_control(targets, config, rig, session.weights)
    except BaseException:
        device.close()
        raise
    if output is not None:
        session.add_output(output)
        if targets:
            printer.message("sending to " + ", ".join(t.url for t in targets))
    try:
        if record:
            session.start_recording(record, meta={"scene": str(args.scene)})
        if args.headless:
            run_headless(session, duration, args.status_interval, printer, progress)
        else:
            if not _has_display():
                from ..errors import PuppetError

                raise PuppetError("no display (DISPLAY is not set), so no window can open; "
                                  "add --headless to run without one")
            run_window(rig, session=session, title=f"puppet — {device.info.spec}", send=send)
    finally:
        if progress is not None:
            progress.close()
        session.close()
        if output is not None:
            output.close()
    for line in summary_lines(session):
        printer.message(line)
    if targets:
        printer.message(output.status())
    return 0


# -- handlers ----------------------------------------------------------------------------
def cmd_live(args) -> int:
    from ..errors import PuppetError

    if args.duration is not None and not args.duration > 0:
        raise PuppetError(f"--duration must be a positive number of seconds, got {args.duration}")
    if args.duration is not None and not args.headless:
        raise PuppetError("--duration is for --headless runs (close the window to stop)")
    from ..layers import open_layered

    if args.scene or args.drive:
        return _run_scene(args, args.device, StatusPrinter())
    if args.over or args.layer:
        return _run_pass(args, StatusPrinter())
    layered = open_layered(args.rig or ("walk" if args.walk else DEFAULT_RIG))
    if len(args.device) > 1 or not layered.plain:
        return _run_layered(args, layered, StatusPrinter())
    rig = load_rig(args.rig or ("walk" if args.walk else None))
    return _run_session(args, args.device[0], rig, StatusPrinter(), duration=args.duration)


def _run_layered(args, rig, printer) -> int:
    """Several devices / a layered rig: every layer driven by its source (puppet.session.layered).

    ``--record TAKE``: a first pass, every layer's track recorded at once (after
    ``--preroll`` s, counted in), written as it is recorded.
    """
    if args.walk and rig.walking() is None:  # --walk: the lowest layer walks (the rig file may say which)
        rig.layers[0].walk = True
    rig.check()
    return _run_layered_session(args, rig, printer)


def _run_pass(args, printer) -> int:
    """``--over TAKE --layer NAME``: record the chosen layers while the others play back."""
    from ..errors import PuppetError
    from ..layers import LayeredRig, open_layered
    from ..takes import Take
    from ..takes.layered import Track

    if not args.over or not args.layer:
        raise PuppetError("a pass needs both --over TAKE and --layer NAME (the layers to record)")
    if not args.record:
        raise PuppetError("a pass writes a new take: give --record TAKE (the take played back is kept as it is)")
    over = Take.load(args.over)
    final = over.final_rig()
    if isinstance(final, LayeredRig):  # a layered take: a track per layer
        rig, old = final, {t.layer: t for t in over.tracks or []}
    else:  # a take of a plain rig: its one track is the layer "main"
        rig = LayeredRig.from_rig(final)
        old = {"main": Track("main", over.times, over.handles, "", over.device, over.gaps())}
    if args.rig:
        rig = open_layered(args.rig)
    playback = {name: track for name, track in old.items() if name not in args.layer}
    return _run_layered_session(args, rig, printer, over=over, playback=playback)


def _run_layered_session(args, rig, printer, over=None, playback=None) -> int:
    """The headless loop of a layered rig: live, a first pass (``--record``) or a pass over a take."""
    import time

    from .. import devices
    from ..errors import PuppetError
    from ..session.layered import LayeredSession, layered_output

    if not args.preroll >= 0:
        raise PuppetError(f"--preroll must be seconds ≥ 0, got {args.preroll}")
    if args.preroll and not args.record:
        raise PuppetError("--preroll counts in a recording: give --record TAKE")
    config = load_mapping_config(args.config)
    if not args.headless and not _has_display():  # the window: every layer's handle, the layer list, passes (R)
        raise _no_display()
    targets = send_targets(args, config)
    if targets:
        from ..stream import StreamOutput

        StreamOutput.check(targets, rig.skeleton)  # before a device is opened
    if not args.headless:
        return _layered_window(args, rig, over, config, printer, targets)
    output = stream_output(targets, rig)
    opened = []
    try:
        for spec in args.device:
            opened.append(devices.open(spec))
        session = LayeredSession(opened, rig, config, on_message=printer.message, playback=playback)
        if output is not None:
            session.add_listener(layered_output(output, rig))
            printer.message("sending to " + ", ".join(t.url for t in targets))
        if args.record:
            meta = {"over": str(args.over), "layers": args.layer} if over is not None else None
            session.start_pass(args.layer if over is not None else None, preroll=args.preroll,
                               path=args.record, over=over, meta=meta)
            if output is not None:
                output.event("record_start", str(args.record))
    except BaseException:
        for device in opened:
            device.close()
        if output is not None:
            output.close()
        raise
    length = args.duration if args.duration is not None else (over.duration if over is not None else None)
    stop = _Stop()
    take = None
    try:
        end = None if length is None or args.record else time.monotonic() + length
        next_status = 0.0
        while not stop.flag:
            if args.record and length is not None and session.take_time() >= length:
                break
            if end is not None and time.monotonic() >= end:
                break
            if opened and all(session.ended) and all(d.transport.finite for d in opened):
                break  # every device is a replayed log that has run out
            session.step()
            now = time.monotonic()
            if now >= next_status:
                next_status = now + args.status_interval
                clock = f"{session.take_time():+.2f} s  " if args.record else ""
                printer.message(clock + _layered_status(session, output))
        if args.record:
            take = session.finish_pass()
            if output is not None:
                output.event("record_stop", str(args.record))
    finally:
        stop.restore()
        session.close()
        if output is not None:
            output.event("end")
            output.close()
    printer.message(_layered_status(session, output))
    lat = session.latency.summary()
    printer.message(f"arrival → pose: p50 {lat['pose_p50_ms']:.3f} ms, p99 {lat['pose_p99_ms']:.3f} ms "
                    f"over {lat['samples']} samples")
    if take is not None:
        printer.message(f"saved {args.record}: " + ", ".join(f"{t.layer} {len(t.times)} samples"
                                                             for t in take.tracks))
    return 0


def _layered_window(args, rig, over, config, printer, targets=()) -> int:
    """The layered session in the window; with ``--record`` its pass (over ``over``, if given) starts at once.

    The panel's Send toggle is on for ``targets`` (``--send``), else off with the
    config's default target, as in the single-rig window.
    """
    from .. import devices
    from ..session.layered import LayeredSession

    opened = []
    try:
        for spec in args.device:
            opened.append(devices.open(spec))
        session = LayeredSession(opened, rig, config, on_message=printer.message)
    except BaseException:
        for device in opened:
            device.close()
        raise
    send = send_control(list(targets), config, rig)
    if targets:
        printer.message("sending to " + ", ".join(t.url for t in targets))
    name = Path(args.over).name if over is not None else ""
    title = f"puppet — pass over {name}" if over is not None else f"puppet — {', '.join(args.device)}"
    try:
        code = run_layered_window(session, printer, title=title, over=over, over_name=name,
                                  take_path=args.record, record=args.layer if over is not None else None,
                                  preroll=args.preroll if args.record else 2.0, start=bool(args.record),
                                  send=send)
    finally:
        session.close()
        send.event("end")
        send.close()
    if send.enabled:
        printer.message(send.status())
    return code


def run_layered_window(session, printer=None, title="puppet live", over=None, over_name="", take_path=None,
                       record=None, preroll: float = 2.0, start: bool = False, send=None) -> int:
    """The viewer window for a layered session: every layer's handle from its device, passes with R.

    ``over``: the take the first pass plays over (``over_name`` its file name);
    ``record``: the layers ticked for recording (default every layer with a device);
    ``start``: begin that pass at once (``puppet live --over TAKE --layer …``).
    Passes are written at ``take_path`` (default ``take.take.jsonl``; names never reused).
    ``send``: the panel's Send toggle (:class:`puppet.stream.control.SendControl`), or None.
    A walking layer's body is followed by the camera, as in the single-rig window.
    """
    from ..session.layered_view import open_window

    stop = _Stop()  # before the window shows: SIGTERM / Ctrl+C from then on close it cleanly (a pass is saved)
    try:
        window = open_window(session, printer.message if printer is not None else None, title=title, over=over,
                             over_name=over_name, take_path=take_path, record=record, preroll=preroll, start=start,
                             send=send)
    except BaseException:
        stop.restore()
        raise
    editor = window.editor
    playback = editor.playback
    window.on_frame.append(_follow(window, stop))
    try:
        return window.run()
    finally:
        if playback.state == "recording":
            playback.stop()  # closing the window ends the pass: it is saved
        if editor.handle_source is not None:
            editor.handle_source.close()
        stop.restore()
        window.close()
        window.glfw.terminate()


def _run_scene(args, device_args, printer) -> int:
    """``--scene SCENE``: the scene's characters driven by the devices (puppet.session.scene)."""
    from .. import devices
    from ..errors import PuppetError
    from ..scene import Scene
    from ..session.scene import SceneSession, bind_devices, run_window, split_device
    from ..takes.format import free_take_path

    if not args.scene:
        raise PuppetError("--drive NAME picks a character of a scene: give --scene SCENE too")
    unsupported = [name for name, value in (("--rig", args.rig), ("--walk", args.walk), ("--send", args.send),
                                            ("--over", getattr(args, "over", None)),
                                            ("--layer", getattr(args, "layer", None))) if value]
    if unsupported:
        raise PuppetError(f"{', '.join(unsupported)}: not available with --scene (each character has its rig "
                          "in the scene file)")
    if not args.headless and not _has_display():
        raise _no_display()
    scene = Scene.load(args.scene)
    specs, owners = bind_devices(scene, list(device_args), args.drive)
    # In the window one unnamed device drives whichever character is selected (first: --drive's).
    follow = not args.headless and len(specs) == 1 and not any(split_device(d, scene)[0] for d in device_args)
    if follow:
        owners = {name: [0] for name in scene.names}
    config = load_mapping_config(args.config)
    record = getattr(args, "record", None)
    if record:
        target = Path(record)
        if not target.absolute().parent.is_dir():
            raise PuppetError(f"--record {record}: folder {target.absolute().parent} does not exist")
        record = free_take_path(target)
    opened = []
    try:
        for spec in specs:
            opened.append(devices.open(spec))
        session = SceneSession(opened, scene, owners, config, on_message=printer.message,
                               drive=(args.drive or scene.names[0]) if follow else None)
    except BaseException:
        for device in opened:
            device.close()
        raise
    printer.message("driving " + ", ".join(f"{name} by {', '.join(specs[i] for i in owners[name])}"
                                           for name in session.driven))
    stop = _Stop()
    take = None
    try:
        if record:
            session.start_recording(record, meta={"scene": str(args.scene)})
        if args.headless:
            session.run(getattr(args, "duration", None), should_stop=lambda: stop.flag, on_status=printer.message,
                        status_interval=args.status_interval)
        else:
            run_window(session, follow, title=f"puppet live — {Path(args.scene).name}")
        if record:
            take = session.finish_recording()
    finally:
        stop.restore()
        session.close()
    printer.message(session.status_line())
    lat = session.latency.summary()
    if lat["samples"]:
        printer.message(f"arrival → pose: p50 {lat['pose_p50_ms']:.3f} ms, p99 {lat['pose_p99_ms']:.3f} ms "
                        f"over {lat['samples']} samples")
    if take is not None:
        printer.message(f"take: {take.path} (" + ", ".join(
            f"{t.character}/{t.layer} {len(t.times)} samples" for t in take.tracks) + ")")
    return 0


def _replay_scene_take(args, printer) -> int:
    """``puppet replay SCENE_TAKE``: every character's poses from its tracks (headless: a status line)."""
    from ..errors import PuppetError
    from ..takes.scene import SceneTake

    take = SceneTake.load(args.file)
    if take.truncated:
        printer.message(f"note: {args.file} was cut off by a crash; the partial last line was skipped")
    if args.rig or args.walk or args.send:
        raise PuppetError("--rig, --walk and --send: not available when replaying a scene take")
    if not args.headless:
        raise PuppetError("a scene take replays --headless in this version (puppet render TAKE --time S "
                          "shows a moment of it)")
    poses = {name: take.poses(name) for name in take.scene.names}
    if args.speed > 0 and take.duration > 0:
        start = time.monotonic()
        stop = _Stop()
        try:
            while not stop.flag:
                t = (time.monotonic() - start) * args.speed
                if t > take.duration:
                    break
                at = float(take.times[0]) + t
                printer.message(f"play {t:6.2f} / {take.duration:.2f} s  " + " | ".join(
                    f"{name} [{', '.join(f'{v:+.3f}' for v in take.tracks_of(name)[0].sample_at([at])[0])}]"
                    for name in take.scene.names))
                time.sleep(max(min(args.status_interval, (take.duration - t) / args.speed), 0.0))
        finally:
            stop.restore()
    printer.message(f"{args.file}: scene of {len(take.scene)} characters ({', '.join(take.scene.names)}), "
                    f"driven {', '.join(take.driven()) or 'none'}; {len(take)} sample times, "
                    f"{take.duration:.2f} s; " + ", ".join(f"{n} {len(p.root)} poses" for n, p in poses.items()))
    return 0


def _layered_status(session, output=None) -> str:
    parts = [f"{session.samples} samples"]
    for b, h in zip(session.bindings, session.handles):
        d = b.source.device
        state = ("playback" if b.layer in session.playback else "mouse") if d is None \
            else ("lost" if session.lost[d] else "ok")
        parts.append(f"{b.layer} [{h[0]:.3f}, {h[1]:.3f}, {h[2]:.3f}] {state}")
    if output is not None:
        parts.append(output.status())
    return " | ".join(parts)


def sniff(path) -> str:
    """``"take"`` or ``"devlog"`` from a file's header line (gzip allowed); a clear error otherwise."""
    import gzip

    from ..errors import FileFormatError, PuppetError
    from ..schema import parse_json

    path = Path(path)
    if not path.is_file():
        raise PuppetError(f"{path}: no such file (a device log .jsonl/.jsonl.gz or a take .take.jsonl)")
    with open(path, "rb") as f:
        head = f.read(2)
        f.seek(0)
        stream = gzip.GzipFile(fileobj=f) if head == b"\x1f\x8b" else f
        try:
            line = stream.readline(1 << 24)
        except (OSError, EOFError, zlib.error):
            raise FileFormatError(path, "cannot decompress the file") from None
    try:
        fmt = parse_json(line).get("format")
    except (ValueError, AttributeError, UnicodeDecodeError):
        fmt = None
    if fmt == "puppet-take":
        return "take"
    if fmt == "puppet-devlog":
        return "devlog"
    raise FileFormatError(path, "neither a device log (puppet-devlog) nor a take (puppet-take)", "format", line=1)


def _count_records(path) -> int:
    from ..devices.devlog import LogReader

    n = 0
    for _ in LogReader(path):
        n += 1
    return n


def cmd_replay(args) -> int:
    from ..errors import PuppetError

    if not (args.speed >= 0 and args.speed != float("inf")):
        raise PuppetError(f"--speed must be a number ≥ 0 (1 = as recorded, 0 = as fast as possible), got {args.speed}")
    files = list(args.file)
    kinds = [sniff(f) for f in files]
    if len(files) > 1 and "take" in kinds:
        raise PuppetError(f"{files[kinds.index('take')]}: a take plays back alone; several files are device logs "
                          "replayed together")
    args.file = files[0]
    printer = StatusPrinter()
    if len(files) > 1 or (kinds[0] == "devlog" and not (args.scene or args.drive) and _layered_rig(args)):
        return _replay_layered(args, files, printer)
    kind = kinds[0]
    if kind == "take":
        if args.record:
            raise PuppetError(f"{args.file}: --record turns a device log into a take; this is already a take")
        from ..takes.scene import is_scene_take

        if args.scene or args.drive:
            raise PuppetError(f"{args.file}: --scene and --drive replay a device log into a scene; a take "
                              "plays back as it was recorded (a scene take holds its scene)")
        if is_scene_take(args.file):
            return _replay_scene_take(args, printer)
        return _replay_take(args, printer)
    if args.scene or args.drive:
        return _run_scene(args, [_replay_spec(args.file, args.speed)], printer)
    rig = load_rig(args.rig or ("walk" if args.walk else None))
    spec = f"replay:{args.file}?speed={args.speed:g}" + ("&loop=1" if args.loop and not args.headless else "")
    progress = None
    if args.headless and args.speed == 0 and not args.quiet:
        from ..progress import Progress

        total = _count_records(args.file)
        progress = Progress(f"replay {Path(args.file).name}", total=total)
        if not progress.enabled:
            progress = None
    return _run_session(args, spec, rig, printer, progress=progress)


def _replay_spec(path, speed: float, character: str | None = None) -> str:
    """The device spec replaying the log at ``path`` (``NAME=`` first: the scene character it drives)."""
    return (f"{character}=" if character else "") + f"replay:{path}?speed={speed:g}"


def _layered_rig(args):
    """The ``--rig`` of a replay as a layered rig, when it has layers (None for a plain rig or none given)."""
    from ..layers import open_layered

    if not args.rig:
        return None
    rig = open_layered(args.rig)
    return None if rig.plain else rig


def _replay_layered(args, files: list[str], printer) -> int:
    """``puppet replay LOG [LOG…]`` into a layered ``--rig`` or a ``--scene``: each log replayed as a device.

    With ``--record NEW`` it is a first pass (every layer recorded) or a scene take;
    the logs recorded beside a layered or scene take say where that take started on
    their clocks (``take_start``), so the new take's tracks are the old one's.
    """
    from ..devices.devlog import LogReader
    from ..errors import PuppetError

    if args.scene:
        headers = [LogReader(f).header for f in files]
        named = [h.get("character") for h in headers]
        if len(files) > 1 and not all(isinstance(n, str) and n for n in named):
            missing = files[[isinstance(n, str) and bool(n) for n in named].index(False)]
            raise PuppetError(f"{missing}: this log does not say which character it drove (only logs recorded "
                              "beside a scene take do); replay it alone with --drive NAME, or run puppet live "
                              "--scene SCENE --device NAME=replay:LOG… ")
        specs = [_replay_spec(f, args.speed, n if len(files) > 1 else None) for f, n in zip(files, named)]
        return _run_scene(args, specs, printer)
    if args.drive:
        raise PuppetError("--drive NAME picks a character of a scene: give --scene SCENE too")
    rig = _layered_rig(args)
    if rig is None:
        from ..layers import open_layered

        rig = open_layered(args.rig or ("walk" if args.walk else DEFAULT_RIG))
    unsupported = [name for name, on in (("--actions", args.actions), ("--loop", args.loop)) if on]
    if unsupported:
        raise PuppetError(f"{', '.join(unsupported)}: not available when replaying into a layered rig")
    args.device = [_replay_spec(f, args.speed) for f in files]
    args.over, args.layer, args.preroll, args.duration = None, None, 0.0, None
    return _run_layered(args, rig, printer)


def _replay_take(args, printer) -> int:
    from ..progress import Progress
    from ..session.viewer import TakePlayer
    from ..takes import Take

    take = Take.load(args.file)
    if take.truncated:
        printer.message(f"note: {args.file} was cut off by a crash; the partial last line was skipped "
                        f"(`puppet take repair {args.file}` rewrites it cleanly)")
    take.require_samples(1, "replay")
    rig: Any = None  # a Rig, or a LayeredRig for a layered take: the edited layers composite it
    if args.rig and take.tracks is not None:
        from ..layers import open_layered

        rig = open_layered(args.rig)
    elif args.rig:
        rig = load_rig(args.rig)
    config = load_mapping_config(args.config)
    targets = send_targets(args, config)
    if targets:
        from ..stream import StreamOutput

        StreamOutput.check(targets, (rig or take.rig).skeleton)
    if not args.headless:
        if not _has_display():
            raise _no_display()
        shown = rig if rig is not None else take.final_rig()
        send = send_control(targets, config, shown, per_frame=True)  # the window sends what it shows
        try:
            return run_window(shown, take=take, speed=args.speed or 1.0, loop=args.loop,
                              title=f"puppet — {Path(args.file).name}", send=send)
        finally:
            send.close()
    # Headless: evaluate every sample with the rig (non-destructive: poses from the trajectory).
    with Progress(f"evaluate {Path(args.file).name}", enabled=False if args.quiet else None) as bar:
        poses = take.poses(rig=rig, progress=bar)
    player = TakePlayer(take)
    if targets:
        output = stream_output(targets, rig or take.rig)
        printer.message("sending to " + ", ".join(t.url for t in output.targets))
        try:
            _stream_take(take, poses, output, args.speed, printer, args.status_interval)
        finally:
            output.close()
        printer.message(output.status())
    elif args.speed > 0 and player.duration > 0:
        start = time.monotonic()
        stop = _Stop()
        try:
            while not stop.flag:
                t = (time.monotonic() - start) * args.speed
                if t > player.duration:
                    break
                h = player.handle_at(t)
                printer.status(_TakeStatus(t, player.duration, h, take.rate, args.speed))
                time.sleep(max(min(args.status_interval, (player.duration - t) / args.speed), 0.0))
        finally:
            stop.restore()
            printer.done()
    from .capture import root_text, take_summary

    gaps = take.gaps()
    printer.message(f"{args.file}: {len(take)} samples, {take.duration:.2f} s at {take.rate:.0f} Hz, "
                    f"{len(take.events)} events, {len(gaps)} gaps, {len(poses.root)} poses; "
                    f"root {root_text(take_summary(take))}")
    return 0


def _stream_take(take, poses, output, speed: float, printer, status_interval: float) -> None:
    """Send a take's frames at its own timing (``speed`` times faster; 0: at once), markers as events."""
    import numpy as np

    times = take.times - take.times[0]
    markers = sorted((e.t, str(e.data.get("label", ""))) for e in take.markers())
    # A layered take: every layer's handle too (/puppet/layer/handle), each its track's at the sample times.
    layers = None
    if take.tracks is not None:
        layers = ([tr.layer for tr in take.tracks],
                  np.stack([tr.sample_at(take.times) for tr in take.tracks], axis=1))
    stop = _Stop()
    start = time.monotonic()
    next_status = start
    try:
        for i, t in enumerate(times):
            if stop.flag:
                break
            if speed > 0:
                wait = start + t / speed - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            while markers and markers[0][0] <= t:
                mt, label = markers.pop(0)
                output.event("marker", float(mt), label)
            output.frame(float(t), take.handles[i], poses[i], None if layers is None else (layers[0], layers[1][i]))
            now = time.monotonic()
            if now >= next_status:
                printer.status(_TakeStatus(float(t), float(times[-1]), take.handles[i], take.rate, speed,
                                           output.status()))
                next_status = now + status_interval
    finally:
        stop.restore()
        printer.done()


class _TakeStatus:
    def __init__(self, t, duration, handle, rate, speed, output=None):
        self.t, self.duration, self.handle, self.rate, self.speed = t, duration, handle, rate, speed
        self.output = output

    def line(self) -> str:
        x, y, z = self.handle
        line = (f"play {self.t:6.2f} / {self.duration:.2f} s  {self.rate:.1f} Hz take  speed {self.speed:g}x  "
                f"handle [{x:+.3f} {y:+.3f} {z:+.3f}]")
        return line + (f"  {self.output}" if self.output else "")


def _no_display():
    from ..errors import PuppetError

    return PuppetError("no display (DISPLAY is not set), so no window can open; add --headless to run without one")


def cmd_perform(args) -> int:
    import numpy as np

    from ..errors import PuppetError
    from ..session import perform

    out = Path(args.out)
    if out.exists() and not args.force:
        raise PuppetError(f"{out}: exists; choose another name or pass --force to replace it")
    if not out.absolute().parent.is_dir():
        raise PuppetError(f"{out}: folder {out.absolute().parent} does not exist")
    for name in ("duration", "fps"):
        value = getattr(args, name)
        if value is not None and not (value > 0 and value != float("inf")):
            raise PuppetError(f"--{name} must be a positive number, got {value}")
    rig = load_rig(args.rig)
    if args.script:
        print(f"puppet: running {args.script} (user code, run on request)", file=sys.stderr)
        traj = perform.from_script(args.script, args.duration, args.fps)
    elif args.path:
        traj = perform.from_path_file(args.path)
        if args.fps is not None and len(traj.times) > 1:
            end = traj.times[-1] if args.duration is None else min(args.duration, traj.times[-1])
            times = np.arange(int(np.floor(end * args.fps + 1e-9)) + 1) / args.fps
            handles = np.stack([np.interp(times, traj.times, traj.handles[:, k]) for k in range(3)], axis=1)
            traj = perform.Trajectory(times, handles, traj.source, {**traj.meta, "fps": args.fps})
        elif args.duration is not None:
            keep = traj.times <= args.duration + 1e-9
            traj = perform.Trajectory(traj.times[keep], traj.handles[keep], traj.source, traj.meta)
    else:
        kw = {"restitution": args.restitution}
        if args.floor is not None:
            kw["floor"] = args.floor
        traj = perform.bounce_for_rig(rig, args.duration or perform.DEFAULT_DURATION,
                                      args.fps or perform.DEFAULT_FPS, **kw)
    take = perform.make_take(rig, traj)
    take.save(out)
    print(f"puppet: wrote {out} ({len(take)} samples, {take.duration:.2f} s, from {traj.source}); "
          f"export it: puppet export {out} --out {out.name.split('.')[0]}.glb", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    """``python -m puppet.cli.live live|replay|perform ...``: these commands without the full CLI."""
    from ..errors import PuppetError

    parser = argparse.ArgumentParser(prog="puppet")
    register(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except PuppetError as err:
        print(f"puppet: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
