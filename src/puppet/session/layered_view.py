"""A layered session in the viewer window: every layer's handle from its device, passes recorded over a take.

:class:`LayeredSource` feeds a :class:`~puppet.session.layered.LayeredSession` into the
viewer's editor (its ``handle_source``): once per drawn frame it reads what every
device has delivered (:meth:`LayeredSession.step <puppet.session.layered.LayeredSession.step>`,
not waiting) and hands the editor the handles of the layers that moved, by layer name
(:meth:`~puppet.viewer.handle_source.HandleSource.layer_handles`); a ``mouse`` layer's
handle is the one the mouse drags, passed on to the session. When the layer list
changes in the window (a layer added, deleted or given another source) it binds the
layers to the devices again (:meth:`LayeredSession.rebind
<puppet.session.layered.LayeredSession.rebind>`).

:class:`LayeredPlayback` is the window's Record / Play / Stop and its pass settings
(:class:`~puppet.viewer.passes.Passes`): Record starts a pass — the take loaded plays
back in real time after the pre-roll and its count-in, the layers ticked for recording
are recorded from their devices, the others play their tracks (a layer the take does
not hold keeps its handle) — and Stop writes the new take with every layer's track
(:meth:`LayeredSession.finish_pass <puppet.session.layered.LayeredSession.finish_pass>`,
the same machinery as ``puppet live --over TAKE --layer …``), which is loaded as the
take the next pass plays over. Play / Pause / Seek play the last take with every
layer's handle at its track.

The viewer knows nothing of sessions; imports go one way (session → viewer).
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from ..engine.placement import local_points, world_points
from ..errors import PuppetError
from ..layers import LayeredRig
from ..takes import Take
from ..takes.format import free_take_path
from ..takes.layered import Track
from ..viewer.handle_source import HandleSource
from ..viewer.passes import Passes
from ..viewer.playback import Playback
from .layered import LayeredSession, Source, device_stations, layered_output
from .viewer import TakePlayer

#: How long "go" stays on screen after the pass's start (s).
GO_SHOWN = 1.0
#: Count-in seconds shown (the last ones of the pre-roll).
COUNT_IN = 3
#: The reader thread's wait for samples per step (s).
READ_WAIT = 0.002


def _layered_rig(session: LayeredSession) -> LayeredRig:
    """The session's layered rig (a scene's session is shown by the scene window instead)."""
    if not isinstance(session.rig, LayeredRig):
        raise PuppetError("a scene's session is shown by the scene window, not the layered one")
    return session.rig


def tracks_of(take: Take) -> dict[str, Track]:
    """A take's handle tracks by layer name; a plain take's one track is the layer ``main``."""
    if take.tracks is not None:
        return {t.layer: t for t in take.tracks}
    return {"main": Track("main", take.times, take.handles, "", take.device, take.gaps())}


class LayeredSource(HandleSource):
    """The viewer's handle source for a :class:`LayeredSession` (see the module docstring).

    With ``threaded=True`` a reader thread steps the session at the devices' rate (so
    every sample is processed, and recorded, when it arrives, not when a frame is
    drawn); :attr:`lock` is held around every step and by everything here that
    touches the session. Otherwise :meth:`poll` steps it once per frame.
    """

    def __init__(self, session: LayeredSession, threaded: bool = False):
        self.session = session
        self.rig = _layered_rig(session)
        self.lock = threading.RLock()
        self._sent: dict[str, np.ndarray] = {}
        self._layout = self._layers()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._read, name="puppet-layered-reader", daemon=True)
            self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            with self.lock:
                self._follow_layout()
                try:
                    n = self.session.step(READ_WAIT)
                except ValueError:
                    if self._layers() == self._layout:
                        raise
                    n = 0  # the window changed the layer list mid-step: bound again on the next round
            if not n:
                time.sleep(READ_WAIT)  # let the window take the lock between empty reads

    def _follow_layout(self) -> None:
        """Bind the layers again if the window changed the layer list or a source (not during a pass)."""
        s = self.session
        layout = self._layers()
        if layout != self._layout and not s.recording:
            s.rebind(s.playback, strict=False)
            self._layout = layout
            self._sent = {}

    def close(self) -> None:
        """Stop the reader thread (the session itself is closed by its owner)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _layers(self) -> tuple:
        return tuple((x.name, x.source) for x in self.rig.layers)

    def poll(self) -> np.ndarray | None:
        s = self.session
        with self.lock:
            self._follow_layout()  # the layer list changed in the window
            if self._thread is None:
                s.step(0.0)
        return None  # every layer's handle comes through layer_handles

    def world(self):
        """A walking layer (paper §3.2): (the session's composed world pose, placement, stance key set).

        The session walks the body (its :class:`~puppet.session.drivers.WalkingDriver`,
        root motion and footfalls); the window shows that pose, not one of its own.
        """
        s = self.session
        with self.lock:
            view = s.walking_view()
            if view is None:
                return None
            return s.pose.copy(), view[0], view[1]

    def layer_handles(self) -> dict[str, np.ndarray] | None:
        s = self.session
        out = {}
        with self.lock:
            rows = list(zip(s.bindings, s.handles.copy()))
            view = s.walking_view()
        if view is not None:  # the handles are in the walking character's frame: the window's are in the world
            world = world_points(view[0], np.array([h for _, h in rows]).reshape(-1, 3))
            rows = [(b, world[i]) for i, (b, _) in enumerate(rows)]
        for b, h in rows:
            if b.source.device is None and b.layer not in s.playback:
                continue  # a mouse layer: the editor's handle is the one
            last = self._sent.get(b.layer)
            if last is None or not np.array_equal(last, h):
                out[b.layer] = h.copy()
                self._sent[b.layer] = h.copy()
        return out or None

    def handle_moved(self, layer: str, handle: np.ndarray) -> None:
        s = self.session
        with self.lock:
            view = s.walking_view()
            if view is not None:  # the window's handle is in the world, the session's in the walker's frame
                handle = local_points(view[0], np.asarray(handle, dtype=np.float64).reshape(1, 3))[0]
            for b in s.bindings:
                if b.layer == layer and b.source.device is None and layer not in s.playback:
                    s.set_handle(layer, handle)

    def source_choices(self) -> tuple[str, ...]:
        """First device, mouse, every ``--device`` and every station / hand each one has."""
        out = ["", "mouse"]
        devices = self.session.devices
        for d, device in enumerate(devices):
            if len(devices) > 1:
                out.append(f"device={d + 1}")
            stations = device_stations(device) or ()
            if len(stations) > 4:
                stations = stations[:4]  # a replayed log offers 16; the usual ones suffice here
            for st in stations:
                word = "hand" if device.info.spec.startswith("depthcam") else "station"
                out.append(f"{word}={st}" if d == 0 else f"device={d + 1} {word}={st}")
        return tuple(out)

    @property
    def status(self) -> str:
        s = self.session
        parts = [f"{s.samples} samples"]
        for b in s.bindings:
            d = b.source.device
            if b.layer in s.playback:
                state = "plays back"
            elif d is None:
                state = "mouse"
            else:
                state = f"{s.devices[d].info.spec}{' lost' if s.lost[d] else ''}"
            parts.append(f"{b.layer}: {state}")
        return " | ".join(parts)


