"""Layered takes: one handle track per layer of a :class:`puppet.layers.LayeredRig`.

A take of a layered rig is version 2 (a plain rig's take stays version 1, written by
:mod:`puppet.takes.writer`)::

    {"format": "puppet-take", "version": 2, "rig": {<LayeredRig.to_dict()>},
     "tracks": [{"layer": "body", "source": "station=1", "device": {<DeviceInfo>} | null}, ...],
     "started": ..., "puppet": ..., "meta": {...}}
    {"t": 0.016, "track": 0, "handle": [0.1, 1.2, 0.3]}
    {"t": 0.020, "track": 1, "handle": [0.4, 1.1, 0.2]}
    {"t": 0.800, "event": "gap_start", "track": 1}
    {"t": 2.000, "event": "marker", "label": "arms in"}

Each track has its own samples (its device's rate) and gaps; between its samples a
track's handle is interpolated, across its gaps and before its first / after its
last sample it holds. Every layer's track is in the take (a pass recorded over an
earlier take copies the earlier tracks: a take is self-contained).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import FileFormatError, PuppetError
from ..schema import parse_json
from . import format as fmt
from .format import LAYERED_VERSION, Event
from .reader import write_take_bytes
from .schema import check_track_header
from .writer import TakeWriter

if TYPE_CHECKING:
    from ..atomic import PathLike
    from ..engine.scratch import Scratch
    from ..engine.skeleton import Pose
    from ..layers import LayeredRig



@dataclass
class Track:
    """One layer's handle track: times (n,) seconds, handles (n, 3) metres, its gaps.

    A walking layer's track (``walk``: ``{"feet": [two foot joints]}``) also holds the
    character's placement per sample (``placements`` (n, 3): ``[x, z, heading]``
    metres and radians) and its ``stances``: ``(t, mirror)`` at each footfall, where
    the planted handle passed to the other foot (``mirror``: the mirrored key set
    drives the samples from ``t`` on). Its handles are then the planted handle in the
    character's frame, as in a plain walking take.
    """

    layer: str
    times: np.ndarray
    handles: np.ndarray
    source: str = ""
    device: dict[str, Any] | None = None
    gaps: list[tuple[float, float]] = field(default_factory=list)  # [(start, end)] seconds
    placements: np.ndarray | None = None
    stances: list[tuple[float, bool]] = field(default_factory=list)
    walk: dict[str, Any] | None = None
    #: in a scene take (:mod:`puppet.takes.scene`): the character whose handle this is
    character: str = ""
    #: the raw device log of the device that fed this track (relative to the take), None: none
    devlog: str | None = None
    #: a track copied from an earlier take (a pass): ``{"take": file, "devlog": its raw log or None}``
    copied_from: dict[str, Any] | None = None

    def _check_samples(self) -> None:
        if self.times.size == 0:
            raise PuppetError(f"track {self.layer!r} has no samples")

    def _held(self) -> np.ndarray | None:
        """The intervals that hold (:func:`puppet.takes.sampling.held`): across gaps and footfalls."""
        from .sampling import held

        return held(self.times, (start for start, _end in self.gaps), (at for at, _mirror in self.stances))

    def sample_at(self, times: ArrayLike, out: np.ndarray | None = None) -> np.ndarray:
        """Handles (N, 3) at ``times``: linear between samples, held across gaps, footfalls and at the ends.

        ``out`` (N, 3) C-contiguous float64, if given, is filled and returned.
        """
        from .sampling import interpolate

        self._check_samples()
        return interpolate(self.times, self.handles, times, self._held(), out)

    def placements_at(self, times: ArrayLike) -> np.ndarray:
        """A walking track's placements (N, 3) at ``times`` (headings unwrapped before interpolating)."""
        from .sampling import interpolate

        if self.placements is None:
            raise PuppetError(f"track {self.layer!r} does not walk (it has no placements)")
        self._check_samples()
        r = self.placements.copy()
        r[:, 2] = np.unwrap(r[:, 2])
        return interpolate(self.times, r, times, self._held())

    def sides_at(self, times: ArrayLike) -> np.ndarray:
        """Which foot's key set drives each of ``times`` (N,): 0 the rig's own, 1 the mirrored."""
        at = np.asarray(times, dtype=np.float64).reshape(-1)
        side = np.zeros(len(at), dtype=np.int64)
        for t, mirror in self.stances:
            side[np.searchsorted(at, t, side="left"):] = 1 if mirror else 0
        return side

    def to_header(self) -> dict[str, Any]:
        out: dict[str, Any] = {"layer": self.layer, "source": self.source, "device": self.device}
        if self.walk is not None:
            out["walk"] = self.walk
        if self.devlog is not None:
            out["devlog"] = self.devlog
        if self.copied_from is not None:
            out["copied_from"] = self.copied_from
        if self.character:
            out = {"character": self.character, **out}
        return out


