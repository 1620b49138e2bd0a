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

    def joint_values(self, pose) -> np.ndarray:
        """(m, 7) per joint ``px py pz qw qx qy qz`` (local or world, puppet's frame)."""
        v = self._values
        if self.joints == "world":
            world = self.skeleton.world(pose)
            v[:, :3] = world[:, :3, 3]
            _frames.joints_into(np.ascontiguousarray(world[:, :3, :3]), v, 3)
        else:
            v[:, :3] = self.skeleton.offsets
            v[0, :3] = pose.root
            _frames.joints_into(np.ascontiguousarray(pose.rotations, dtype=np.float64), v, 3)
        return v

    def frame(self, handle, pose, weights=None, layers=None) -> bytes:
        """The bundle of one frame; ``weights`` (n,) the keys' weights, or None to send none.

        ``layers``: a layered rig's ``(names, handles (L, 3))``, every layer's handle, or None.
        """
        elements = [self._handle.element(oscpack.floats_be(handle).tobytes())]
        if layers is not None:
            names, handles = layers
            rows = oscpack.floats_be(np.asarray(handles, dtype=np.float64).reshape(len(names), 3))
            for name, row in zip(names, rows):
                tpl = self._layers.get(name)
                if tpl is None:
                    tpl = self._layers[name] = oscpack.Template("/puppet/layer/handle", (str(name),), 3)
                elements.append(tpl.element(row.tobytes()))
        values = oscpack.floats_be(self.joint_values(pose))
        elements += [tpl.element(row.tobytes()) for tpl, row in zip(self._joints, values)]
        if weights is not None:
            keys = self._keys
            while len(keys) < len(weights):
                keys.append(oscpack.Template("/puppet/key", (len(keys),), 1))
            w = oscpack.floats_be(weights)
            elements += [keys[i].element(w[i:i + 1].tobytes()) for i in range(len(w))]  # (a slice keeps ">f4")
        return oscpack.bundle_sized(elements)

    @staticmethod
    def event(name: str, *args) -> bytes:
        """One ``/puppet/event`` message."""
        return oscpack.message("/puppet/event", name, *args)
