"""Several characters live: a :class:`puppet.scene.Scene` driven by one device or one per character.

The scene's characters are bound to the ``--device`` specs and then run by the layered
session's machinery (:class:`puppet.session.layered.LayeredSession`: reading every
device, one mapping per handle, lost devices holding their handles, recording tracks):
:class:`SceneRig` presents every layer of every character as one layer of that session,
named ``CHARACTER/LAYER``, with its source pointing at the character's own devices.

Which device drives whom (:func:`bind_devices`):

- ``--device SPEC --drive NAME``: the one device drives character NAME (default: the
  first), the others hold their handles;
- ``--device NAME=SPEC`` (repeated): each named character its device; a character named
  twice gets two devices, which its layers' sources count from 1 (``device=2``), as
  they do for a layered rig alone. Characters with no device hold.

A recording (:meth:`SceneSession.start_recording` … :meth:`finish_recording`) is a scene
take (:mod:`puppet.takes.scene`), written as it is recorded: every character layer's
track, starting with its handle at t = 0, then each sample as its device gave it — a
held character's track keeps that one sample — so the take records which character
each handle drove, and when.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PuppetError
from ..layers import LayerError
from ..scene import NAME_PATTERN, Scene, default_handle
from .layered import LayeredSession, Source

if TYPE_CHECKING:
    from ..takes.scene import SceneTakeWriter


@dataclass
class _Bound:
    """One character layer as a layer of the layered session: its name ``CHARACTER/LAYER`` and source."""

    name: str
    source: str
    character: str
    layer: str


def split_device(text: str, scene: Scene) -> tuple[str | None, str]:
    """``NAME=SPEC`` → (NAME, SPEC) when NAME is a character of the scene; else (None, text).

    Device specs have ``=`` in their options (``replay:LOG?speed=0``), never before a
    ``:`` or ``?``, so a name is only what precedes the first ``=`` and is a valid name.
    """
    name, eq, spec = text.partition("=")
    if eq and NAME_PATTERN.match(name) and ":" not in name:
        if name not in scene.names:
            raise PuppetError(f"--device {text}: no character {name!r} in the scene "
                              f"(characters: {', '.join(scene.names)})")
        return name, spec
    return None, text


def bind_devices(scene: Scene, device_args: list[str], drive: str | None) -> tuple[list[str], dict[str, list[int]]]:
    """(device specs to open, character name → indices into them) from ``--device`` and ``--drive``."""
    parsed = [split_device(text, scene) for text in device_args]
    named = [p for p in parsed if p[0] is not None]
    if named and len(named) != len(parsed):
        plain = next(text for (n, _), text in zip(parsed, device_args) if n is None)
        raise PuppetError(f"--device {plain}: name its character (NAME=SPEC) as the other --device do, "
                          "or give one unnamed --device with --drive NAME")
    if named:
        if drive is not None:
            raise PuppetError("--drive NAME is for one unnamed --device; with NAME=SPEC each --device names "
                              "its character already")
        owners: dict[str, list[int]] = {}
        for i, (name, _spec) in enumerate(parsed):
            assert name is not None
            owners.setdefault(name, []).append(i)
        return [spec for _, spec in parsed], owners
    if len(parsed) != 1:
        raise PuppetError(f"{len(parsed)} --device given for a scene: name each one's character "
                          "(--device alice=SPEC --device bob=SPEC), or give one with --drive NAME")
    target = drive if drive is not None else scene.names[0]
    scene.actor(target)  # names the characters if it is not one
    return [parsed[0][1]], {target: [0]}


class SceneRig:
    """A scene's character layers as the layers of one :class:`LayeredSession`.

    ``pose_at(handles)`` (handles (L, 3), one per character layer in :attr:`layers`
    order) gives every character's world pose by name, re-evaluating only the
    characters whose handles moved.
    """

    def __init__(self, scene: Scene, owners: dict[str, list[int]]):
        self.scene = scene
        self.layers: list[_Bound] = []
        for actor in scene.actors:
            devices = owners.get(actor.name, [])
            for layer in actor.rig.layers:
                name = f"{actor.name}/{layer.name}"
                if not devices:
                    source = "mouse"  # held: no device drives this character
                else:
                    src = Source.parse(name, layer.source)
                    if src.device is None:
                        source = "mouse"
                    else:
                        if src.device >= len(devices):
                            raise LayerError(f"character {actor.name!r}: layer {layer.name!r} (source "
                                             f"{layer.source!r}) needs its device {src.device + 1} but "
                                             f"{actor.name} has {len(devices)} --device; add "
                                             f"--device {actor.name}=SPEC")
                        source = f"device={devices[src.device] + 1}"
                        if src.station is not None:
                            source += f" station={src.station}"
                        if src.hand is not None:
                            source += f" hand={src.hand}"
                self.layers.append(_Bound(name, source, actor.name, layer.name))
        self._rows = {a.name: [i for i, b in enumerate(self.layers) if b.character == a.name]
                      for a in scene.actors}
        self._last: dict[str, tuple[bytes, object]] = {}

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.layers]

    def layer(self, name: str) -> _Bound:
        for b in self.layers:
            if b.name == name:
                return b
        raise LayerError(f"no layer {name!r}")

    def check(self) -> None:
        for actor in self.scene.actors:
            actor.rig.check()

    def walking(self) -> None:
        """No character walks in a scene (yet): the layered session's walking layer is never one of these."""
        return None

    def active(self) -> list[_Bound]:
        return list(self.layers)

    def pose_at(self, handles, given=None) -> dict:
        """Every character's world pose (name → Pose) for ``handles`` (L, 3) in layer order."""
        hs = np.asarray(handles, dtype=np.float64).reshape(len(self.layers), 3)
        out = {}
        for actor in self.scene.actors:
            rows = hs[self._rows[actor.name]]
            key = rows.tobytes()
            last = self._last.get(actor.name)
            if last is None or last[0] != key:
                at = rows if not actor.rig.plain else rows[0]
                last = (key, actor.pose_at(at))
                self._last[actor.name] = last
            out[actor.name] = last[1]
        return out


