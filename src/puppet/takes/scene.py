"""Scene takes: every character of a :class:`puppet.scene.Scene` with its own handle tracks.

A take of a scene is version 3 (a plain rig's take stays 1, a layered rig's 2). It is a
layered take whose tracks also say which character they drove, and whose header embeds
the whole scene (each character's rig embedded, so the take stands alone)::

    {"format": "puppet-take", "version": 3, "scene": {<Scene.to_dict(embed=True)>},
     "tracks": [{"character": "alice", "layer": "main", "source": "", "device": {<DeviceInfo>} | null,
                 "devlog": "take1.devlog.jsonl"},
                {"character": "bob", "layer": "main", "source": "", "device": null}, ...],
     "devlogs": [{"file": "take1.devlog.jsonl", "device": "spacemouse", "take_start": 0.0}],
     "started": ..., "puppet": ..., "meta": {...}}
    {"t": 0.016, "track": 0, "handle": [0.1, 1.2, 0.3]}
    {"t": 0.800, "event": "gap_start", "track": 0}
    {"t": 2.000, "event": "marker", "label": "bow"}

The header's ``devlogs`` and the tracks' ``devlog`` are a layered take's: the raw log of
every device the session opened, beside the take (:mod:`puppet.session.devlogs`). The
sample, gap and event lines are a layered take's too (:mod:`puppet.takes.layered`, read,
written, recorded and repaired by the same code). Every layer of every character has one track; a
character no device drove in the take has a track holding the handle it stood at (one
sample), so the take replays and exports every character. Handles are in each
character's own frame; its placement (in the embedded scene) puts it in the world.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..engine.placement import place_root
from ..engine.skeleton import Pose
from ..errors import FileFormatError
from ..scene import Scene
from . import format as fmt
from .format import SCENE_VERSION, Event
from .layered import (
    Parsed,
    Track,
    TrackTakeWriter,
    combined_times,
    parse_tracks,
    take_version,
    track_entries,
    track_header,
    write_lines,
)
from .timeline import Timeline

if TYPE_CHECKING:
    from ..atomic import PathLike
    from .take import Take


def is_scene_take(path: PathLike) -> bool:
    """Whether the take at ``path`` is a scene (version 3) take, from its first line."""
    return take_version(path) == SCENE_VERSION


class SceneTake(Timeline):
    """A take of a scene: the scene (rigs embedded), one handle track per character layer, events.

    Attributes
    ----------
    header : dict
    scene : puppet.scene.Scene
        As it was when the take was recorded (its rigs embedded in the header).
    tracks : list of Track
        ``track.character`` and ``track.layer`` say which handle each is.
    events : list of Event
        Markers and other take-wide events.
    times : ndarray (N,)
        Every track's sample times, merged (seconds).
    """

    KIND = "scene take"

    def __init__(self, header: dict[str, Any], scene: Scene, tracks: list[Track], events: list[Event],
                 path: PathLike | None = None, truncated: bool = False):
        self.header = header
        self.scene = scene
        self.tracks = list(tracks)
        self.events = list(events)
        self.path = Path(path) if path is not None else None
        self.truncated = truncated
        self.times = combined_times(self.tracks)
        _check_tracks(scene, self.tracks, self.source)

    # -- construction ------------------------------------------------------------
    @classmethod
    def from_tracks(cls, scene: Scene, tracks: list[Track], events: list[Event] | tuple[Event, ...] = (),
                    meta: dict[str, Any] | None = None, devlogs: list[dict[str, Any]] | None = None) -> SceneTake:
        """A scene take in memory; :meth:`save` writes it."""
        return cls(header(scene, tracks, meta, devlogs), scene, tracks, list(events))

    @classmethod
    def load(cls, path: PathLike) -> SceneTake:
        """Read a scene take; a line cut by a crash at the end is dropped (``.truncated``); any other damaged
        line is an error naming it (``puppet take repair`` drops it)."""
        p = parse_tracks(Path(path), False, _scene_specs)
        return cls(p.header, p.rig, p.tracks, p.events, path=path, truncated=p.truncated)

    def save(self, path: PathLike) -> Path:
        """Write the whole take atomically."""
        self.path = write_lines(path, self.header, self.tracks, self.events)
        return self.path

    # -- what it holds -----------------------------------------------------------
    def __repr__(self) -> str:
        name = self.path.name if self.path else "<memory>"
        return f"SceneTake({name}, {', '.join(self.scene.names)}, {len(self)} samples, {self.duration:.3f} s)"

    @property
    def devlogs(self) -> list[Path]:
        """The raw device logs recorded beside the take, one per device (absolute when it has a path)."""
        return fmt.devlog_files(self.header, self.path)

    def tracks_of(self, name: str) -> list[Track]:
        """The tracks of character ``name``, in its rig's layer order."""
        actor = self.scene.actor(name)
        by_layer = {t.layer: t for t in self.tracks if t.character == name}
        return [by_layer[layer] for layer in actor.rig.names]

    def driven(self) -> list[str]:
        """The characters some device drove in this take (the others hold the one handle they started at)."""
        return [name for name in self.scene.names if any(len(t.times) > 1 for t in self.tracks_of(name))]

    # -- per character -------------------------------------------------------------
    def actor_take(self, name: str) -> Take:
        """Character ``name``'s part of the take as a take of its own rig, on the scene's clock.

        Every character's take has the same sample times (the scene's, :attr:`times`),
        so their frames line up in every export. A plain rig's take carries the
        character's placement as its ground placement, so exports and playback place it
        where the scene does; a layered rig's take is placed by :meth:`poses`.
        """
        from .take import Take

        actor = self.scene.actor(name)
        tracks = self.tracks_of(name)
        times = self.times
        if actor.rig.plain:
            tr = tracks[0]
            events: list[dict[str, Any]] = [e.to_json() for e in self.events]
            for start, end in tr.gaps:
                events += [{"t": start, "event": "gap_start"}, {"t": end, "event": "gap_end"}]
            events.sort(key=lambda e: float(e["t"]))
            placements = np.tile(actor.placement, (len(times), 1))
            take = Take.from_arrays(actor.main, times, tr.sample_at(times), placements, events,
                                    device_info=tr.device, meta={"scene_character": name})
        else:
            same = [Track(t.layer, times, t.sample_at(times), t.source, t.device, list(t.gaps)) for t in tracks]
            take = Take.from_tracks(actor.rig, same, list(self.events), meta={"scene_character": name})
        take.path = None
        return take

    def poses(self, name: str, fps: float | None = None, rig: Any = None) -> Pose:
        """Character ``name``'s world poses at the samples (or frames at ``fps``): a batch Pose.

        ``rig`` evaluates with another rig (edited keys) instead of the one recorded.
        """
        actor = self.scene.actor(name)
        take = self.actor_take(name)
        if actor.rig.plain:
            return take.poses(rig=rig, fps=fps)  # placed by the take's placements
        pose = take.poses(rig=rig, fps=fps)
        root, rotations = place_root(np.tile(actor.placement, (len(pose.root), 1)), pose.root,
                                     np.array(pose.rotations))
        return Pose(root, rotations)

    def world_handles(self, name: str, times: ArrayLike) -> np.ndarray:
        """The character's handles (L, N, 3) in the world at ``times``, one row per layer."""
        actor = self.scene.actor(name)
        return np.stack([actor.world_handle(t.sample_at(times)) for t in self.tracks_of(name)])


