"""puppet's own OSC namespace, for show control and custom receivers.

Coordinates are puppet's: metres, right-handed, Y up, the character facing +Z;
quaternions ``w x y z``. One bundle per frame holds ``/puppet/handle``, with a layered
rig one ``/puppet/layer/handle`` per layer, every ``/puppet/joint/<name>`` and every
``/puppet/key``; events go as single messages when they happen.

=============================== ======================================================
address                         arguments
=============================== ======================================================
``/puppet/handle``              ``f x, f y, f z``: the handle, scene frame (a layered
                                rig: the handle of the layer that moved)
``/puppet/layer/handle``        ``s layer, f x, f y, f z``: a layered rig's every
                                layer's handle, one message each, in layer order (the
                                name as an argument: any layer name is one)
``/puppet/joint/<name>``        ``f px py pz qw qx qy qz``: the joint's transform,
                                local (relative to its parent; the root's is its world
                                transform) or world (``?joints=world``)
``/puppet/key``                 ``i index, f weight``: each key's interpolation weight
                                at the handle (index from 0, as in take events; the
                                weights sum to 1 and may be negative)
``/puppet/event``               ``s name, …``: ``record_start s take``, ``record_stop
                                s take``, ``key_set i index``, ``marker f t s label``,
                                ``device_lost``, ``device_back``, ``end``
=============================== ======================================================
"""

from __future__ import annotations

import numpy as np

from . import _frames, oscpack

JOINT_SPACES = ("local", "world")
_NO_WORLD = np.zeros((0, 4, 4))  # local joints read no world transforms


class OscEncoder:
    """Encodes frames of one character in puppet's namespace.

    Parameters
    ----------
    skeleton : puppet.engine.skeleton.Skeleton
    joints : {"local", "world"}
        Which transform ``/puppet/joint/<name>`` carries.
    """

    def __init__(self, skeleton, joints: str = "local") -> None:
        if joints not in JOINT_SPACES:
            raise ValueError(f"joints must be one of {', '.join(JOINT_SPACES)}, got {joints!r}")
        self.skeleton = skeleton
        self.joints = joints
        self._handle = oscpack.Template("/puppet/handle", (), 3)
        self._joints = [oscpack.Template(f"/puppet/joint/{name}", (), 7) for name in skeleton.joints]
        self._values = np.empty((len(skeleton), 7))
        self._keys: list[oscpack.Template] = []  # /puppet/key i, one per key index (grown as keys come)
        self._layers: dict[str, oscpack.Template] = {}  # /puppet/layer/handle s name, one per layer name
        # The bundle laid out for the last frame's layer names and key count (laid out again when they change),
        # and the view of its values the joints fill.
        self._shape: tuple[tuple[str, ...] | None, int] | None = None
        self._layout: oscpack.Layout | None = None
        self._joint_slots = self._values

    def joint_values(self, pose, world=None, out=None) -> np.ndarray:
        """(m, 7) per joint ``px py pz qw qx qy qz`` (local or world, puppet's frame).

        ``world``: the pose's world transforms (m, 4, 4) if already computed (world joints
        only). Into ``out`` (m, 7), by default the encoder's own array, overwritten by the next frame.
        """
        out = self._values if out is None else out
        sk = self.skeleton
        local = self.joints == "local"
        if world is None:
            world = _NO_WORLD if local else sk.world(pose)
        rot = pose.rotations
        if rot.dtype != np.float64 or not rot.flags.c_contiguous:
            rot = np.ascontiguousarray(rot, dtype=np.float64)
        _frames.joint_values_into(np.asarray(pose.root, dtype=np.float64), rot, sk.offsets, world, local, out)
        return out

    def _layout_for(self, names, n_weights: int) -> oscpack.Layout:
        """The bundle for a frame with these layer names (or None) and ``n_weights`` key weights."""
        shape = (None if names is None else tuple(str(name) for name in names), n_weights)
        if shape == self._shape and self._layout is not None:
            return self._layout
        parts = [self._handle]
        for name in shape[0] or ():
            tpl = self._layers.get(name)
            if tpl is None:
                tpl = self._layers[name] = oscpack.Template("/puppet/layer/handle", (name,), 3)
            parts.append(tpl)
        parts += self._joints
        keys = self._keys
        while len(keys) < n_weights:
            keys.append(oscpack.Template("/puppet/key", (len(keys),), 1))
        parts += keys[:n_weights]
        layout = oscpack.Layout(parts)
        first = 3 + 3 * len(shape[0] or ())
        self._joint_slots = layout.values[first:first + self._values.size].reshape(self._values.shape)
        self._shape, self._layout = shape, layout
        return layout

    def frame(self, handle, pose, weights=None, layers=None, world=None) -> bytes:
        """The bundle of one frame; ``weights`` (n,) the keys' weights, or None to send none.

        ``layers``: a layered rig's ``(names, handles (L, 3))``, every layer's handle, or None.
        ``world``: the pose's world transforms (m, 4, 4) if already computed.
        """
        names, handles = layers if layers is not None else (None, None)
        n_weights = 0 if weights is None else len(weights)
        layout = self._layout_for(names, n_weights)
        v = layout.values
        v[:3] = handle
        if names is not None:
            v[3:3 + 3 * len(names)] = np.asarray(handles, dtype=np.float64).reshape(-1)
        self.joint_values(pose, world, self._joint_slots)
        if n_weights:
            v[v.size - n_weights:] = weights
        return layout.datagram()

    @staticmethod
    def event(name: str, *args) -> bytes:
        """One ``/puppet/event`` message."""
        return oscpack.message("/puppet/event", name, *args)