class SceneSession:
    """The live loop of a scene: opened devices → the characters bound to them → their poses.

    Parameters
    ----------
    devices : sequence of puppet.devices.Device
        Opened, in the order of :func:`bind_devices`'s specs.
    scene : Scene
    owners : dict
        Character name → indices into ``devices`` (:func:`bind_devices`).
    config, on_message :
        As for :class:`LayeredSession`.
    handles : dict, optional
        Character name → where a held character's handle stands (its frame; default its
        first key).
    drive : str, optional
        With every character bound to the one device (``owners`` all ``[0]``): only this
        character follows it at first; :meth:`drive` switches (the window's selection).
    """

    def __init__(self, devices, scene: Scene, owners: dict[str, list[int]], config=None,
                 on_message: Callable[[str], None] | None = None, handles: dict | None = None,
                 drive: str | None = None):
        self.scene = scene
        self.rig = SceneRig(scene, owners)
        self.session = LayeredSession(devices, self.rig, config, on_message=on_message)
        given = dict(handles or {})
        #: every binding's source as bound (drive() switches them on and off)
        self._sources = [b.source for b in self.session.bindings]
        if drive is not None:
            self._check_follow()
            self.scene.actor(drive)
            for b, x in zip(self.session.bindings, self.rig.layers):
                if x.character != drive:
                    b.source = Source(None)
        # A driven handle starts where its device's mapping puts it (as in `puppet live` alone);
        # a held one where the character's would in the viewer (its first key).
        for i, b in enumerate(self.session.bindings):
            if b.source.device is None:
                actor = scene.actor(self.rig.layers[i].character)
                h = given.get(actor.name)
                self.session.handles[i] = default_handle(actor.main) if h is None else np.asarray(h, float)
        self.session.pose = self.rig.pose_at(self.session.handles)
        self._recording: str | None = None
        self._writer: SceneTakeWriter | None = None
        self._rec_start = 0.0
        self._gap_open: list[float | None] = []
        self._last_t = 0.0
        #: the handle last written per binding (only moved handles of a device's other bindings are written)
        self._shown = self.session.handles.copy()
        self.session.add_listener(self._on_frame)

    # -- what it shows -------------------------------------------------------------
    @property
    def poses(self) -> dict:
        """Every character's current world pose, by name."""
        return dict(self.session.pose)

    def handles_of(self, name: str) -> np.ndarray:
        """Character ``name``'s handles (L, 3), one per layer, in its frame."""
        rows = [i for i, b in enumerate(self.rig.layers) if b.character == name]
        return self.session.handles[rows].copy()

    @property
    def driven(self) -> list[str]:
        """The characters a device drives."""
        return [a.name for a in self.scene.actors
                if any(b.source.device is not None for b, x in zip(self.session.bindings, self.rig.layers)
                       if x.character == a.name)]

    @property
    def samples(self) -> int:
        return self.session.samples

    @property
    def latency(self):
        return self.session.latency

    def status_line(self) -> str:
        s = self.session
        parts = [f"{s.samples} samples"]
        for b, x, h in zip(s.bindings, self.rig.layers, s.handles):
            d = b.source.device
            state = "held" if d is None else ("lost" if s.lost[d] else "ended" if s.ended[d] else "ok")
            parts.append(f"{x.name} [{h[0]:.3f}, {h[1]:.3f}, {h[2]:.3f}] {state}")
        return " | ".join(parts)

    def drive(self, name: str) -> None:
        """Let the one device drive character ``name`` only; the others hold where they are.

        For a session whose every character was bound to the same single device (the
        window's "the device drives the selected character"). A rate device carries on
        from the newly driven character's handle.
        """
        s = self.session
        self._check_follow()
        self.scene.actor(name)
        for i, (b, x) in enumerate(zip(s.bindings, self.rig.layers)):
            was = b.source.device is not None
            b.source = self._sources[i] if x.character == name else Source(None)
            if b.source.device is not None and not was and b.mapping is not None:
                b.mapping.reset(s.handles[i])

    def _check_follow(self) -> None:
        if len(self.session.devices) != 1 or any(src.device is None for src in self._sources):
            raise PuppetError("drive(NAME) switches one device between characters all bound to it; this scene's "
                              "devices are bound by name")

    def set_camera(self, camera) -> None:
        """Turn camera-frame mappings (SpaceMouse) to ``camera`` as seen from each character's frame."""
        from ..viewer.scene_view import local_camera

        for b, x in zip(self.session.bindings, self.rig.layers):
            if b.mapping is not None:
                right, up, back = local_camera(camera, self.scene.actor(x.character).placement).basis()
                b.mapping.set_camera(np.column_stack([right, up, back]))

    # -- the loop -------------------------------------------------------------------
    def step(self, timeout: float = 0.005) -> int:
        n = self.session.step(timeout)
        if self._recording is not None:
            self._check_gaps()
        return n

    @property
    def ended(self) -> bool:
        """Every device is a replayed log that has run out."""
        s = self.session
        return bool(s.devices) and all(s.ended) and all(d.transport.finite for d in s.devices)

    def run(self, duration: float | None = None, should_stop: Callable[[], bool] | None = None,
            on_status: Callable[[str], None] | None = None, status_interval: float = 0.5) -> None:
        """Step until ``duration`` s, every replayed device ends, or ``should_stop()``."""
        end = None if duration is None else time.monotonic() + duration
        next_status = 0.0
        while (end is None or time.monotonic() < end) and not (should_stop and should_stop()) and not self.ended:
            self.step()
            now = time.monotonic()
            if on_status is not None and now >= next_status:
                next_status = now + status_interval
                on_status(self.status_line())

    # -- recording -------------------------------------------------------------------
    def start_recording(self, path, meta: dict | None = None) -> None:
        """Record every character's handles from now into a scene take at ``path``, written as it goes.

        The take (:class:`~puppet.takes.scene.SceneTakeWriter`) holds every character
        layer's track, starting with its handle now at t = 0; a crash loses at most the
        last 0.1 s. Every device's raw chunks go to a device log beside it
        (:mod:`puppet.session.devlogs`). The take clock is seconds since now for live
        devices (their samples' host arrival times), and the log's own clock for a
        replayed log, so a replay as fast as possible records the log's timing (and a
        log recorded beside a scene take replays to the same take).
        """
        from ..takes.layered import Track
        from ..takes.scene import SceneTakeWriter

        if not self.driven:
            raise PuppetError("no character is driven by a device: nothing to record")
        s = self.session
        # One raw log per device beside the take, each saying which character it drove (a replay binds it again).
        drove = [sorted({x.character for x, b in zip(self.rig.layers, s.bindings) if b.source.device == d})
                 for d in range(len(s.devices))]
        logs = s.plan_device_logs(path, extra=[{"character": c[0]} if len(c) == 1 else {} for c in drove])
        tracks = []
        for k, (x, src) in enumerate(zip(self.rig.layers, self._sources)):
            layer = self.scene.actor(x.character).rig.layer(x.layer)
            device = None if src.device is None else {"spec": s.devices[src.device].info.spec}
            tracks.append(Track(x.layer, np.zeros(1), s.handles[k][None].copy(), layer.source, device, [],
                                character=x.character,
                                devlog=None if src.device is None else logs.file_of(src.device)))
        self._writer = SceneTakeWriter(path, self.scene, tracks, meta=meta, devlogs=logs.header())
        s.start_device_logs(logs)  # the take's name is ours (never overwritten): its logs beside it
        self._recording = str(path)
        self._rec_start = time.monotonic()
        self._gap_open = [None] * len(tracks)
        self._last_t = 0.0

    def _on_frame(self, frame) -> None:
        writer = self._writer
        if writer is None or frame.kind != "sample":
            return
        s = self.session
        i = self.rig.names.index(frame.layer)
        d = s.bindings[i].source.device
        if d is None:
            return
        t = s.take_time_of(d, float(frame.t))
        if t < 0:
            return
        self._last_t = max(self._last_t, t)
        for k, b in enumerate(s.bindings):
            if b.source.device != d:
                continue
            began = self._gap_open[k]
            if began is not None:
                writer.event(max(t, began), "gap_end", track=k)
                self._gap_open[k] = None
            if k == i or not np.array_equal(self._shown[k], frame.handles[k]):
                writer.sample(t, k, frame.handles[k])
            self._shown[k] = frame.handles[k].copy()

    def _check_gaps(self) -> None:
        s = self.session
        writer = self._writer
        if writer is None:
            return
        for d, lost in enumerate(s.lost):
            if lost:
                for k, b in enumerate(s.bindings):
                    if b.source.device == d and self._gap_open[k] is None:
                        t = self._now()
                        self._gap_open[k] = t
                        writer.event(t, "gap_start", track=k)

    def _now(self) -> float:
        """The take clock now (the last replayed sample's time when every device replays a log)."""
        if all(dev.transport.finite for dev in self.session.devices):
            return self._last_t
        return time.monotonic() - self._rec_start

    @property
    def recording(self) -> bool:
        return self._recording is not None

    @property
    def record_error(self) -> str | None:
        """Why the take cannot be written right now (a full disk), or None."""
        return None if self._writer is None else self._writer.error

    def marker(self, label: str = "") -> None:
        """A marker event at the take clock's now (while recording)."""
        if self._writer is not None:
            self._writer.event(self._now(), "marker", label=label)

    def finish_recording(self):
        """Close the scene take and return it, read back (:class:`~puppet.takes.scene.SceneTake`)."""
        from ..takes.scene import SceneTake

        writer, path = self._writer, self._recording
        if writer is None or path is None:
            raise PuppetError("not recording")
        self._writer, self._recording = None, None
        end = self._now()
        for k, began in enumerate(self._gap_open):
            if began is not None:
                writer.event(max(end, began), "gap_end", track=k)
        self.session.stop_device_logs()
        writer.close()
        return SceneTake.load(path)

    def close(self) -> None:
        """Close the devices; a take still being recorded is closed as it stands (readable, never lost)."""
        if self._writer is not None:
            writer, self._writer, self._recording = self._writer, None, None
            writer.close()
        self.session.close()


