"""Record and replay of handle motion behind the viewer's Record / Play / Stop buttons.

:class:`Playback` is the contract the editor drives (and the shared time line:
state, loop, speed, play / pause / seek); :class:`PathRecorder` is the built-in one,
recording the handle's path in memory. A live session's take recorder
(:class:`puppet.session.viewer.SessionPlayback`) is another.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PuppetError

if TYPE_CHECKING:
    from ..engine.skeleton import Pose
    from ..takes import Take

#: What a playback shows besides the handle: (world pose, placement [x, z, heading]
#: or None, the key rig drawn or None).
Frame = tuple["Pose", "np.ndarray | None", "object | None"]


class Playback(ABC):
    """A recorder/player of handle motion, and the time line every one shares.

    ``state`` is one of ``"idle"``, ``"recording"``, ``"playing"``, ``"paused"``;
    ``time`` and ``duration`` are seconds; ``speed`` scales playback; ``loop``
    repeats it. :meth:`update` is called once per frame with the seconds since the
    last frame and the current handle; while playing it returns the handle position
    to show (else None). :attr:`path` (k, 3) is drawn in the scene.

    Subclasses give ``duration``, ``path``, ``record``, ``stop``, ``play`` and
    ``update``; :meth:`_play` and :meth:`_advance` move the time line for them.
    """

    def __init__(self) -> None:
        self.state = "idle"
        self.loop = True
        self.speed = 1.0
        self._t = 0.0

    @property
    def time(self) -> float:
        return self._t

    @property
    @abstractmethod
    def duration(self) -> float:
        """Seconds recorded (while recording: so far)."""

    @property
    @abstractmethod
    def path(self) -> np.ndarray:
        """The handle path (k, 3), metres, world frame, drawn in the scene."""

    @abstractmethod
    def record(self) -> None: ...

    @abstractmethod
    def stop(self) -> None: ...

    @abstractmethod
    def play(self) -> None: ...

    @abstractmethod
    def update(self, dt: float, handle: np.ndarray) -> np.ndarray | None:
        """Advance by ``dt`` seconds; the handle (3,) to show, or None to leave it."""

    def frame(self) -> Frame | None:
        """The recorded pose to show now instead of the rig's, or None (the default).

        A take knows its own poses (key edits during it, walking); a path of handle
        positions does not, and the editor evaluates the rig at the handle.
        """
        return None

    def layer_handles(self) -> Mapping[str, np.ndarray] | None:
        """While playing a layered take: every layer's handle (3,) metres now, by layer name (default None)."""
        return None

    def shown_take(self) -> Take | None:
        """The recorded take shown (not while recording), for the whole-take view (default None).

        A layered take is evaluated there along every layer's own track
        (:meth:`puppet.viewer.take_view.TakeView.update_take`); None: the view follows
        :attr:`path` alone.
        """
        return None

    def pause(self) -> None:
        if self.state == "playing":
            self.state = "paused"

    def seek(self, t: float) -> None:
        self._t = float(np.clip(t, 0.0, self.duration))

    def _play(self) -> None:
        """Start playing (from the start again if at the end)."""
        if self._t >= self.duration:
            self._t = 0.0
        self.state = "playing"

    def _advance(self, dt: float) -> None:
        """While playing: ``dt`` seconds × ``speed`` on, wrapping if ``loop``, else pausing at the end."""
        self._t += max(float(dt), 0.0) * self.speed
        if self._t > self.duration:
            if self.loop and self.duration > 0:
                self._t %= self.duration
            else:
                self._t = self.duration
                self.state = "paused"


class PathRecorder(Playback):
    """In-memory recording and replay of the handle's path (the editor's default :class:`Playback`).

    Recording appends ``(t, handle)`` once per frame; playing interpolates the
    handle linearly between samples at ``speed`` × real time.
    """

    def __init__(self) -> None:
        super().__init__()
        self._clear()

    def _clear(self) -> None:
        # Growing arrays, not lists: every frame reads the whole path several times (drawing
        # it, the whole-take view) and playing reads it too; rebuilding a 10-minute path
        # from a list of samples cost tens of ms each time. Fresh arrays at each recording,
        # so a path handed out earlier never changes.
        self._times_buf = np.empty(1024, dtype=np.float64)
        self._points_buf = np.empty((1024, 3), dtype=np.float64)
        self._count = 0

    def _append(self, t: float, handle: np.ndarray) -> None:
        if self._count == len(self._times_buf):
            self._times_buf = np.concatenate([self._times_buf, np.empty_like(self._times_buf)])
            self._points_buf = np.concatenate([self._points_buf, np.empty_like(self._points_buf)])
        self._times_buf[self._count] = t
        self._points_buf[self._count] = handle
        self._count += 1

    @property
    def duration(self) -> float:
        return float(self._times_buf[self._count - 1]) if self._count else 0.0

    @property
    def path(self) -> np.ndarray:
        """The recorded handles (k, 3), metres, world frame (a read-only view)."""
        view = self._points_buf[:self._count]
        view.flags.writeable = False
        return view

    @property
    def times(self) -> np.ndarray:
        """The samples' times (k,), seconds from the first (a read-only view)."""
        view = self._times_buf[:self._count]
        view.flags.writeable = False
        return view

    def record(self) -> None:
        self._clear()
        self._t = 0.0
        self.state = "recording"

    def stop(self) -> None:
        self.state = "idle"
        if not self._count:
            self._t = 0.0

    def play(self) -> None:
        if not self._count:
            raise PuppetError("nothing recorded yet: press Record, move the handle, then Stop")
        self._play()

    def seek(self, t: float) -> None:
        """Jump to ``t`` seconds; scrubbing a stopped recording shows it (paused)."""
        super().seek(t)
        if self.state == "idle" and self._count:
            self.state = "paused"

    def sample(self, t: float) -> np.ndarray:
        """The recorded handle at time ``t`` seconds (clamped), shape (3,)."""
        times, pts = self.times, self.path
        if len(times) == 1:
            return pts[0].copy()
        return np.array([np.interp(t, times, pts[:, k]) for k in range(3)])

    def update(self, dt: float, handle: np.ndarray) -> np.ndarray | None:
        if self.state == "recording":
            if self._count:
                self._t += max(float(dt), 0.0)
            self._append(self._t, handle)
            return None
        if self.state == "playing":
            self._advance(dt)
            return self.sample(self._t)
        if self.state == "paused" and self._count:
            return self.sample(self._t)
        return None
