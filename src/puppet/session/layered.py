"""Several handles at once: every layer of a :class:`puppet.layers.LayeredRig` driven by its own source.

A :class:`LayeredSession` opens nothing itself: it is given the opened devices (the
``--device`` specs, in order) and binds each layer to one of them by the layer's
``source`` (:data:`puppet.layers.SOURCE_HELP`):

- ``""`` — the first device, any station;
- ``device=N`` — the N-th device (from 1);
- ``station=S`` / ``device=N station=S`` — only tracker station S (1-based) of it; one
  tracker feeds several layers through its stations;
- ``hand=H`` — the depth camera's hand H (1 = the first hand, 2 = the one it reports in
  ``extra["second_hand"]``);
- ``mouse`` — no device: the handle is set by :meth:`LayeredSession.set_handle` (the
  viewer's mouse).

Every binding has its own :class:`~puppet.devices.mapping.Mapping` made from the
config of its device's kind, so two stations of one tracker share that kind's
calibration by default. Every sample is read → mapped to its layer's handle → the
composed pose evaluated (:meth:`puppet.layers.LayeredRig.pose_at`) → handed on to the
listeners as a :class:`LayeredFrame`. A device that is lost leaves its layers' handles
where they were (they hold) while the other devices' layers go on.

Recording in passes (:meth:`LayeredSession.start_pass`): the layers not being
recorded play their tracks from an earlier take in real time (after a pre-roll with a
count-in), the chosen layers are recorded from their devices, and
:meth:`LayeredSession.finish_pass` writes a new take holding every layer's track —
the earlier ones copied — and the earlier take's markers, so passes line up.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..devices.mapping import Mapping
from ..engine.skeleton import Pose
from ..layers import SOURCE_HELP, LayeredRig, LayerError
from ..takes.format import started_now
from .devlogs import DeviceLogs, take_origin
from .drivers import WalkingDriver
from .status import LatencyLog

if TYPE_CHECKING:
    from ..takes.layered import LayeredTakeWriter
    from .scene import SceneRig


#: Samples one device may hand over per :meth:`LayeredSession.step` before the next device's turn.
PER_STEP = 32


@dataclass(frozen=True)
class Source:
    """A layer's source, parsed: device index (0-based, None = the mouse), station, hand."""

    device: int | None
    station: int | None = None
    hand: int | None = None

    @classmethod
    def parse(cls, layer: str, text: str) -> Source:
        words = text.split()
        if words == ["mouse"]:
            return cls(None)
        values: dict[str, int] = {}
        for word in words:
            name, eq, value = word.partition("=")
            if not eq or name not in ("device", "station", "hand") or not value.isdigit() or int(value) < 1:
                raise LayerError(f"layer {layer!r}: source {text!r} is not understood; {SOURCE_HELP}")
            values[name] = int(value)
        if "station" in values and "hand" in values:
            raise LayerError(f"layer {layer!r}: source {text!r} names a station and a hand; give one")
        return cls(values.get("device", 1) - 1, values.get("station"), values.get("hand"))


def device_stations(device) -> tuple[int, ...] | None:
    """The stations (hands) ``device`` can deliver, from its spec; None = no stations (e.g. a SpaceMouse)."""
    from ..devices.registry import parse_spec

    info = device.info
    kind, target, options = parse_spec(info.spec)
    if kind == "tracker":
        from ..devices.trackers import STATION_LIMIT
        from ..devices.trackers.framing import parse_stations

        protocol = target.split(":", 1)[0]
        limit = STATION_LIMIT.get(protocol)
        if limit is None:
            return None
        chosen = parse_stations(options.get("station"), limit, protocol) if options.get("station") else None
        return tuple(chosen) if chosen else tuple(range(1, limit + 1))
    if kind == "depthcam":
        return (1, 2) if str(options.get("two_hands", "0")) not in ("0", "", "false") else (1,)
    if kind in ("replay", "vmc"):
        return tuple(range(1, 17))  # whatever the log / the senders hold
    return None


@dataclass
class Binding:
    """One layer's handle: its source, mapping and current handle."""

    layer: str
    source: Source
    mapping: Mapping | None
    handle: np.ndarray