def live_window(session: SceneSession, follow: bool, title: str = "puppet live", **window_options):
    """The scene window (:mod:`puppet.viewer.scene_window`) with ``session`` moving its characters.

    ``follow``: the one device drives whichever character is selected (a click, C, the
    list: :meth:`SceneSession.drive`); otherwise each character keeps the device it was
    bound to. Every frame (a :attr:`~puppet.viewer.window.ViewerWindow.on_frame` hook) reads
    what the devices have (without waiting), turns the SpaceMouse to the camera and moves
    each character whose handle moved.
    """
    from ..viewer.scene_editor import SceneEditor
    from ..viewer.scene_window import SceneWindow

    scene = session.scene
    se = SceneEditor(scene, {name: session.handles_of(name)[0] for name in scene.names})
    if session.driven:
        se.select(session.driven[0])
    window = SceneWindow(se, title=title, **window_options)
    shown = {name: np.full_like(session.handles_of(name), np.nan) for name in scene.names}
    selected = [se.selected]

    def follow_session(dt: float) -> None:
        if follow and se.selected != selected[0]:
            selected[0] = se.selected
            session.drive(scene.names[se.selected])
        session.set_camera(window.camera)
        session.step(0.0)
        for ed in se.editors:
            hs = session.handles_of(ed.actor.name)  # (L, 3): every layer's, in the rig's layer order
            for li, h in enumerate(hs):
                if not np.array_equal(h, shown[ed.actor.name][li]):
                    shown[ed.actor.name][li] = h
                    ed.move_handle(h, layer=li)

    window.on_frame.append(follow_session)
    window.live = True
    return window


def run_window(session: SceneSession, follow: bool, title: str = "puppet live") -> int:
    """:func:`live_window`, run until it is closed (a ``--record`` take is finished by the caller)."""
    window = live_window(session, follow, title)
    try:
        return window.run()
    finally:
        window.close()
        window.glfw.terminate()