def walking_rigs_of(layer_rig: Any, track: Track) -> tuple[Any, Any]:
    """The two key sets (the rig's foot, its mirror) a walking track is replayed with."""
    from ..engine.mirror import walking_rigs

    feet = tuple((track.walk or {}).get("feet", ("l_ankle", "r_ankle")))
    return walking_rigs(layer_rig, (str(feet[0]), str(feet[1])))


def walking_poses(layer_rig: Any, track: Track, times: ArrayLike, rigs: tuple[Any, Any] | None = None) -> Pose:
    """A walking layer's world poses (a batch) at ``times``: each with the key set of the foot then in stance,
    placed on the ground by the track's placements (as :mod:`puppet.takes.poses` does for a walking take).

    ``rigs``: :func:`walking_rigs_of` made once, for callers evaluating often (playback).
    """
    from ..engine.placement import place_root
    from ..engine.skeleton import Pose
    from .poses import stance_poses

    at = np.asarray(times, dtype=np.float64).reshape(-1)
    if rigs is None:
        rigs = walking_rigs_of(layer_rig, track)
    root, rotations = stance_poses(rigs, track.sample_at(at), track.sides_at(at))
    root, rotations = place_root(track.placements_at(at), root, rotations)
    return Pose(root, rotations)


def track_header(version: int, tracks: list[Track], meta: dict[str, Any] | None = None,
                 devlogs: list[dict[str, Any]] | None = None, started: str | None = None) -> dict[str, Any]:
    """The header fields a layered (2) and a scene (3) take share: tracks, raw device logs, start, meta.

    ``devlogs``: the raw log of every device the session opened
    (:meth:`puppet.session.devlogs.DeviceLogs.header`); ``started``: keep this start time
    (a take written again), else now.
    """
    from .. import __version__

    out: dict[str, Any] = {"format": fmt.FORMAT, "version": version}
    out["started"] = started if started is not None else fmt.started_now()
    out["devlogs"] = list(devlogs or [])
    out["puppet"] = __version__
    if meta:
        out["meta"] = meta
    out["tracks"] = [t.to_header() for t in tracks]
    return out


def header(rig: LayeredRig, tracks: list[Track], meta: dict[str, Any] | None = None,
           devlogs: list[dict[str, Any]] | None = None, started: str | None = None) -> dict[str, Any]:
    """The header line of a layered take of ``rig`` (a LayeredRig) with ``tracks`` (see :func:`track_header`)."""
    base = track_header(LAYERED_VERSION, tracks, meta, devlogs, started)
    return {"format": base.pop("format"), "version": base.pop("version"), "rig": rig.to_dict(), **base}


def body_lines(tracks: list[Track], events: list[Event] | tuple[Event, ...] = ()) -> list[str]:
    """Every track's samples, footfalls and gaps and the events, as take lines in time order (after the header)."""
    rows = []
    for i, tr in enumerate(tracks):
        for n, (t, h) in enumerate(zip(tr.times, tr.handles)):
            row: dict[str, Any] = {"t": round(float(t), 6), "track": i, "handle": [round(float(v), 6) for v in h]}
            if tr.placements is not None:
                row[fmt.PLACEMENT_FIELD] = [round(float(v), 6) for v in tr.placements[n]]
            rows.append((float(t), 1, fmt.dumps(row)))
        for t, mirror in tr.stances:
            rows.append((float(t), 0, fmt.dumps(stance_record(tr, i, t, mirror))))
        for start, end in tr.gaps:
            rows.append((float(start), 0, fmt.dumps({"t": round(float(start), 6), "event": "gap_start", "track": i})))
            rows.append((float(end), 0, fmt.dumps({"t": round(float(end), 6), "event": "gap_end", "track": i})))
    for e in events:
        rows.append((float(e.t), 0, fmt.dumps(e.to_json())))
    rows.sort(key=lambda r: (r[0], r[1]))
    return [r[2] for r in rows]


