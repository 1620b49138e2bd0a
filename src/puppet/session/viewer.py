"""The live session and recorded takes as the viewer's handle source and playback.

:class:`SessionSource` is the session's listener for the viewer: it feeds a
:class:`~puppet.session.LiveSession` into the viewer's editor (its
``handle_source``); :class:`SessionPlayback` is the editor's Record / Play / Stop
(real takes, with their raw device logs), and :class:`TakePlayer` samples a take
over time for playback and ``puppet replay TAKE``. The viewer knows nothing of
sessions: these adapters speak its small interfaces
(:class:`~puppet.viewer.handle_source.HandleSource`,
:class:`~puppet.viewer.playback.Playback`) and the session's public API, so imports
go one way (session → viewer).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, cast

import numpy as np

from ..engine.mirror import walking_rigs
from ..engine.placement import world_points
from ..errors import PuppetError
from ..layers import LayeredRig
from ..takes import Take
from ..viewer.handle_source import HandleSource
from ..viewer.playback import Playback
from .listener import Frame, Listener
from .loop import LiveSession

if TYPE_CHECKING:
    from ..engine.rig import Rig
    from ..engine.skeleton import Pose
    from ..viewer.camera import Camera


class TakePlayer:
    """A take's handle path as a function of time, for playback and ``puppet replay TAKE``.

    Parameters
    ----------
    take : puppet.takes.Take
        At least one sample.

    Notes
    -----
    Times are seconds from the take's first sample; the handle is interpolated as
    the exporters do (:meth:`puppet.takes.Take.sample_at`: linear, holding across
    device gaps). The pose shown is the take's own (:meth:`puppet.takes.Take.poses`,
    at the recorded sample nearest in time), so key edits made during the take and
    walking (root motion, stance foot) play back as performed.
    """

    def __init__(self, take: Take):
        take.require_samples(1, "play")
        self.take = take
        self.t0 = float(take.times[0])
        self.duration = take.duration
        self._poses: Pose | None = None
        self._walk: tuple[np.ndarray, tuple[Rig, Rig]] | None = None  # (stance side per sample, key rigs)
        self._layer_walk: tuple | None = None  # a layered take's (walking track, its two key sets), or (None, None)

    def handle_at(self, t: float) -> np.ndarray:
        """Handle (3,) metres, world frame, at ``t`` seconds (clamped to the take)."""
        t = min(max(float(t), 0.0), self.duration)
        handle, placement = self.take.sample_at(np.array([self.t0 + t]))
        if placement is None:
            return handle[0]
        return world_points(placement[0], handle[0])

    def frame_at(self, t: float):
        """(world pose, placement [x, z, heading] or None, key rig or None) shown at ``t`` seconds.

        A layered take with a walking track: its placement at ``t`` and the walking
        layer's key set of the foot then in stance.
        """
        if self._poses is None:
            self._poses = self.take.poses()
            feet = self.take.walk_feet
            if feet is not None and self.take.placements is not None:
                # A walking take is recorded against one plain rig (walking has no layers).
                rig = cast("Rig", self.take.final_rig())
                self._walk = (self.take.stance_sides(), walking_rigs(rig, feet))
        t = min(max(float(t), 0.0), self.duration)
        i = int(np.clip(np.searchsorted(self.take.times, self.t0 + t), 0, len(self.take) - 1))
        if i > 0 and (self.take.times[i] - self.t0 - t) > (self.t0 + t - self.take.times[i - 1]):
            i -= 1
        pose = self._poses[i]
        walking, key_rigs = self._walking_track()
        if walking is not None:
            at = [self.t0 + t]
            return pose, walking.placements_at(at)[0], key_rigs[int(walking.sides_at(at)[0])]
        if self._walk is None:
            return pose, None, None
        side, key_rigs = self._walk
        placements = self.take.placements
        assert placements is not None  # a walk is only set up for a take with placements
        return pose, placements[i].copy(), key_rigs[side[i]]

    def _walking_track(self) -> tuple:
        """A layered take's (walking track, its two key sets, made once), or (None, None)."""
        if self._layer_walk is None:
            from ..takes.layered import walking_rigs_of

            found = None
            for tr in self.take.tracks or ():
                if tr.placements is not None and len(tr.times):
                    rig = self.take.final_rig()
                    layer_rig = rig.layer(tr.layer).rig if isinstance(rig, LayeredRig) else rig
                    found = (tr, walking_rigs_of(layer_rig, tr))
                    break
            self._layer_walk = found or (None, None)
        return self._layer_walk

    def layer_handles_at(self, t: float) -> dict[str, np.ndarray] | None:
        """A layered take: every layer's handle (3,) metres at ``t`` seconds, in the world; None for a plain take.

        A walking track's placement carries the handles, which its take holds in the
        walking character's frame, into the world (where the viewer draws them).
        """
        if self.take.tracks is None:
            return None
        at = [self.t0 + min(max(float(t), 0.0), self.duration)]
        out = {tr.layer: tr.sample_at(at)[0] for tr in self.take.tracks if len(tr.times)}
        walking, _ = self._walking_track()
        if walking is not None:
            placement = walking.placements_at(at)[0]
            out = {name: world_points(placement, h) for name, h in out.items()}
        return out

    @property
    def path(self) -> np.ndarray:
        """The whole handle path (N, 3), metres, world frame."""
        return self.take.world_handles()


