"""What every kind of take says about its time line: samples, duration, start, markers, frames.

A plain or layered :class:`puppet.takes.Take` and a scene's
:class:`puppet.takes.scene.SceneTake` both hold ``times`` (N,) seconds on the take
clock (every track's merged, for a take of tracks), ``events``, ``header`` and
``path``; :class:`Timeline` answers the questions asked of either the same way.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PuppetError
from .format import Event

#: Most frames resampled at once (69 min at 240 fps, 9 h at 30 fps; ~1.6 GB of humanoid
#: poses): a bound so a take with a stray far-future sample cannot allocate without limit.
MAX_FRAMES = 1_000_000


class Timeline:
    """Sample count, duration, start, markers and frame times of a take (a mixin).

    The class using it sets ``times`` (N,), ``events``, ``header`` and ``path``, and
    names itself in messages about a take with no file by :attr:`KIND`.
    """

    KIND = "take"
    times: np.ndarray
    events: list[Event]
    header: dict[str, Any]
    path: Path | None

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def source(self) -> str:
        """The take's file, or ``<take>`` for one in memory (what messages name)."""
        return str(self.path) if self.path else f"<{self.KIND}>"

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample (0 for fewer than two)."""
        return float(self.times[-1] - self.times[0]) if len(self) > 1 else 0.0

    @property
    def started(self) -> str | None:
        """When the take was recorded (the header's ISO 8601 ``started``), if it says."""
        started: str | None = self.header.get("started")
        return started

    def markers(self) -> list[Event]:
        return [e for e in self.events if e.kind == "marker"]

    def require_samples(self, n: int = 2, what: str = "export") -> None:
        """Raise a clear :class:`PuppetError` if the take has fewer than ``n`` samples."""
        if len(self) < n:
            have = "no samples" if len(self) == 0 else f"only {len(self)} sample"
            raise PuppetError(
                f"{self.source}: cannot {what}: the take has {have} (record at least {n} samples)"
            )
        if n >= 2 and self.duration <= 0:
            raise PuppetError(f"{self.source}: cannot {what}: all samples have the same time")

    def frame_times(self, fps: float) -> np.ndarray:
        """Times (seconds, take clock) of frames at ``fps`` from the first sample to the last."""
        if not fps > 0:
            raise PuppetError(f"fps must be positive, got {fps}")
        if len(self) == 0:
            return np.empty(0)
        if not math.isfinite(fps):
            raise PuppetError(f"fps must be a finite number, got {fps}")
        n = int(math.floor(self.duration * fps + 1e-9)) + 1
        if n > MAX_FRAMES:
            raise PuppetError(f"{self.source}: {self.duration:g} s at {fps:g} fps is {n} frames, more than "
                              f"{MAX_FRAMES} at once; use a lower fps")
        frames: np.ndarray = self.times[0] + np.arange(n) / float(fps)
        return frames