def header(scene: Scene, tracks: list[Track], meta: dict[str, Any] | None = None,
           devlogs: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The header line of a scene take of ``scene`` with ``tracks`` (the rest as a layered take's,
    :func:`puppet.takes.layered.track_header`)."""
    base = track_header(SCENE_VERSION, tracks, meta, devlogs)
    return {"format": base.pop("format"), "version": base.pop("version"), "scene": scene.to_dict(embed=True),
            **base}


def _scene_specs(head: dict[str, Any], path: Path) -> tuple[Scene, list[dict[str, Any]]]:
    """A scene take's scene and track entries, checked: each names a character and one of its layers."""
    if head.get("version") != SCENE_VERSION:
        raise FileFormatError(path, f"not a scene take (version must be {SCENE_VERSION})", "version", line=1)
    scene = Scene.from_dict(head.get("scene"), f"{path}:1: scene")
    specs = track_entries(head, path, "character layer")
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict) or spec.get("character") not in scene.names:
            raise FileFormatError(path, f"must name a character of the scene ({', '.join(scene.names)})",
                                  f"tracks[{i}].character", line=1)
        layers = scene.actor(spec["character"]).rig.names
        if spec.get("layer") not in layers:
            raise FileFormatError(path, f"must name a layer of {spec['character']!r}'s rig ({', '.join(layers)})",
                                  f"tracks[{i}].layer", line=1)
    return scene, specs


