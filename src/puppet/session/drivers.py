"""What the mapped handle drives in a live session: a fixed handle, or a walking body.

:class:`~puppet.session.LiveSession` hands every mapped handle to one :class:`Driver`
and reads back the handle and pose to show and what a take records
(:meth:`Driver.take_sample`). :class:`HandleDriver` evaluates the rig at the handle;
:class:`WalkingDriver` lets the handle steer a :class:`puppet.walk.Walker` over the
ground (paper §3.2), the handle staying planted under the stance foot.
"""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING

import numpy as np

from ..engine.skeleton import Pose
from ..errors import PuppetError
from .listener import TakeSample

if TYPE_CHECKING:
    from ..walk import Walker


class Driver(abc.ABC):
    """Base class: turns mapped handles into the handle and pose shown, and take samples.

    Attributes
    ----------
    handle : ndarray (3,)
        The handle in the scene, metres (replaced, never changed in place).
    pose : Pose
        The pose shown.
    """

    handle: np.ndarray
    pose: Pose

    @abc.abstractmethod
    def update(self, t: float, mapped) -> None:
        """The mapping gave handle ``mapped`` (3,) metres at device time ``t`` seconds."""

    def take_sample(self) -> TakeSample:
        """What a take records now."""
        return TakeSample(self.handle)

    def reset_clock(self) -> None:
        """The device was lost: forget timing state so nothing jumps across the gap."""

    def set_rig(self, rig) -> None:
        """Evaluate with ``rig`` from now on (the session's rig or the reader thread's copy of it)."""

    def key_position(self) -> np.ndarray:
        """Where a key set now goes (3,); raises :class:`PuppetError` where keys cannot be set."""
        return self.handle.copy()

    def weights(self, handle) -> np.ndarray:
        """Each key's interpolation weight at ``handle`` (n,); empty where keys do not apply."""
        return np.zeros(0)

    def take_meta(self) -> dict:
        """Entries for a take's ``meta`` that say how to replay it (e.g. ``walk``)."""
        return {}

    def world(self):
        """Walking: (world pose, placement [x, z, heading], the stance foot's key set); else None."""
        return None


class HandleDriver(Driver):
    """The handle is the rig's input: the pose is ``rig.pose_at(handle)`` (the rest pose without keys)."""

    def __init__(self, rig, handle):
        self.rig = rig
        self.handle = np.array(handle, dtype=np.float64).reshape(3)
        self.pose = self._evaluate()

    def _evaluate(self) -> Pose:
        rig = self.rig
        if len(rig) == 0:
            return rig.skeleton.rest_pose()
        return rig.pose_at(self.handle)

    def update(self, t: float, mapped) -> None:
        self.handle = np.array(mapped, dtype=np.float64)
        self.pose = self._evaluate()

    def set_rig(self, rig) -> None:
        self.rig = rig
        self.pose = self._evaluate()

    def weights(self, handle) -> np.ndarray:
        rig = self.rig
        return rig.weights_at(handle) if len(rig) else np.zeros(0)


class WalkingDriver(Driver):
    """Drive a :class:`~puppet.walk.Walker` from a device: the device steers the body, not the handle.

    Each update takes the device's mapped handle (whatever the mapping: SpaceMouse
    rate control, spring-back, a tracker) at a time, and treats its motion over the
    ground as where the body should go. The body walks the way a person does: only
    forward along its heading, turning toward the travel direction along arcs of at
    least ``min_radius`` (so pushing the cap left walks the character round to the
    left). The built-in rig has no side-step or turning-on-the-spot keys, and a planted
    leg cannot follow sideways motion, so neither is asked of it. The walker keeps the
    stance foot planted on the ground handle (paper §3.2). Keys are not set while
    walking (the handle is planted); takes hold the handle in the character's frame,
    the placements and a ``stance`` event at each footfall.

    Parameters
    ----------
    walker : Walker
    turn_gain : float
        Turn rate (rad/s) per radian between the heading and the travel direction.
    max_turn_rate : float
        rad/s.
    min_speed : float
        m/s below which the body does not turn (standing still keeps its heading).
    min_radius : float
        Tightest turn, metres: the turn rate is at most speed / min_radius, so the body
        does not spin on a planted foot (the built-in rig has no turning keys).
    max_speed : float
        m/s; faster steering is clamped (a walk, not a teleport).
    """

    def __init__(self, walker: Walker, turn_gain: float = 3.0, max_turn_rate: float = 2.0,
                 min_speed: float = 0.05, max_speed: float = 2.0, min_radius: float = 0.6):
        self.walker = walker
        self.turn_gain = float(turn_gain)
        self.max_turn_rate = float(max_turn_rate)
        self.min_speed = float(min_speed)
        self.max_speed = float(max_speed)
        self.min_radius = float(min_radius)
        self._last: tuple[float, np.ndarray] | None = None
        self.velocity = np.zeros(2)  # (x, z) world m/s of the last update
        self.handle = walker.handle.copy()
        self.pose = walker.pose()

    def reset_clock(self) -> None:
        """Forget the last steering sample (after a device gap: no jump across it)."""
        self._last = None

    def update(self, t: float, mapped) -> None:
        """Move the body toward ``mapped`` (3,) at time ``t`` seconds; the pose is the walker's."""
        self.pose = self._steer(t, mapped)
        self.handle = self.walker.handle.copy()

    def set_rig(self, rig) -> None:
        # The walker follows its own source rig (it rebuilds both key sets when it changes).
        self.pose = self.walker.pose()

    def take_sample(self) -> TakeSample:
        w = self.walker
        # The take replays each stance with its foot's key set (puppet.takes.poses).
        return TakeSample(w.local_handle, w.placement.copy(), w.feet[w.stance], bool(w.stance))

    def key_position(self) -> np.ndarray:
        raise PuppetError("keys are not set while walking (the handle is planted); "
                          "edit the walking rig with `puppet edit walk`")

    def take_meta(self) -> dict:
        return {"walk": {"feet": list(self.walker.feet)}}

    def world(self):
        w = self.walker
        return self.pose.copy(), w.placement.copy(), w.rigs[w.stance]

    def _steer(self, t: float, steer) -> Pose:
        """The world pose after moving the body toward ``steer`` (3,) at time ``t`` seconds."""
        steer = np.asarray(steer, dtype=np.float64).reshape(3)
        w = self.walker
        if self._last is None or not np.all(np.isfinite(steer)):
            self._last = (float(t), steer.copy())
            return w.pose()
        t0, s0 = self._last
        self._last = (float(t), steer.copy())
        dt = float(t) - t0
        if not (dt > 0.0):
            return w.pose()
        dt = min(dt, 0.25)  # a stall is not a leap
        vx, vz = (steer[0] - s0[0]) / dt, (steer[2] - s0[2]) / dt
        speed = math.hypot(vx, vz)
        if speed > self.max_speed:
            vx, vz = vx * self.max_speed / speed, vz * self.max_speed / speed
            speed = self.max_speed
        self.velocity = np.array([vx, vz])
        heading = w.placement[2]
        if speed < self.min_speed:
            return w.step(dt, (0.0, 0.0), 0.0)
        want = math.atan2(vx, vz)  # heading whose forward (+Z local) points along the travel
        diff = (want - heading + math.pi) % (2 * math.pi) - math.pi
        # Slow down while facing away, but keep walking so the turn is an arc, not a spin.
        forward = speed * max(math.cos(diff), 0.25)
        limit = min(self.max_turn_rate, forward / self.min_radius)
        turn = max(-limit, min(limit, self.turn_gain * diff))
        return w.step(dt, (0.0, forward), turn)