class LayeredPlayback(Playback, Passes):
    """Record passes over a take, and play takes back, in the viewer (see the module docstring).

    Parameters
    ----------
    session : LayeredSession
    over : puppet.takes.Take, optional
        The take the first pass plays over (a plain take is the layer ``main``).
    take_path : str or Path
        Where passes are written; names are never reused (``-2``, ``-3``…).
    """

    def __init__(self, session: LayeredSession, over: Take | None = None, take_path="pass.take.jsonl",
                 over_name: str = "", lock=None):
        Playback.__init__(self)
        Passes.__init__(self)
        self.session = session
        self.rig = _layered_rig(session)
        #: Held while the pass starts and ends (the source's reader thread may be stepping the session).
        self.lock = lock if lock is not None else threading.RLock()
        self.over_take = over
        self._over_name = over_name if over is not None else ""
        self.take_path = Path(take_path)
        self.takes: list[Path] = []
        #: The last pass written (or the take given), played by Play.
        self.take: Take | None = over
        self._t0 = float(over.times[0]) if over is not None and len(over) else 0.0
        self._played: TakePlayer | None = None
        #: A live output told ``record_start`` / ``record_stop`` (the window's Send toggle), or None.
        self.output = None

    # -- Passes ------------------------------------------------------------------------
    @property
    def over(self) -> str:
        return self._over_name

    def recordable(self, layer: str) -> bool:
        s = self.session
        try:
            src = Source.parse(layer, self.rig.layer(layer).source)
        except PuppetError:
            return False
        return src.device is not None and src.device < len(s.devices)

    @property
    def take_time(self) -> float | None:
        return self.session.take_time() if self.session.recording else None

    @property
    def count_in(self) -> str | None:
        t = self.take_time
        if t is None:
            return None
        if t < 0:
            left = math.ceil(-t - 1e-9)
            return str(left) if left <= COUNT_IN else None
        return "go" if t < GO_SHOWN else None

    # -- Playback ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        if self.state == "recording":
            return max(self.session.take_time(), 0.0)
        return self._t

    @property
    def duration(self) -> float:
        if self.state == "recording":
            return self.time
        return self.take.duration if self.take is not None and len(self.take) else 0.0

    @property
    def path(self) -> np.ndarray:
        return np.empty((0, 3))  # every layer has its own path; none is drawn

    def record(self) -> None:
        s = self.session
        layers = [x.name for x in self.rig.layers if x.name in self.record_layers and self.recordable(x.name)]
        if not layers:
            raise PuppetError("no layer to record: tick R beside the layers this pass records "
                              "(layers with a device as their source)")
        old = tracks_of(self.over_take) if self.over_take is not None else {}
        playback = {}
        for i, x in enumerate(self.rig.layers):
            if x.name in layers:
                continue
            if x.name in old:
                playback[x.name] = old[x.name]
            else:  # not in the take played over: the layer holds where it is
                h = s.handles[i] if i < len(s.handles) else np.zeros(3)
                playback[x.name] = Track(x.name, np.zeros(1), np.asarray(h, dtype=np.float64).reshape(1, 3),
                                         x.source)
        path = free_take_path(self.take_path)  # names never reused (nor any device log's)
        with self.lock:
            s.rebind(playback)
            # Written as it is recorded, with every device's raw log beside it.
            s.start_pass(layers, preroll=self.preroll, count_in=COUNT_IN, path=path, over=self.over_take)
        self.state = "recording"
        if self.output is not None:
            self.output.event("record_start", str(path))

    def stop(self) -> None:
        s = self.session
        if self.state == "recording" and s.recording:
            meta = {"over": self._over_name, "layers": sorted(self.record_layers)}
            with self.lock:
                take = s.finish_pass(over=self.over_take, meta=meta)
                s.rebind({})  # every layer from its device again
            path = take.path
            self.takes.append(path)
            if self.output is not None:
                self.output.event("record_stop", str(path))
            self.take = self.over_take = take
            self._over_name = path.name
            self._t0 = float(take.times[0]) if len(take) else 0.0
            self._t = 0.0
            s.notify(f"saved {path}: " + ", ".join(f"{t.layer} {len(t.times)} samples" for t in take.tracks or ()))
        elif self.state in ("playing", "paused"):
            self._t = 0.0
        self.state = "idle"

    def play(self) -> None:
        if self.take is None or not len(self.take):
            raise PuppetError("nothing recorded yet: press Record, perform, then Stop")
        self._play()

    def update(self, dt: float, handle) -> np.ndarray | None:
        if self.state == "recording":
            over = self.over_take
            if over is not None and over.duration > 0 and self.session.take_time() >= over.duration:
                self.stop()  # the take played over has ended: so has the pass
            return None
        if self.state == "playing":
            self._advance(dt)
        return None

    def shown_take(self) -> Take | None:
        """The last pass (or the take given) while not recording: the whole-take view shows it."""
        return None if self.state == "recording" else self.take

    def _player(self) -> TakePlayer | None:
        """The take played (composited once per take), as ``puppet replay`` plays it in the window."""
        take = self.take
        if take is None or self.state not in ("playing", "paused") or not len(take):
            return None
        if self._played is None or self._played.take is not take:
            self._played = TakePlayer(take)
        return self._played

    def layer_handles(self) -> dict[str, np.ndarray] | None:
        player = self._player()
        if player is None:
            return None
        return player.layer_handles_at(self._t) or {name: tr.sample_at([self._t0 + self._t])[0]
                                                    for name, tr in tracks_of(player.take).items()}

    def frame(self):
        player = self._player()
        return None if player is None else player.frame_at(self._t)