@dataclass(frozen=True)
class LayeredFrame:
    """What listeners hear per sample: time (s), which layer moved, every layer's handle (L, 3), the pose."""

    t: float
    layer: str
    handles: np.ndarray
    pose: Pose
    kind: str = "sample"


class LayeredSession:
    """The live loop for a layered rig fed by several devices.

    Parameters
    ----------
    devices : sequence of puppet.devices.Device
        Opened devices, in ``--device`` order.
    rig : LayeredRig
    config : dict, optional
        Mapping config (``load_config()`` by default); each binding gets
        ``mapping_for(device, config)`` restricted to its station.
    on_message : callable, optional
        ``on_message(text)`` for notices (device lost / back).
    """

    def __init__(self, devices, rig: LayeredRig | SceneRig, config=None,
                 on_message: Callable[[str], None] | None = None, playback: dict | None = None):
        if config is None:
            from ..devices.config import load_config

            config = load_config()
        rig.check()
        self.devices = list(devices)
        self.rig = rig
        self.on_message = on_message
        self.messages: list[str] = []
        self.latency = LatencyLog()
        self.listeners: list[Callable[[LayeredFrame], None]] = []
        self.bindings: list[Binding] = []
        #: layer name → Track played back (the layers a pass does not record)
        self.playback = dict(playback or {})
        self._config = config
        for layer in rig.layers:
            self.bindings.append(self._binding(layer))
        self._errors = [d.stats.errors for d in self.devices]
        # Arrival = the transport handing over the raw chunk (each device's raw listener), as LiveSession's.
        self._arrival: list[float | None] = [None] * len(self.devices)
        for d, device in enumerate(self.devices):
            device.add_listener(functools.partial(self._on_chunk, d))
        self.lost = [False] * len(self.devices)
        #: per device: a replayed log has run out
        self.ended = [False] * len(self.devices)
        #: per device: the time of its last sample (its own clock: the host's, or a replayed log's)
        self.last_t: list[float | None] = [None] * len(self.devices)
        #: per device: its time of take time 0 while a pass is recorded (:func:`~.devlogs.take_origin`)
        self._origin: list[float | None] = [0.0] * len(self.devices)
        self._preroll = 0.0
        #: per device: no sample is earlier than this on its clock (where its raw log starts, t = 0 of the log)
        self._floor = [-np.inf] * len(self.devices)
        self._devlogs: DeviceLogs | None = None
        self.samples = 0
        self.handles = np.array([b.handle for b in self.bindings]).reshape(len(self.bindings), 3)
        for i, b in enumerate(self.bindings):
            if b.layer in self.playback:
                self.handles[i] = self.playback[b.layer].sample_at([0.0])[0]
        #: The layer names in the order :attr:`handles` has them (the rig's order when last bound).
        self._bound_names = [b.layer for b in self.bindings]
        #: binding index → the WalkingDriver of the walking layer (its handle steers the body)
        self.walkers: dict[int, WalkingDriver] = {}
        self._walking: dict[str, WalkingDriver] = {}  # layer name → its driver (kept across rebinds)
        #: layer name → the pose a walking layer gives now (live or played back)
        self._given: dict[str, Pose] = {}
        self._walk_rigs: tuple | None = None  # (rig revision, the played-back walk's two key sets)
        walking = rig.walking()
        if walking is not None and walking in rig.active():
            i = rig.names.index(walking.name)
            track = self.playback.get(walking.name)
            if track is not None and track.placements is not None:
                self._given[walking.name] = self._played_walk(walking.name, 0.0)
            elif track is None:
                from ..walk import Walker, walking_feet

                driver = WalkingDriver(Walker(walking.rig, walking_feet(walking.rig)))
                self.walkers[i] = driver
                self._walking[walking.name] = driver
                self.handles[i] = driver.walker.local_handle
                self._given[walking.name] = driver.pose
        self._rec_walk: dict[str, tuple[list, list, list[int]]] = {}  # layer → (placements, stances, [stance])
        #: the composed Pose (a scene's SceneRig: every character's world Pose by name)
        self.pose: Any = rig.pose_at(self.handles, given=self._given or None)
        self._rec: dict | None = None  # layer → ([times], [handles], [gaps], open gap start)
        self._rec_start = 0.0
        self._count_in: list[float] = []
        self._mouse_pending: list[int] = []
        self._writer: LayeredTakeWriter | None = None
        self._writer_tracks: list = []
        self._over = None
        self._meta: dict | None = None
        self._started: str | None = None  # when the pass started (the take header's "started")
        self.markers: list = []

    def _binding(self, layer, old: Binding | None = None) -> Binding:
        """``layer``'s binding to its source (a LayerError naming the layer if the devices lack it).

        ``old``: its binding before a :meth:`rebind`, whose mapping (filter state,
        calibration) is kept when the layer is bound to the same source.
        """
        from ..devices.mapping import AbsoluteMapping, mapping_for

        config = self._config
        src = Source.parse(layer.name, layer.source)
        if layer.name in self.playback:
            src = Source(None)  # played back: no device
        mapping = None
        if src.device is not None:
            if src.device >= len(self.devices):
                raise LayerError(f"layer {layer.name!r}: source {layer.source!r} needs device {src.device + 1} "
                                 f"but {len(self.devices)} --device given; add a --device or change its source")
            device = self.devices[src.device]
            want = src.station or src.hand
            if want is not None:
                have = device_stations(device)
                if have is None or want not in have:
                    what = "stations" if src.station else "hands"
                    listed = ", ".join(map(str, have)) if have else "none"
                    raise LayerError(f"layer {layer.name!r}: {device.info.spec} has no "
                                     f"{'station' if src.station else 'hand'} {want} ({what}: {listed}); "
                                     f"bind the layer to one it has")
            if old is not None and old.source == src and old.mapping is not None:
                mapping = old.mapping
            else:
                mapping = mapping_for(device, config)
                if src.station is not None and isinstance(mapping, AbsoluteMapping):
                    mapping.station = src.station
                elif src.hand is not None and isinstance(mapping, AbsoluteMapping):
                    mapping.station = None  # hand 1 is the sample, hand 2 its second_hand
        centre = np.asarray(mapping.handle if mapping is not None else (0.0, 1.2, 0.4), dtype=np.float64)
        return Binding(layer.name, src, mapping, centre.copy())

    def rebind(self, playback: dict | None = None, strict: bool = True) -> None:
        """Bind every layer to its source again, playing ``playback``'s layers back (name → Track).

        For a layer list or a layer's source changed while the session runs (the
        viewer), and between passes. Handles are kept by layer name. ``strict=False``:
        a layer whose source the devices lack holds its handle (driven by nothing,
        like a mouse layer) and the reason is a notice, instead of a LayerError.
        """
        if self._rec is not None:
            raise LayerError("a pass is being recorded; stop it before changing the layers")
        self.rig.check()
        old = {b.layer: (b, h.copy()) for b, h in zip(self.bindings, self.handles)}
        keep, self.playback = self.playback, dict(playback or {})
        bindings = []
        try:
            for layer in self.rig.layers:
                before = old.get(layer.name, (None, None))[0]
                try:
                    bindings.append(self._binding(layer, before))
                except LayerError as err:
                    if strict:
                        raise
                    self.notify(f"{err}; it holds meanwhile")
                    bindings.append(Binding(layer.name, Source(None), None, np.array((0.0, 1.2, 0.4))))
        except LayerError:
            self.playback = keep
            raise
        handles = np.array([b.handle for b in bindings], dtype=np.float64).reshape(len(bindings), 3)
        for i, b in enumerate(bindings):
            if b.layer in self.playback:
                handles[i] = self.playback[b.layer].sample_at([0.0])[0]
            elif b.layer in old:
                handles[i] = old[b.layer][1]
        self.bindings, self.handles = bindings, handles
        self._bound_names = [b.layer for b in bindings]
        # The walking body keeps walking whatever its layer's place in the list (a layer moved up or down);
        # played back in a pass, its track walks instead.
        self.walkers = {}
        self._given = {}
        walking = self.rig.walking()
        gone = [name for name in self._walking if name not in self.rig.names]
        if walking is not None and walking.name not in self._walking and gone:  # the walking layer renamed
            self._walking[walking.name] = self._walking.pop(gone[0])
        for i, b in enumerate(bindings):
            driver = self._walking.get(b.layer)
            if driver is None:
                continue
            track = self.playback.get(b.layer)
            if track is None:
                self.walkers[i] = driver
                self._given[b.layer] = driver.pose
            elif track.placements is not None:
                self._walk_rigs = None
                self._given[b.layer] = self._played_walk(b.layer, 0.0)
        self.pose = self.rig.pose_at(self.handles, given=self._given or None)

    def walking_view(self) -> tuple[np.ndarray, Any] | None:
        """The walking layer now: (placement ``[x, z, heading]`` metres / radians, its stance foot's key set).

        None without a walking layer. The layers' handles (:attr:`handles`) are in the
        character's frame while it walks; ``puppet.engine.placement.world_points``
        puts them in the world with this placement (the viewer draws them there).
        """
        for driver in self.walkers.values():
            w = driver.walker
            return w.placement.copy(), w.rigs[w.stance]
        for name in self._given:  # a walking track played back in a pass
            track = self.playback.get(name)
            if track is not None and track.placements is not None:
                t = max(self.take_time(), 0.0) if self._rec is not None else 0.0
                if self._walk_rigs is None:
                    self._played_walk(name, t)
                assert self._walk_rigs is not None
                return track.placements_at([t])[0], self._walk_rigs[1][int(track.sides_at([t])[0])]
        return None

    def add_listener(self, listener: Callable[[LayeredFrame], None]) -> None:
        self.listeners.append(listener)

    def notify(self, text: str) -> None:
        self.messages.append(text)
        if self.on_message is not None:
            self.on_message(text)

    def set_handle(self, layer: str, handle) -> None:
        """Move a ``mouse`` layer's handle (3,) metres (the viewer's mouse)."""
        i = self._bound_names.index(layer)
        self.handles[i] = np.asarray(handle, dtype=np.float64).reshape(3)
        self._record(i, self.take_time())
        self._evaluate(time.monotonic(), layer, "mouse")

    # -- the loop -------------------------------------------------------------------
    def step(self, timeout: float = 0.005) -> int:
        """Read what every device has now (waiting up to ``timeout`` s in all); returns samples processed."""
        n = 0
        self._tick()
        if self._devlogs is not None:
            self._devlogs.check()
        wait = timeout / max(len(self.devices), 1)
        for d, device in enumerate(self.devices):
            if self.ended[d]:
                continue
            try:
                sample = device.read(wait)
            except EOFError:
                self.ended[d] = True  # a replayed log ran out: its layers hold
                continue
            self._check_lost(d, device)
            taken = 0
            while sample is not None:
                seen_at = self._arrival[d]
                arrival = seen_at if seen_at is not None else time.perf_counter()
                if self.lost[d]:
                    self.lost[d] = False
                    self.notify(f"{device.info.spec}: device back")
                n += self._process(d, sample, arrival)
                taken += 1
                if taken >= PER_STEP:  # the next device's turn: a device that always has data starves none
                    break
                try:
                    sample = device.read(0.0)
                except EOFError:
                    self.ended[d] = True
                    break
        return n

    def _on_chunk(self, d: int, chunk) -> None:
        self._arrival[d] = time.perf_counter()
        if self._origin[d] is None:  # a device with its own clock: the take starts preroll s after its first chunk
            self._origin[d] = float(chunk.t) + self._preroll
            self._floor[d] = float(chunk.t)
        if self._devlogs is not None:
            self._devlogs.write(d, chunk)

    def plan_device_logs(self, take_path, preroll: float = 0.0, extra=None) -> DeviceLogs:
        """The raw device logs of a take at ``take_path`` starting ``preroll`` s from now: named, not yet open.

        One log per device (:func:`puppet.takes.format.devlog_paths_for`; the take's
        header lists them, :meth:`~.devlogs.DeviceLogs.header`). Sets each device's take
        clock origin (:func:`~.devlogs.take_origin`, :meth:`take_time_of`). A log that
        already exists is never replaced: a :class:`~puppet.errors.PuppetError` names it.
        ``extra``: per device, more fields for its log's header.
        """
        self._set_clock(preroll)
        return DeviceLogs(Path(take_path), self.devices, self._origin, preroll, self.notify, extra)

    def _set_clock(self, preroll: float) -> None:
        """Each device's take clock for a recording starting ``preroll`` s from now (:meth:`take_time_of`)."""
        now = time.monotonic()
        self._preroll = float(preroll)
        self._origin = [take_origin(device, preroll, now, self.last_t[d]) for d, device in enumerate(self.devices)]
        # A chunk a live transport stamped before its log opened is logged at the log's t = 0: so it is here.
        self._floor = [o - preroll if o is not None and not device.transport.finite else -np.inf
                       for o, device in zip(self._origin, self.devices)]

    def start_device_logs(self, logs: DeviceLogs) -> None:
        """Record every device's raw chunks from now into ``logs`` (:meth:`plan_device_logs`), each on its own
        thread; :meth:`stop_device_logs` closes them."""
        self._devlogs = logs.open()

    def stop_device_logs(self) -> DeviceLogs | None:
        """Close the raw device logs (everything queued written); returns them (None if none were recorded)."""
        logs, self._devlogs = self._devlogs, None
        if logs is not None:
            logs.close()
        return logs

    def take_time_of(self, d: int, t: float) -> float:
        """Device ``d``'s time ``t`` (its sample's) on the take clock (seconds; negative before the take starts)."""
        origin = self._origin[d]
        return max(t, self._floor[d]) - (t if origin is None else origin)

    def _check_lost(self, d: int, device) -> None:
        errors = device.stats.errors
        if errors != self._errors[d]:
            self._errors[d] = errors
            if not self.lost[d]:
                self.lost[d] = True
                self._gap(d)
                for i, driver in self.walkers.items():
                    if self.bindings[i].source.device == d:
                        driver.reset_clock()  # nothing jumps across the gap
                names = [b.layer for b in self.bindings if b.source.device == d]
                self.notify(f"{device.info.spec}: device lost ({device.last_error or 'no data'}); "
                            f"layer{'s' if len(names) > 1 else ''} {', '.join(names)} hold")

    # -- recording in passes ---------------------------------------------------------
    def start_pass(self, layers=None, preroll: float = 0.0, count_in: int = 3, path=None, over=None,
                   meta: dict | None = None) -> None:
        """Record ``layers`` (names; None = every layer not played back) from now + ``preroll`` s.

        The layers played back (``playback``) go on playing; with none, this is a first
        pass recording every layer at once. The take clock starts at 0 after the
        pre-roll; the last ``count_in`` seconds of the pre-roll are counted in as
        notices ("3", "2", "1", "go"). With ``path`` the take is written as it is
        recorded (:class:`puppet.takes.layered.LayeredTakeWriter`: a crash loses at most
        0.1 s, ``puppet take repair`` recovers every track) and :meth:`finish_pass`
        rewrites it in time order; ``over`` is the earlier take (its markers are kept).
        A ``mouse`` layer records each :meth:`set_handle`, and its handle at the start.
        """
        if layers is None:
            layers = [b.layer for b in self.bindings if b.layer not in self.playback]
        layers = list(layers)
        unknown = [x for x in layers if x not in self.rig.names]
        if unknown:
            raise LayerError(f"layer {unknown[0]!r}: not a layer of the rig ({', '.join(self.rig.names)}); "
                             "name one of them with --layer")
        silent = [b.layer for b in self.bindings if b.layer not in layers and b.layer not in self.playback]
        if silent:
            raise LayerError(f"layer {silent[0]!r}: neither recorded in this pass nor in the earlier take; "
                             "add --layer " + silent[0])
        self._rec = {name: ([], [], [], None) for name in layers}
        self._rec_walk = {self.bindings[i].layer: ([], [], [0]) for i in self.walkers
                          if self.bindings[i].layer in layers}
        self._rec_start = time.monotonic() + float(preroll)
        self._count_in = [self._rec_start - k for k in range(min(int(count_in), int(preroll)), 0, -1)]
        self._count_in.append(self._rec_start)
        self._mouse_pending = [i for i, b in enumerate(self.bindings) if b.layer in layers and b.source.device is None]
        self._writer = None
        self._over = over
        self._meta = meta
        self._set_clock(preroll)
        self._started = started_now()
        if path is not None:
            from ..takes.layered import LayeredTakeWriter

            if not isinstance(self.rig, LayeredRig):
                raise LayerError("a scene's take is written by SceneSession.start_recording")
            try:
                logs = self.plan_device_logs(path, preroll)
                self._writer_tracks = self._track_specs(logs)
                writer = LayeredTakeWriter(path, self.rig, self._writer_tracks, meta=meta, devlogs=logs.header())
            except BaseException:
                self._rec = None
                raise
            self.start_device_logs(logs)  # the take's name is ours (never overwritten): its logs beside it
            self._writer = writer
            for i, b in enumerate(self.bindings):
                if b.layer not in layers:
                    writer.add_track(i, self.playback[b.layer])
            if over is not None:
                for e in over.markers():
                    writer.add_event(e.t, e.kind, **e.data)
        self._tick()

    def _walk_header(self, layer: str) -> dict | None:
        """A walking layer's track header entry (its feet), None for the others."""
        for i, driver in self.walkers.items():
            if self.bindings[i].layer == layer:
                return {"feet": list(driver.walker.feet)}
        return None

    def _played_walk(self, layer: str, t: float) -> Pose:
        """A played-back walking track's world pose at take time ``t``."""
        from ..takes.layered import walking_poses, walking_rigs_of

        if not isinstance(self.rig, LayeredRig):
            raise LayerError("no character of a scene walks")
        rig, track = self.rig.layer(layer).rig, self.playback[layer]
        if self._walk_rigs is None or self._walk_rigs[0] != rig.revision:  # the mirrored key set, fitted once
            self._walk_rigs = (rig.revision, walking_rigs_of(rig, track))
        batch = walking_poses(rig, track, [t], rigs=self._walk_rigs[1])
        return Pose(batch.root[0], batch.rotations[0])

    def _track_specs(self, logs: DeviceLogs | None = None) -> list:
        """Every layer's track, empty, with its source, device and raw log (a take's header lists them)."""
        from ..takes.layered import Track

        out = []
        for b in self.bindings:
            old = self.playback.get(b.layer)
            devlog, copied = self._provenance(b, logs)
            if old is not None:
                out.append(Track(old.layer, old.times[:0], old.handles[:0], old.source, old.device, walk=old.walk,
                                 copied_from=copied))
                continue
            spec = self.devices[b.source.device].info.spec if b.source.device is not None else None
            out.append(Track(b.layer, np.zeros(0), np.zeros((0, 3)), self.rig.layer(b.layer).source,
                             {"spec": spec} if spec else None, walk=self._walk_header(b.layer), devlog=devlog))
        return out

    def _provenance(self, b: Binding, logs: DeviceLogs | None) -> tuple[str | None, dict | None]:
        """(raw log, copied from) of ``b``'s track: its device's log, or where a played-back track came from.

        A copied track has no raw data of this take; it names the earlier take and that
        track's own raw log (or, if it was copied there too, where it came from first),
        relative to the new take's folder.
        """
        old = self.playback.get(b.layer)
        if old is None:
            if logs is None or b.source.device is None:
                return None, None  # the mouse, or no logs kept
            return logs.file_of(b.source.device), None
        over = self._over
        here = logs.take_path.absolute().parent if logs is not None else Path.cwd()
        earlier = over.path.absolute() if over is not None and over.path is not None else None
        if old.copied_from is not None and earlier is not None:
            first = old.copied_from  # copied in the earlier take too: where it came from first
            take, devlog = first.get("take"), first.get("devlog")
        else:
            take, devlog = (earlier.name if earlier is not None else None), old.devlog
        if earlier is None:
            return None, {"take": None, "devlog": None}

        def rebase(name):
            return None if not name else Path(os.path.relpath(earlier.parent / name, here)).as_posix()

        return None, {"take": rebase(take), "devlog": rebase(devlog)}

    def take_time(self) -> float:
        """Seconds on the take clock (negative during the pre-roll)."""
        return time.monotonic() - self._rec_start

    @property
    def recording(self) -> bool:
        return self._rec is not None

    def marker(self, label: str = "") -> None:
        from ..takes.format import Event

        if self._rec is not None and self.take_time() >= 0:
            t = self.take_time()
            self.markers.append(Event(t, "marker", {"label": label}))
            if self._writer is not None:
                self._writer.add_event(t, "marker", label=label)

    def _tick(self) -> None:
        """Playback and count-in, on the take clock."""
        if self._rec is None:
            return
        now = time.monotonic()
        while self._count_in and now >= self._count_in[0]:
            left = len(self._count_in) - 1
            self._count_in.pop(0)
            self.notify(str(left) if left else "go")
        if self._mouse_pending and now >= self._rec_start:
            for i in self._mouse_pending:  # a mouse layer's track starts where its handle is
                self._record(i, now - self._rec_start)
            self._mouse_pending = []
        if self.playback:
            t = max(now - self._rec_start, 0.0)
            changed = False
            for i, b in enumerate(self.bindings):
                track = self.playback.get(b.layer)
                if track is not None:
                    h = track.sample_at([t])[0]
                    if not np.array_equal(h, self.handles[i]):
                        self.handles[i] = h
                        changed = True
                        if b.layer in self._given:
                            self._given[b.layer] = self._played_walk(b.layer, t)
            if changed:
                self._evaluate(t, "", "playback")

    def finish_pass(self, path=None, over=None, meta=None):
        """End the pass and write it as a new self-contained take; returns the Take.

        ``path``: where (the one given to :meth:`start_pass`, if any). ``over``: the
        earlier take (its tracks for the layers not recorded now are copied, its markers
        kept).
        """
        from ..errors import PuppetError
        from ..takes import Take
        from ..takes.layered import Track

        if self._rec is None:
            raise LayerError("no pass is being recorded")
        writer, self._writer = self._writer, None
        over = over if over is not None else self._over
        meta = meta if meta is not None else self._meta
        if writer is not None:
            if path is not None and Path(path) != writer.path:
                raise LayerError(f"the pass is being recorded to {writer.path}, not {path}")
            path = writer.path
        if path is None:
            raise LayerError("finish_pass: give the take's path")
        rec, self._rec = self._rec, None
        end = time.monotonic() - self._rec_start
        logs = self.stop_device_logs()
        tracks = []
        for b in self.bindings:
            devlog, copied = self._provenance(b, logs)
            if b.layer in rec:
                ts, hs, gaps, open_gap = rec[b.layer]
                if open_gap is not None:
                    gaps.append((open_gap, max(end, open_gap)))
                spec = self.devices[b.source.device].info.spec if b.source.device is not None else None
                places, stances, _ = self._rec_walk.get(b.layer, (None, [], [0]))
                tracks.append(Track(b.layer, np.asarray(ts, dtype=np.float64),
                                    np.asarray(hs, dtype=np.float64).reshape(-1, 3),
                                    self.rig.layer(b.layer).source, {"spec": spec} if spec else None, gaps,
                                    None if places is None else np.asarray(places, dtype=np.float64).reshape(-1, 3),
                                    list(stances), self._walk_header(b.layer), devlog=devlog))
            else:
                old = self.playback[b.layer]
                tracks.append(Track(old.layer, old.times.copy(), old.handles.copy(), old.source,
                                    old.device, list(old.gaps),
                                    None if old.placements is None else old.placements.copy(), list(old.stances),
                                    old.walk, copied_from=copied))
        events = list(over.markers()) if over is not None else []
        events += self.markers
        events.sort(key=lambda e: e.t)
        if not isinstance(self.rig, LayeredRig):
            raise LayerError("a scene's take is written by SceneSession.finish_recording")
        take = Take.from_tracks(self.rig, tracks, events, meta=meta,
                                devlogs=logs.header() if logs is not None else None, started=self._started)
        if writer is not None:
            try:
                writer.close()  # everything on disk, then rewritten in time order
            except PuppetError as err:
                self.notify(f"{err}; what was recorded is still in memory")
        take.save(path)
        return take

    def _record(self, i: int, t: float) -> None:
        """Record binding ``i``'s handle at ``t`` s on the take clock (nothing before the take starts)."""
        b = self.bindings[i]
        rec = self._rec
        entry = rec.get(b.layer) if rec is not None else None
        if rec is None or entry is None:
            return
        if t < 0:
            return
        ts, hs, gaps, open_gap = entry
        if open_gap is not None:
            gaps.append((open_gap, t))
            entry = (ts, hs, gaps, None)
            rec[b.layer] = entry
            if self._writer is not None:
                self._writer.add_track_event(i, t, "gap_end")
        ts.append(t)
        hs.append(self.handles[i].copy())
        placement = None
        walking = self._rec_walk.get(b.layer)
        driver = self.walkers.get(i)
        if walking is not None and driver is not None:
            places, stances, last = walking
            w = driver.walker
            placement = w.placement.copy()
            places.append(placement)
            if w.stance != last[0]:  # a footfall since the last sample (or a mirrored start)
                last[0] = w.stance
                stances.append((t, bool(w.stance)))
                if self._writer is not None:
                    self._writer.add_stance(i, self._writer_tracks[i], t, bool(w.stance))
        if self._writer is not None:
            self._writer.add_track_sample(i, t, self.handles[i], placement)

    def _gap(self, d: int) -> None:
        if self._rec is None:
            return
        t = max(time.monotonic() - self._rec_start, 0.0)
        for i, b in enumerate(self.bindings):
            if b.source.device == d and b.layer in self._rec:
                ts, hs, gaps, open_gap = self._rec[b.layer]
                if open_gap is None:
                    self._rec[b.layer] = (ts, hs, gaps, t)
                    if self._writer is not None:
                        self._writer.add_track_event(i, t, "gap_start")

    def _process(self, d: int, sample, arrival: float) -> int:
        moved = None
        for i, b in enumerate(self.bindings):
            if b.source.device != d:
                continue
            seen = sample
            if b.source.hand == 2:
                second = sample.extra.get("second_hand") if sample.extra else None
                if second is None:
                    continue
                seen = _with_position(sample, second)
            if b.mapping is None:
                continue
            handle = b.mapping.update(seen)
            if handle is None:
                continue
            driver = self.walkers.get(i)
            if driver is not None:  # the handle steers the body; the layer's handle is the planted one
                driver.update(float(sample.t), handle)
                self._given[b.layer] = driver.pose
                handle = driver.walker.local_handle
            self.handles[i] = handle
            self._record(i, self.take_time_of(d, float(sample.t)))
            moved = b.layer
        self.last_t[d] = float(sample.t)
        if moved is None:
            return 0
        self._evaluate(float(sample.t), moved, "sample")
        self.latency.add(arrival, time.perf_counter())
        self.samples += 1
        return 1

    def _evaluate(self, t: float, layer: str, kind: str) -> None:
        if self.rig.names != self._bound_names:
            # The layer list changed under the session (the viewer moved, added or renamed a layer on its
            # thread): the handles are still in the old order, so hold the pose until rebind() puts them right.
            return
        self.pose = self.rig.pose_at(self.handles, given=self._given or None)
        frame = LayeredFrame(t, layer, self.handles.copy(), self.pose, kind)
        for listener in self.listeners:
            listener(frame)

    def run(self, duration: float, should_stop: Callable[[], bool] | None = None) -> None:
        end = time.monotonic() + duration
        while time.monotonic() < end and not (should_stop and should_stop()):
            self.step()

    def close(self) -> None:
        """Close the devices (a pass still recording is left on disk as written, its raw logs too: repair it)."""
        self.stop_device_logs()
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.close()
            except Exception as err:  # noqa: BLE001 - closing must still close the devices
                self.notify(f"{err}")
        for device in self.devices:
            device.close()


def _with_position(sample, position):
    import dataclasses

    return dataclasses.replace(sample, position=np.asarray(position, dtype=np.float64), station=2)


def layered_output(output, rig: LayeredRig) -> Callable[[LayeredFrame], None]:
    """A :class:`LayeredSession` listener handing every composed frame to a live output.

    ``output`` has :class:`puppet.stream.StreamOutput`'s ``frame(t, handle, pose, layers)``:
    the pose sent is the composed one (every layer), the handle the one of the layer
    that moved (the lowest layer's for playback frames), every layer's handle beside it
    (``/puppet/layer/handle`` in puppet's OSC namespace), and the time the host's
    monotonic clock (the devices' clocks differ), so rate caps and VMC's time run on one
    clock whichever device spoke.
    """
    def listener(frame: LayeredFrame) -> None:
        names = rig.names  # now: the viewer may have moved or renamed layers (frames come once they are bound)
        i = names.index(frame.layer) if frame.layer in names else 0
        output.frame(time.monotonic(), frame.handles[i], frame.pose, (names, frame.handles))

    return listener
