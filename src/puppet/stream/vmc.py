"""VMC protocol frames: a pose as a performer sends it to a marionette.

The VMC protocol (protocol.vmc.info, "Marionette" receive spec) is OSC over UDP.
Per frame puppet sends one bundle of:

============================ =====================================================
``/VMC/Ext/OK``              ``(int) loaded`` = 1: a model is loaded, bones follow
``/VMC/Ext/T``               ``(float) time``: seconds since the stream started
``/VMC/Ext/Root/Pos``        ``(string) "root"``, ``(float) p.x p.y p.z q.x q.y q.z
                             q.w``: the avatar root's placement (the origin,
                             unrotated: the hips carry the character's motion)
``/VMC/Ext/Bone/Pos``        ``(string) name``, ``(float) p.x p.y p.z q.x q.y q.z
                             q.w`` per humanoid bone the character maps (Unity
                             ``HumanBodyBones`` names): local position and rotation
                             relative to its bone parent (:mod:`puppet.engine.humanoid`)
============================ =====================================================

Frames: VMC coordinates are Unity's — left-handed, Y up, an avatar faces +Z and its
left is −X; puppet's are right-handed, Y up, facing +Z, left +X. The two differ by
the mirror ``S = diag(−1, 1, 1)``: a position ``p`` becomes ``S p`` and a rotation
``R`` becomes ``S R S``, which for a quaternion ``(w, x, y, z)`` is ``(w, x, −y,
−z)``; VMC writes quaternions ``x y z w``. The conversion is exact (and its own
inverse, :func:`from_unity`). Units are metres in both.
"""

from __future__ import annotations

import struct

import numpy as np

from ..engine.humanoid import HumanoidMap
from . import _frames, oscpack

#: The port marionettes (receivers) listen on by default.
DEFAULT_PORT = 39539
_MIRROR = np.array([-1.0, 1.0, 1.0])


def to_unity(positions, quaternions) -> tuple[np.ndarray, np.ndarray]:
    """puppet → Unity: positions (..., 3) metres, quaternions (..., 4) ``w x y z`` → ``x y z w``."""
    p = np.asarray(positions, dtype=np.float64) * _MIRROR + 0.0  # (+ 0.0: no -0.0 on the wire)
    q = np.asarray(quaternions, dtype=np.float64)
    return p, np.stack([q[..., 1], -q[..., 2], -q[..., 3], q[..., 0]], axis=-1) + 0.0


def from_unity(positions, quaternions) -> tuple[np.ndarray, np.ndarray]:
    """Unity → puppet: positions (..., 3), quaternions (..., 4) ``x y z w`` → ``w x y z``."""
    p = np.asarray(positions, dtype=np.float64) * _MIRROR + 0.0
    q = np.asarray(quaternions, dtype=np.float64)
    return p, np.stack([q[..., 3], q[..., 0], -q[..., 1], -q[..., 2]], axis=-1) + 0.0


class VmcEncoder:
    """Encodes poses of one character as VMC frames (one OSC bundle each).

    Parameters
    ----------
    skeleton : puppet.engine.skeleton.Skeleton
        A character with a humanoid map (others are refused, saying how to give one).

    ``frame(pose, t)`` returns the datagram for ``pose`` at stream time ``t`` seconds.
    """

    def __init__(self, skeleton) -> None:
        self.skeleton = skeleton
        self.map = HumanoidMap(skeleton)
        ok = oscpack.Template("/VMC/Ext/OK", (1,)).element(b"")
        root = oscpack.Template("/VMC/Ext/Root/Pos", ("root",), 7).element(
            struct.pack(">7f", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
        stamp = oscpack.Template("/VMC/Ext/T", (), 1)
        bones = [oscpack.Template("/VMC/Ext/Bone/Pos", (name,), 7) for name in self.map.bones]
        # One frame's datagram, laid out once: its floats are the time, then 7 per bone.
        self._layout = oscpack.Layout([ok, stamp, root, *bones])
        self._values = self._layout.values[1:].reshape(len(self.map), 7)  # a view: the kernel writes in place

    @property
    def bones(self) -> tuple[str, ...]:
        """The ``HumanBodyBones`` names sent, in order."""
        return self.map.bones

    def bone_values(self, pose, world=None) -> np.ndarray:
        """(k, 7) per bone ``p.x p.y p.z q.x q.y q.z q.w`` in Unity's frame (what goes on the wire).

        The same numbers as ``to_unity(*HumanoidMap.local(world))``, in one compiled loop.
        ``world``: the pose's world transforms (m, 4, 4) if already computed. The array
        returned is the encoder's own, overwritten by the next frame.
        """
        m = self.map
        if world is None:
            world = self.skeleton.world(pose)
        _frames.bones_into(world, m.joints, m.parents, m.rest, self._values)
        return self._values

    def frame(self, pose, t: float, world=None) -> bytes:
        """The datagram of ``pose`` at stream time ``t`` s (``world``: its world transforms, if known)."""
        m = self.map
        if world is None:
            world = self.skeleton.world(pose)
        layout = self._layout
        _frames.vmc_frame_into(world, m.joints, m.parents, m.rest, float(t), layout.values, layout.slots,
                               layout.words)
        return layout.written()