def write_lines(path: PathLike, head: dict[str, Any], tracks: list[Track],
                events: list[Event] | tuple[Event, ...] = ()) -> Path:
    """Write a take of tracks (layered or scene) atomically: ``head``, then :func:`body_lines`."""
    target = Path(path)
    lines = [fmt.dumps(head)] + body_lines(tracks, events)
    write_take_bytes(target, ("\n".join(lines) + "\n").encode())
    return target


def write(path: PathLike, rig: LayeredRig, tracks: list[Track], events: list[Event] | tuple[Event, ...] = (),
          meta: dict[str, Any] | None = None, devlogs: list[dict[str, Any]] | None = None,
          started: str | None = None) -> Path:
    """Write a layered take atomically: samples of every track and the events, in time order."""
    names = [t.layer for t in tracks]
    if sorted(names) != sorted(rig.names):
        raise PuppetError(f"a layered take needs one track per layer: layers {rig.names}, tracks {names}")
    return write_lines(path, header(rig, tracks, meta, devlogs, started), tracks, events)


class TrackTakeWriter(TakeWriter):
    """Record a take of tracks (layered, scene) line by line, so that a crash loses almost nothing.

    The header ``head`` goes to disk at once; samples, gaps and events follow as they
    happen and are flushed by :class:`~puppet.takes.writer.TakeWriter`'s background
    thread (at least every ``flush_interval`` s). Lines of different tracks need not be
    in time order (a pass writes the tracks it copies first; devices have their own
    clocks); each track's own samples must not go back. A take cut by a crash loads
    with the partial last line dropped, and ``puppet take repair`` rewrites it
    cleanly, track by track.
    """

    def __init__(self, path: PathLike, head: dict[str, Any], n_tracks: int, flush_interval: float = 0.1):
        self._track_t = [-np.inf] * n_tracks
        super().__init__(path, {}, flush_interval=flush_interval, header=head)

    def _check_t(self, t: float) -> float:
        s = float(t)  # events of copied tracks and live ones interleave: only finite is required
        if not np.isfinite(s):
            raise ValueError(f"take time {s} is not finite")
        return s

    def add_track_sample(self, track: int, t: float, handle: Iterable[float],
                         placement: Iterable[float] | None = None) -> None:
        """Record track ``track``'s handle (3,) metres at ``t`` seconds on the take clock.

        ``placement``: a walking track's ``[x, z, heading]`` at that sample.
        """
        s = self._check_t(t)
        if s < self._track_t[track]:
            raise ValueError(f"track {track}: take times must not go back: {s} after {self._track_t[track]}")
        self._track_t[track] = s
        line = fmt.sample_line(s, handle, placement)[:-1] + f',"track":{int(track)}}}\n'
        with self._lock:
            self._ensure_open()
            self._pending.append(line)
            self.samples += 1

    def add_track_event(self, track: int, t: float, kind: str) -> None:
        """``gap_start`` / ``gap_end`` of track ``track`` at ``t`` seconds."""
        line = fmt.dumps({"t": round(self._check_t(t), 6), "event": kind, "track": int(track)}) + "\n"
        with self._lock:
            self._ensure_open()
            self._pending.append(line)