def open_window(session: LayeredSession, on_message=None, title: str = "puppet live", over: Take | None = None,
                over_name: str = "", take_path=None, record=None, preroll: float = 2.0, start: bool = False,
                threaded: bool = True, send=None, **window_options):
    """A :class:`~puppet.viewer.window.ViewerWindow` showing ``session``: its source, playback and passes wired.

    ``over``: the take the first pass plays over (``over_name``: its file name);
    ``record``: the layers ticked for recording (default: every layer with a device);
    ``start``: begin that pass at once (``puppet live --over TAKE --layer …``); passes
    are written at ``take_path`` (default ``take.take.jsonl``, names never reused).
    Session notices go to ``on_message(text)`` and the window's status line.
    ``threaded``: a reader thread steps the session (:class:`LayeredSource`); close it
    with ``window.editor.handle_source.close()`` before closing the session.
    ``send``: the panel's Send toggle (:class:`puppet.stream.control.SendControl`), or
    None: while it is on, every composed frame of the session goes out (VMC / OSC, as
    ``puppet live --headless --send`` sends them: :func:`~puppet.session.layered.layered_output`),
    with ``record_start`` / ``record_stop`` around each pass.
    ``window_options`` go to the window (size, samples, visible).
    """
    from ..viewer.editor import Editor
    from ..viewer.window import ViewerWindow
    from .loop import DEFAULT_TAKE

    editor = Editor(_layered_rig(session))
    for b in session.bindings:  # a mouse layer starts where the editor puts its handle
        if b.source.device is None and b.layer not in session.playback:
            session.set_handle(b.layer, editor.handle_of(b.layer))
    source = LayeredSource(session, threaded=threaded)
    playback = LayeredPlayback(session, over=over, over_name=over_name, take_path=take_path or DEFAULT_TAKE,
                               lock=source.lock)
    playback.record_layers = set(record) if record else {x.name for x in playback.rig.layers
                                                        if playback.recordable(x.name)}
    playback.preroll = float(preroll)

    def message(text: str) -> None:  # on the reader thread, or the window's
        if on_message is not None:
            on_message(text)
        editor.notify(text)

    session.on_message = message
    if send is not None:
        with source.lock:  # the reader thread may be stepping the session
            session.add_listener(layered_output(send, playback.rig))
        editor.send = playback.output = send
    editor.playback = playback
    editor.passes = playback
    editor.handle_source = source
    try:
        window = ViewerWindow(editor, title=title, **window_options)
    except BaseException:
        source.close()
        raise
    if start:
        playback.record()
    return window