class SessionSource(HandleSource, Listener):
    """A :class:`puppet.viewer.handle_source.HandleSource` driven by a :class:`LiveSession`.

    It listens to the session's frames (:meth:`on_frame`). Each ``poll()`` (once per
    drawn frame) stamps the samples of the previous frame as shown, performs the
    button actions that came in, turns the mapping to the camera (``camera()``
    returns the viewer's :class:`~puppet.viewer.camera.Camera`, so "push right" is
    right on screen) and returns the handle (None when it did not move, so mouse
    drags are not overridden).

    With ``threaded=True`` the session's reader thread processes samples at the
    device's rate (:meth:`LiveSession.start_thread`); otherwise ``poll`` processes
    what has arrived since the last frame.
    """

    def __init__(self, session: LiveSession, camera: Callable[[], Camera] | None = None, threaded: bool = False):
        self.session = session
        self.camera = camera
        self._last: np.ndarray | None = None
        self._latest: np.ndarray | None = None  # the handle of the last frame the session handed on
        session.add_listener(self)
        if threaded:
            session.start_thread()

    def on_frame(self, frame: Frame) -> None:
        self._latest = frame.handle

    def poll(self):
        s = self.session
        s.frame_shown()
        if self.camera is not None:
            right, up, back = self.camera().basis()
            with s.lock:
                s.mapping.set_camera(np.column_stack([right, up, back]))
        if not s.threaded:
            s.drain()
        else:
            s.perform_pending()
        with s.lock:
            latest = self._latest
        if latest is None or (self._last is not None and np.array_equal(self._last, latest)):
            return None
        self._last = latest.copy()
        return self._last.copy()

    def world(self):
        """Walking: (world pose, placement [x, z, heading], the stance foot's key set); else None."""
        return self.session.world()

    @property
    def status(self) -> str:
        return self.session.status().line()


class SessionPlayback(Playback):
    """A :class:`puppet.viewer.playback.Playback` whose Record / Stop record real takes.

    Record starts a take in the session (with its raw device log); Stop saves it and
    loads it for playback; Play / Pause / Seek play the last take (or a take given
    up front, for ``puppet replay TAKE``) at ``speed``, looping if ``loop``.
    """

    def __init__(self, session: LiveSession | None = None, take: Take | None = None):
        super().__init__()
        self.session = session
        self.player: TakePlayer | None = TakePlayer(take) if take is not None and len(take) else None
        self._live_path: list = []

    @property
    def time(self) -> float:
        if self.state == "recording" and self.session is not None:
            return self.session.take_time()
        return self._t

    @property
    def duration(self) -> float:
        if self.state == "recording":
            return self.time
        return self.player.duration if self.player is not None else 0.0

    @property
    def path(self) -> np.ndarray:
        if self.state == "recording":
            return np.array(self._live_path, dtype=np.float64).reshape(-1, 3)
        if self.player is not None:
            return self.player.path
        return np.empty((0, 3))

    def record(self) -> None:
        if self.session is None:
            raise PuppetError("no device: recording needs `puppet live --device SPEC`")
        if not self.session.recording:
            self.session.start_recording()
        self._live_path = []
        self.state = "recording"

    def stop(self) -> None:
        if self.state == "recording" and self.session is not None:
            path = self.session.stop_recording()
            if path is None and self.session.takes:
                path = self.session.takes[-1]  # stopped by a device button
            if path is not None:
                take = Take.load(path)
                self.player = TakePlayer(take) if len(take) else None
            self._t = 0.0
        elif self.state in ("playing", "paused"):
            self._t = 0.0
        self.state = "idle"

    def play(self) -> None:
        if self.player is None:
            raise PuppetError("nothing recorded yet: press Record, perform, then Stop")
        self._play()

    def update(self, dt: float, handle) -> np.ndarray | None:
        # A device button may have started or stopped the take behind the GUI's back.
        if self.session is not None:
            if self.session.recording and self.state != "recording":
                self._live_path, self.state = [], "recording"
            elif not self.session.recording and self.state == "recording":
                self.state = "recording"
                self.stop()
        if self.state == "recording":
            if not self._live_path or np.any(self._live_path[-1] != handle):
                self._live_path.append(np.array(handle, dtype=np.float64))
            return None
        if self.player is None:
            return None
        if self.state == "playing":
            self._advance(dt)
            return self.player.handle_at(self._t)
        if self.state == "paused":
            return self.player.handle_at(self._t)
        return None

    def layer_handles(self):
        """A layered take while playing or paused: every layer's handle at its track now, else None."""
        player = self.player
        if player is None or self.state not in ("playing", "paused"):
            return None
        return player.layer_handles_at(self._t)

    def shown_take(self) -> Take | None:
        """The take loaded for playback (None while recording)."""
        return None if self.player is None or self.state == "recording" else self.player.take

    def frame(self):
        """While playing or paused: the take's own (pose, placement, key rig) now, else None."""
        if self.player is None or self.state not in ("playing", "paused"):
            return None
        return self.player.frame_at(self._t)