class LayeredTakeWriter(TrackTakeWriter):
    """Record a layered take line by line (:class:`TrackTakeWriter`): one track per layer.

    The header holds the layers' rig and every track's layer, source, device and raw
    device log.

    Parameters
    ----------
    path : str or Path
        The take file; it must not exist (takes are never overwritten).
    rig : LayeredRig
    tracks : list of Track
        One per layer, in the order their ``track`` numbers are written (their samples
        are not written here: :meth:`add_track` writes a whole copied track).
    meta : dict, optional
    devlogs : list of dict, optional
        The raw device logs recorded beside it (the header's ``devlogs``).
    """

    def __init__(self, path: PathLike, rig: LayeredRig, tracks: list[Track], meta: dict[str, Any] | None = None,
                 flush_interval: float = 0.1, devlogs: list[dict[str, Any]] | None = None):
        names = [t.layer for t in tracks]
        if sorted(names) != sorted(rig.names):
            raise PuppetError(f"a layered take needs one track per layer: layers {rig.names}, tracks {names}")
        super().__init__(path, header(rig, tracks, meta, devlogs), len(tracks), flush_interval)

    def add_stance(self, track: int, tr: Track, t: float, mirror: bool) -> None:
        """A walking track's footfall at ``t`` (see :class:`Track`)."""
        line = fmt.dumps(stance_record(tr, track, self._check_t(t), mirror)) + "\n"
        with self._lock:
            self._ensure_open()
            self._pending.append(line)

    def add_track(self, track: int, tr: Track) -> None:
        """Write a whole track (a pass's copy of an earlier one): its samples, gaps and footfalls."""
        for n, (t, h) in enumerate(zip(tr.times, tr.handles)):
            self.add_track_sample(track, float(t), h, None if tr.placements is None else tr.placements[n])
        for start, end in tr.gaps:
            self.add_track_event(track, start, "gap_start")
            self.add_track_event(track, end, "gap_end")
        for t, mirror in tr.stances:
            self.add_stance(track, tr, t, mirror)


def stance_record(tr: Track, track: int, t: float, mirror: bool) -> dict[str, Any]:
    """The line of a walking track's footfall: ``{"t", "event": "stance", "track", "foot", "mirror"}``."""
    feet = (tr.walk or {}).get("feet", ("l_ankle", "r_ankle"))
    return {"t": round(float(t), 6), "event": "stance", "track": int(track), "foot": feet[1 if mirror else 0],
            "mirror": bool(mirror)}


def take_version(path: PathLike) -> object:
    """The ``version`` on the first line of the take at ``path`` (None: not a readable take)."""
    try:
        with open(path, "rb") as f:
            head = parse_json(f.readline(1 << 24))
    except (OSError, ValueError):
        return None
    return head.get("version") if isinstance(head, dict) and head.get("format") == fmt.FORMAT else None


def is_layered(path: PathLike) -> bool:
    """Whether the take at ``path`` is a layered (version 2) take, from its first line."""
    return take_version(path) == LAYERED_VERSION


def parse(path: PathLike) -> tuple[dict[str, Any], LayeredRig, list[Track], list[Event], bool]:
    """(header, rig, tracks, events, truncated) of a layered take; errors name the line and field.

    A last line cut by a crash (or zero bytes a power cut left) is dropped
    (``truncated``); any other damaged line is an error that says to repair the take.
    """
    p = parse_tracks(Path(path), False, _layered_specs)
    return p.header, p.rig, p.tracks, p.events, p.truncated


@dataclass
class Parsed:
    """A take of tracks as read: header, what its header embeds (a LayeredRig, a Scene), tracks, events."""

    header: dict[str, Any]
    rig: Any
    tracks: list[Track]
    events: list[Event]
    truncated: bool
    bad_lines: list[tuple[int, str]]  # (line number, problem) of damaged lines (lenient only)
    good_lines: list[bytes]  # the header and every good line, as they were (for repair)


def _layered_specs(head: dict[str, Any], path: Path) -> tuple[LayeredRig, list[dict[str, Any]]]:
    """A layered take's rig and track entries, checked: each names a layer of the rig."""
    from ..layers import LayeredRig

    rig = LayeredRig.from_dict(head.get("rig"), f"{path}:1: rig")
    specs = track_entries(head, path, "layer")
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict) or spec.get("layer") not in rig.names:
            raise FileFormatError(path, f"must name a layer of the rig ({', '.join(rig.names)})",
                                  f"tracks[{i}].layer", line=1)
    return rig, specs


def track_entries(head: dict[str, Any], path: Path, what: str) -> list[Any]:
    """The header's ``tracks`` list (one per ``what``), or a FileFormatError if it is none or empty."""
    specs = head.get("tracks")
    if not isinstance(specs, list) or not specs:
        raise FileFormatError(path, f"must list one track per {what}", "tracks", line=1)
    return specs


