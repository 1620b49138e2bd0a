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
        self._times: list[float] = []
        self._points: list[np.ndarray] = []

    @property
    def duration(self) -> float:
        return self._times[-1] if self._times else 0.0

    @property
    def path(self) -> np.ndarray:
        return np.array(self._points, dtype=np.float64).reshape(-1, 3)

    @property
    def times(self) -> np.ndarray:
        return np.array(self._times, dtype=np.float64)

    def record(self) -> None:
        self._times, self._points, self._t = [], [], 0.0
        self.state = "recording"

    def stop(self) -> None:
        self.state = "idle"
        if not self._times:
            self._t = 0.0

    def play(self) -> None:
        if not self._times:
            raise PuppetError("nothing recorded yet: press Record, move the handle, then Stop")
        self._play()

    def seek(self, t: float) -> None:
        """Jump to ``t`` seconds; scrubbing a stopped recording shows it (paused)."""
        super().seek(t)
        if self.state == "idle" and self._times:
            self.state = "paused"

    def sample(self, t: float) -> np.ndarray:
        """The recorded handle at time ``t`` seconds (clamped), shape (3,)."""
        times, pts = self.times, self.path
        if len(times) == 1:
            return pts[0].copy()
        return np.array([np.interp(t, times, pts[:, k]) for k in range(3)])

    def update(self, dt: float, handle: np.ndarray) -> np.ndarray | None:
        if self.state == "recording":
            if self._times:
                self._t += max(float(dt), 0.0)
            self._times.append(self._t)
            self._points.append(np.array(handle, dtype=np.float64))
            return None
        if self.state == "playing":
            self._advance(dt)
            return self.sample(self._t)
        if self.state == "paused" and self._times:
            return self.sample(self._t)
        return None
