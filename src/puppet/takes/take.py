"""Takes: what a performer performed, recorded so that a crash loses almost nothing.

A take stores the handle trajectory at the device's rate, the ground placements, the
key and setting changes made during the take, and the rig it was recorded against
(embedded). Poses are *not* stored: they are computed from the trajectory by
whichever rig is given (:meth:`Take.poses`), so editing keys after recording and
re-exporting changes the animation without performing again.

This module is the take's data and its resampling; the file format is
:mod:`puppet.takes.format`, recording :mod:`puppet.takes.writer`, reading and repair
:mod:`puppet.takes.reader`, and the poses :mod:`puppet.takes.poses`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..engine.placement import world_points
from ..engine.skeleton import Pose
from ..errors import PuppetError
from . import format as fmt
from . import layered, poses, reader
from .format import Event
from .timeline import Timeline

if TYPE_CHECKING:
    from ..atomic import PathLike
    from ..engine.rig import Rig
    from ..engine.scratch import Scratch
    from ..layers import LayeredRig

class Take(Timeline):
    """A recorded (or generated) take.

    Attributes
    ----------
    path : Path or None
    header : dict
        The header line (``format``, ``version``, ``rig``, ``device``, ``started``, ``devlog``…).
    times : ndarray, shape (N,)
        Sample times, seconds since the take started, non-decreasing.
    handles : ndarray, shape (N, 3)
        Handle positions, metres, in the character's frame (the rig's input).
    placements : ndarray, shape (N, 3) or None
        Ground placement ``[x, z, heading_rad]`` per sample (:mod:`puppet.engine.placement`),
        or None for a take that does not move over the ground.
    events : list of Event
    truncated : bool
        The file was cut in the middle of a line (a crash); the partial line was dropped.
    tracks : list of puppet.takes.layered.Track, or None
        A layered take (:mod:`puppet.takes.layered`): one handle track per layer; then
        ``times`` are every track's sample times merged and ``handles`` the first
        track's handle at them. None for a take of a plain rig.
    """

    def __init__(self, header: dict[str, Any], times: ArrayLike, handles: ArrayLike,
                 placements: ArrayLike | None = None, events: Iterable[Event] = (), *, path: PathLike | None = None,
                 truncated: bool = False):
        self.header = header
        self.path = Path(path) if path is not None else None
        self.times = np.asarray(times, dtype=np.float64).reshape(-1)
        self.handles = np.asarray(handles, dtype=np.float64).reshape(-1, 3)
        if self.handles.shape[0] != self.times.shape[0]:
            raise ValueError(f"take: {len(self.times)} times but {len(self.handles)} handles")
        self.placements = None if placements is None else np.asarray(placements, dtype=np.float64).reshape(-1, 3)
        if self.placements is not None and self.placements.shape[0] != self.times.shape[0]:
            raise ValueError(f"take: {len(self.times)} times but {len(self.placements)} placements")
        self.events = list(events)
        self.truncated = truncated
        self.tracks: list[layered.Track] | None = None
        self._rig: Rig | None = None
        self._layers: LayeredRig | None = None  # a layered take's rig

    # -- construction ------------------------------------------------------------
    @classmethod
    def from_arrays(cls, rig: Rig | dict[str, Any], times: ArrayLike, handles: ArrayLike,
                    placements: ArrayLike | None = None, events: Iterable[Event | dict[str, Any]] = (),
                    device_info: object = None, meta: dict[str, Any] | None = None) -> Take:
        """A take made in memory (a script, a simulation, a test); :meth:`save` writes it."""
        header = fmt.header(rig, device_info, meta=meta)
        given = [e if isinstance(e, Event) else Event(float(e["t"]), e["event"],
                                                       {k: v for k, v in e.items() if k not in ("t", "event")})
                 for e in events]
        at = np.asarray(times, dtype=np.float64).reshape(-1)
        placed = [dataclasses.replace(e, sample_index=int(np.searchsorted(at, e.t, "left"))) for e in given]
        take = cls(header, at, handles, placements, placed)
        if np.any(np.diff(take.times) < 0):
            raise ValueError("take: times must be non-decreasing")
        return take

    @classmethod
    def from_tracks(cls, rig: LayeredRig, tracks: Iterable[layered.Track], events: Iterable[Event] = (),
                    meta: dict[str, Any] | None = None, devlogs: list[dict[str, Any]] | None = None,
                    started: str | None = None) -> Take:
        """A layered take in memory: ``rig`` a LayeredRig, ``tracks`` one :class:`~.layered.Track` per layer.

        ``devlogs``: the raw device logs recorded beside it (the header's ``devlogs``);
        ``started``: when it was recorded (ISO 8601; default now).
        """
        tracks = list(tracks)
        head = layered.header(rig, tracks, meta, devlogs, started)
        return cls._layered(head, rig, tracks, list(events))

    @classmethod
    def _layered(cls, head: dict[str, Any], rig: LayeredRig, tracks: list[layered.Track], events: list[Event],
                 path: PathLike | None = None, truncated: bool = False) -> Take:
        times = layered.combined_times(tracks)
        first = next((t for t in tracks if len(t.times)), None)
        handles = first.sample_at(times) if first is not None else np.zeros((len(times), 3))
        take = cls(head, times, handles, None, events, path=path, truncated=truncated)
        take.tracks = tracks
        take._layers = rig
        return take

    @classmethod
    def load(cls, path: PathLike) -> Take:
        """Read a take file; a line cut by a crash at the end is dropped (``.truncated``).

        Raises
        ------
        FileFormatError
            Naming the file and line, for anything but a cut last line.
        """
        if layered.is_layered(path):
            head, rig, tracks, events, truncated = layered.parse(path)
            return cls._layered(head, rig, tracks, events, path=path, truncated=truncated)
        p = reader.parse(Path(path), lenient=False)
        return cls(p.header, p.times, p.handles, p.placements, p.events, path=path, truncated=p.truncated)

    def save(self, path: PathLike) -> Path:
        """Write the whole take atomically (temporary file + rename)."""
        target = Path(path)
        if self.tracks is not None and self._layers is not None:
            layered.write(target, self._layers, self.tracks, self.events, self.header.get("meta"),
                          self.header.get("devlogs"), self.header.get("started"))
            self.path = target
            return target
        lines = [fmt.dumps(self.header)]
        ev = sorted(self.events, key=lambda e: (e.sample_index, e.t))
        k = 0
        placements = self.placements
        for i in range(len(self.times) + 1):
            while k < len(ev) and ev[k].sample_index <= i:
                lines.append(fmt.dumps(ev[k].to_json()))
                k += 1
            if i == len(self.times):
                break
            lines.append(fmt.sample_line(self.times[i], self.handles[i], None if placements is None else placements[i]))
        reader.write_take_bytes(target, ("\n".join(lines) + "\n").encode())
        self.path = target
        return target

    # -- what it holds -----------------------------------------------------------
    def __repr__(self) -> str:
        name = self.path.name if self.path else "<memory>"
        return f"Take({name}, {len(self)} samples, {self.duration:.3f} s, {len(self.events)} events)"

    @property
    def rate(self) -> float:
        """Median sample rate, Hz (0 for fewer than two samples)."""
        if len(self) < 2:
            return 0.0
        dt = np.diff(self.times)
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt)) if dt.size else 0.0

    @property
    def device(self) -> dict[str, Any] | None:
        device: dict[str, Any] | None = self.header.get("device")
        return device

    @property
    def devlog(self) -> Path | None:
        """The raw device log recorded beside the take (the first device's of a layered take; absolute when
        the take has a path)."""
        logs = self.devlogs
        return logs[0] if logs else None

    @property
    def devlogs(self) -> list[Path]:
        """Every raw device log recorded beside the take, one per device (a plain take: its one, if any)."""
        return fmt.devlog_files(self.header, self.path)

    @property
    def rig(self) -> Rig | LayeredRig:
        """The rig the take was recorded against (a :class:`puppet.Rig`, at the take's start).

        A layered take's is its :class:`puppet.layers.LayeredRig` (the same ``skeleton``,
        ``pose_at`` and ``poses_at``).
        """
        if self._layers is not None:
            return self._layers
        if self._rig is None:
            self._rig = poses.embedded_rig(self)
        return self._rig

    def final_rig(self) -> Rig | LayeredRig:
        """The embedded rig with every key/setting change made during the take applied.

        A layered take's rig (its takes record no key changes).
        """
        if self._layers is not None:
            return self._layers
        return poses.final_rig(self)

    def gaps(self) -> list[tuple[float, float]]:
        """(start, end) seconds of every device gap (an unclosed gap ends at the last sample)."""
        out, start = [], None
        for e in self.events:
            if e.kind == "gap_start" and start is None:
                start = e.t
            elif e.kind == "gap_end" and start is not None:
                out.append((start, e.t))
                start = None
        if start is not None:
            out.append((start, float(self.times[-1]) if len(self) else start))
        return out

    # -- sampling ----------------------------------------------------------------
    def sample_at(self, times: ArrayLike) -> tuple[np.ndarray, np.ndarray | None]:
        """Handles (N, 3) and placements (N, 3) or None at arbitrary ``times`` (N,).

        Linear between samples; headings are unwrapped before interpolating so a
        turn through ±π does not spin the other way. Across a device gap the handle
        holds its last value (as it did live) instead of sliding to the next one.
        """
        from .sampling import held, interpolate

        if len(self) == 0:
            raise PuppetError(f"{self.source}: the take has no samples")
        at = np.asarray(times, dtype=np.float64).reshape(-1)
        hold = held(self.times, (start for start, _end in self.gaps()))  # a gap: hold the sample before it
        handles = interpolate(self.times, self.handles, at, hold)
        placements = None
        if self.placements is not None:
            r = self.placements.copy()
            r[:, 2] = np.unwrap(r[:, 2])
            placements = interpolate(self.times, r, at, hold)
        return handles, placements

    def resample(self, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """Frame times (F,) at ``fps`` and the handle (F, 3) at each (see :meth:`sample_at`)."""
        times = self.frame_times(fps)
        return times, self.sample_at(times)[0]

    def world_handles(self, fps: float | None = None) -> np.ndarray:
        """Handle positions (N, 3) in the world (placements applied), at samples or frames."""
        if fps is None:
            handles, placements = self.handles, self.placements
        else:
            handles, placements = self.sample_at(self.frame_times(fps))
        if placements is None:
            return handles.copy()
        return world_points(placements, handles)

    def poses(self, rig: Rig | LayeredRig | None = None, fps: float | None = None,
              progress: Callable[[int, int], object] | None = None, out: Pose | None = None,
              work: Scratch | None = None) -> Pose:
        """The performed animation, computed now from the trajectory.

        Parameters
        ----------
        rig : puppet.Rig, optional
            Evaluate every sample with this rig (e.g. the take's rig with keys edited
            after recording). By default the embedded rig is used and the key and
            setting changes made during the take are replayed where they happened.
        fps : float, optional
            Resample to frames at this rate (:meth:`frame_times`) instead of using
            the recorded samples.
        progress : callable, optional
            ``progress(done, total)`` in samples.
        out : Pose, optional
            A batch of N (or F) poses of the rig's skeleton in writeable C-contiguous
            float64 arrays, filled and returned (a take evaluated again after every key
            edit then needs no new take-sized array).
        work : puppet.engine.scratch.Scratch, optional
            A layered take's per-layer arrays and sampled handles are kept there between
            calls (:meth:`puppet.layers.LayeredRig.poses_at`).

        Returns
        -------
        Pose
            A batch of N (or F) poses; ``root`` in world metres, ``rotations`` local.
        """
        if self.tracks is not None:
            times = self.times if fps is None else self.frame_times(fps)
            return layered.evaluate(rig if rig is not None else self._layers, self.tracks, times, out, work)
        from ..engine.rig import Rig

        if rig is not None and not isinstance(rig, Rig):
            raise PuppetError(f"{self.source}: a plain take is evaluated with a plain rig, not a layered one")
        return poses.evaluate(self, rig, fps, progress, out)

    def stance_sides(self, times: ArrayLike | None = None) -> np.ndarray:
        """Walking: which foot's key set drives each sample (or each of ``times``), shape (n,).

        0 = the rig's own (first) foot, 1 = the mirrored set (see
        :func:`puppet.takes.poses.stance_sides`).
        """
        return poses.stance_sides(self, times)

    @property
    def walk_feet(self) -> tuple[str, str] | None:
        """The two feet of a walking take, or None for a take that does not walk."""
        return poses.walk_feet(self)