def parse_tracks(path: Path, lenient: bool,
                 describe: Callable[[dict[str, Any], Path], tuple[Any, list[dict[str, Any]]]]) -> Parsed:
    """Read a take of tracks (layered, scene): ``describe(header, path)`` checks what the header embeds and
    returns it with the track entries; the lines after it are read here, errors naming the line.

    ``lenient``: damaged lines are left out and listed (for repair) instead of raising.
    """
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise PuppetError(f"{path}: cannot read the take: {err.strerror}") from None
    # A power cut can leave the file's tail as zero bytes (the size was updated, the data not).
    stripped = raw.rstrip(b"\x00")
    truncated = bool(stripped) and not stripped.endswith(b"\n")
    lines = stripped.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    if not lines:
        raise FileFormatError(path, "empty file, not a puppet take", line=1)
    try:
        head = parse_json(lines[0])
    except (ValueError, UnicodeDecodeError):
        raise FileFormatError(path, "not a puppet take (the first line is not a JSON header)", line=1) from None
    if not isinstance(head, dict):
        raise FileFormatError(path, "not a puppet take (the first line is not a JSON header)", line=1)
    rig, specs = describe(head, path)
    check_track_header(head, path)
    times: list[list[float]] = [[] for _ in specs]
    handles: list[list[Any]] = [[] for _ in specs]
    gaps: list[list[tuple[float, float]]] = [[] for _ in specs]
    open_gap: list[float | None] = [None] * len(specs)
    placements: list[list[Any]] = [[] for _ in specs]
    stances: list[list[tuple[float, bool]]] = [[] for _ in specs]
    events = []
    bad: list[tuple[int, str]] = []
    good = [lines[0]]
    body = lines[1:]
    for n, line in enumerate(body, start=2):
        if not line.strip():
            continue
        try:
            obj, t, track, problem = _record(line, len(specs))
        except FileFormatError as err:
            if n == len(body) + 1 and truncated:
                continue  # the crash cut the last line: drop it
            if not lenient:
                raise FileFormatError(path, f"{err.problem} (run `puppet take repair` to drop it)", err.field,
                                      line=n) from None
            bad.append((n, err.problem))
            continue
        if problem is not None and not lenient:
            raise FileFormatError(path, problem[1] + " (run `puppet take repair` to drop it)", problem[0], line=n)
        if problem is not None:
            bad.append((n, problem[1]))
            continue
        kind = obj.get("event")
        if kind is None and track is not None:  # (a sample without a track is a problem above)
            if times[track] and t < times[track][-1]:
                if not lenient:
                    raise FileFormatError(path, f"track {specs[track]['layer']!r}: times must not decrease",
                                          "t", line=n)
                bad.append((n, "time goes back"))
                continue
            root = obj.get(fmt.PLACEMENT_FIELD)
            if root is not None and not _numbers3(root):
                if not lenient:
                    raise FileFormatError(path, "must be a placement [x, z, heading] (run `puppet take repair` "
                                          "to drop the line)", fmt.PLACEMENT_FIELD, line=n)
                bad.append((n, "bad placement"))
                continue
            times[track].append(t)
            handles[track].append(obj["handle"])
            placements[track].append(root)
        elif kind == "stance" and track is not None:
            stances[track].append((t, bool(obj.get("mirror", False))))
        elif kind == "gap_start" and track is not None:
            open_gap[track] = t
        elif kind == "gap_end" and track is not None:
            began = open_gap[track]
            if began is not None:
                gaps[track].append((began, t))
            open_gap[track] = None
        elif kind is not None:
            events.append(Event(t, str(kind), {k: v for k, v in obj.items() if k not in ("t", "event")}))
        good.append(line)
    tracks = []
    for i, spec in enumerate(specs):
        ts = np.asarray(times[i], dtype=np.float64)
        began = open_gap[i]
        if began is not None:
            gaps[i].append((began, float(ts[-1]) if ts.size else began))
        walk = spec.get("walk")
        place = None
        if walk is not None:
            if not isinstance(walk, dict) or any(p is None for p in placements[i]):
                raise FileFormatError(path, f"track {spec['layer']!r} walks: every sample needs its "
                                      f"{fmt.PLACEMENT_FIELD!r} placement", f"tracks[{i}].walk", line=1)
            place = np.asarray(placements[i], dtype=np.float64).reshape(-1, 3)
        tracks.append(Track(spec["layer"], ts, np.asarray(handles[i], dtype=np.float64).reshape(-1, 3),
                            str(spec.get("source", "")), spec.get("device"), gaps[i], place, stances[i], walk,
                            character=str(spec.get("character", "")), devlog=spec.get("devlog"),
                            copied_from=spec.get("copied_from")))
    return Parsed(head, rig, tracks, events, truncated, bad, good)


