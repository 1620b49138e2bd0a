"""Arrays kept from one batch evaluation to the next of the same size.

A whole take is re-evaluated after every key edit (the viewer's take view: 72,000 poses
of 17 joints are 88 MB of rotations, and a layered rig's layers as much again). A
fresh array of that size is fresh memory: the operating system maps and zeroes every
page of it at its first write, and unmaps it when it is freed, which cost as much
system time as the evaluation's own arithmetic on a loaded two-core machine. A
:class:`Scratch` hands out the same arrays again while the size stays the same, to be
filled whole by their user (``out=`` of :meth:`puppet.Rig.poses_at`,
:meth:`puppet.Rig.masked_poses_at`, :meth:`puppet.layers.LayeredRig.poses_at`,
:meth:`puppet.takes.Take.poses`).
"""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from .skeleton import Pose


def fits(a: object, shape: tuple[int, ...]) -> bool:
    """Whether ``a`` can be filled as an ``out=`` array of ``shape``: a writeable C-contiguous float64 ndarray."""
    return (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == shape and a.flags.c_contiguous
            and a.flags.writeable)


class Scratch:
    """Arrays by name, made when first asked for (or when the shape asked for changes), then reused.

    What an array holds between uses is undefined: its user overwrites it whole. One user
    at a time (not thread-safe): whatever was computed into it last is gone at the next
    use, so results that outlive a call must be copied out of it (the take view keeps
    only angles and ghosts, computed anew).
    """

    def __init__(self) -> None:
        self._arrays: dict[Hashable, np.ndarray] = {}

    def array(self, key: Hashable, shape: tuple[int, ...]) -> np.ndarray:
        """A C-contiguous float64 array of ``shape`` kept under ``key`` (contents undefined)."""
        a = self._arrays.get(key)
        if a is None or a.shape != shape:
            a = self._arrays[key] = np.empty(shape)
        return a

    def pose(self, key: Hashable, n: int, m: int) -> Pose:
        """A batch of ``n`` poses of ``m`` joints kept under ``key`` (root (n, 3), rotations (n, m, 3, 3))."""
        return Pose(self.array((key, "root"), (n, 3)), self.array((key, "rotations"), (n, m, 3, 3)), copy=False)

    @property
    def nbytes(self) -> int:
        """Bytes held."""
        return sum(a.nbytes for a in self._arrays.values())

    def clear(self) -> None:
        """Let every array go (their memory returns to the system once no one else holds them)."""
        self._arrays = {}