def repair_lines(path: PathLike) -> Parsed:
    """The scene take at ``path`` read leniently (damaged lines and a cut last line left out)."""
    return parse_tracks(Path(path), True, _scene_specs)


def _check_tracks(scene: Scene, tracks: list[Track], source: str) -> None:
    """Every layer of every character has exactly one track, and each track names one of them."""
    seen: dict[tuple[str, str], int] = {}
    for i, t in enumerate(tracks):
        if t.character not in scene.names:
            raise FileFormatError(source, f"track {i} names no character of the scene ({', '.join(scene.names)})",
                                  f"tracks[{i}].character")
        key = (t.character, t.layer)
        if key in seen:
            raise FileFormatError(source, f"character {t.character!r} layer {t.layer!r} has two tracks "
                                  f"({seen[key]} and {i})", f"tracks[{i}]")
        seen[key] = i
    for actor in scene.actors:
        for layer in actor.rig.names:
            if (actor.name, layer) not in seen:
                raise FileFormatError(source, f"character {actor.name!r} layer {layer!r} has no track "
                                      "(a scene take holds one per character layer)", "tracks")
    for t in tracks:
        if len(t.times) == 0:
            raise FileFormatError(source, f"character {t.character!r} layer {t.layer!r}: its track has no samples",
                                  "tracks")


class SceneTakeWriter(TrackTakeWriter):
    """Writes a scene take while it is recorded: a crash loses at most ``flush_interval`` s of it.

    A :class:`~puppet.takes.layered.TrackTakeWriter` (the header at once, lines flushed
    and ``fsync``-ed by its background thread) whose header holds the scene, and which
    starts every track with its handle at t = 0. Within a track, times never go back
    (a sample is moved up to its track's last time); tracks of different devices
    interleave (each device has its own clock).
    """

    def __init__(self, path: PathLike, scene: Scene, tracks: list[Track], meta: dict[str, Any] | None = None,
                 flush_interval: float = 0.1, devlogs: list[dict[str, Any]] | None = None):
        super().__init__(path, header(scene, tracks, meta, devlogs), len(tracks), flush_interval)
        for i, t in enumerate(tracks):
            self.add_track_sample(i, 0.0, t.handles[0])

    def sample(self, t: float, track: int, handle: ArrayLike) -> None:
        """Track ``track``'s handle (3,) metres at ``t`` seconds."""
        self.add_track_sample(track, max(float(t), self._track_t[track]), np.asarray(handle, dtype=np.float64))

    def event(self, t: float, kind: str, **data: Any) -> None:
        """An event line: ``gap_start``/``gap_end`` with ``track``, ``marker`` with ``label``."""
        if "track" in data:
            self.add_track_event(int(data["track"]), t, kind)
        else:
            self.add_event(t, kind, **data)