def _numbers3(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 3 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in v)


def _record(line: bytes, n_tracks: int) -> tuple[dict[str, Any], float, int | None, tuple[str, str] | None]:
    """(object, t, track, (field, problem) or None) of one body line; FileFormatError if it is not JSON."""
    try:
        obj = parse_json(line)
        if not isinstance(obj, dict):
            raise ValueError("not an object")
    except (ValueError, UnicodeDecodeError):
        raise FileFormatError("", "damaged line, not a JSON object") from None
    t = obj.get("t")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t):
        return obj, 0.0, None, ("t", "not a take line (JSON with a time t)")
    track = obj.get("track")
    if track is not None and not (isinstance(track, int) and not isinstance(track, bool) and 0 <= track < n_tracks):
        return obj, float(t), None, ("track", f"must be a track number 0..{n_tracks - 1}")
    if obj.get("event") is None:
        if track is None or not _numbers3(obj.get("handle")):
            return obj, float(t), track, ("handle", "a sample needs a track and a handle [x, y, z]")
    return obj, float(t), track, None


def repair_lines(path: PathLike) -> Parsed:
    """The layered take at ``path`` read leniently (damaged lines and a cut last line left out)."""
    return parse_tracks(Path(path), True, _layered_specs)


def combined_times(tracks: list[Track]) -> np.ndarray:
    """Every track's sample times, merged (the take's own sample times)."""
    all_t = np.concatenate([t.times for t in tracks]) if tracks else np.zeros(0)
    out: np.ndarray = np.unique(all_t)
    return out


def evaluate(rig: Any, tracks: list[Track], times: ArrayLike, out: Pose | None = None,
             work: Scratch | None = None) -> Pose:
    """The composed poses at ``times`` (N,): each layer at its track's handle (a batch Pose).

    A walking layer's track gives that layer's world poses (:func:`walking_poses`).
    ``out`` and ``work``: as :meth:`puppet.layers.LayeredRig.poses_at` takes them (the
    tracks' handles are sampled into ``work`` too).
    """
    from ..layers import LayeredRig

    if not isinstance(rig, LayeredRig):
        raise PuppetError("a layered take is evaluated with a layered rig (one with the take's layers)")
    by_name = {t.layer: t for t in tracks}
    missing = [name for name in rig.names if name not in by_name]
    if missing:
        raise PuppetError(f"layer {missing[0]!r} has no track in this take; give a rig with the take's layers "
                          f"({', '.join(by_name)})")
    # A track no layer follows would drop its motion from every export without a word.
    unused = [name for name in by_name if name not in rig.names]
    if unused:
        raise PuppetError(f"the take's track {unused[0]!r} has no layer in this rig (its layers: "
                          f"{', '.join(rig.names)}); add a layer named {unused[0]!r}, or keep the layer and mute "
                          "it to leave its motion out")
    at = np.asarray(times, dtype=np.float64).reshape(-1)
    hs = np.empty((len(rig.names), len(at), 3)) if work is None else work.array("handles", (len(rig.names), len(at), 3))
    for i, name in enumerate(rig.names):
        by_name[name].sample_at(at, out=hs[i])
    given = {}
    for layer in rig.active():
        track = by_name[layer.name]
        if layer.walk and track.placements is not None:
            given[layer.name] = walking_poses(layer.rig, track, at)
    return rig.poses_at(hs, given=given, out=out, work=work)
