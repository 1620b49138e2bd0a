"""Characters as hierarchies of rigid parts, and their poses.

Conventions (the whole package uses them)
-----------------------------------------
- Units are metres. The world is right-handed and **Y-up** (glTF's convention); a
  character faces +Z at rest.
- Joint ``j``'s local transform is ``[R_j | offset_j]``: rotate by ``R_j`` (a 3×3
  rotation matrix, column vectors), then translate by the rest offset from the
  parent. ``R_j`` is the joint's whole local rotation, not a change from rest: the
  rest pose has ``R_j = rest_rotations[j]`` (identity for the built-in characters,
  whatever the file said for an imported one).
- Joints are rigid: an imported joint node's scale is baked into its children's
  offsets (exact) and into the skin's bind matrices (``puppet.engine.characters.model``);
  FK never scales. The root's transform is ``[R_0 | root]``: ``Pose.root`` is the root joint's
  world position (``offsets[0]`` is its rest position).
- World transforms are 4×4 homogeneous matrices, ``W_j = W_parent(j) · L_j``.
- Arrays may carry leading batch dimensions: a :class:`Pose` holds one pose
  (``root`` (3,), ``rotations`` (m, 3, 3)) or a batch (``root`` (N, 3),
  ``rotations`` (N, m, 3, 3)), like SciPy's ``Rotation``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import FileFormatError
from ..schema import Const, Field, Free, List, Matrix, Nullable, Number, Object, String, Vector, Where, check

if TYPE_CHECKING:
    from .characters.model import CharacterSource, Model

PART_KINDS = ("box", "capsule", "sphere")


@dataclass(frozen=True)
class Part:
    """The rigid shape drawn for a joint, in the joint's local frame.

    - ``"box"``: ``size`` is the full extents (x, y, z), centred at ``center``.
    - ``"capsule"``: a cylinder of radius ``size[0]`` and length ``size[1]`` (the
      hemispherical caps add ``size[0]`` at each end) along the local axis ``axis``,
      centred at ``center``.
    - ``"sphere"``: radius ``size[0]`` at ``center``.
    """

    kind: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    color: tuple[float, float, float] = (0.72, 0.74, 0.8)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "center": list(self.center),
            "size": list(self.size),
            "axis": list(self.axis),
            "color": list(self.color),
        }


class Skeleton:
    """A tree of joints with rest offsets and a part shape per joint.

    Parameters
    ----------
    joints : sequence of str
        Unique joint names; ``joints[0]`` is the root.
    parents : sequence of int, shape (m,)
        Parent index of each joint, ``-1`` for the root; parents come before children.
    offsets : array_like, shape (m, 3)
        Rest offset of each joint from its parent, metres (the root's is its rest
        world position).
    parts : sequence of Part or None, optional
        The shape drawn for each joint (None: nothing drawn).
    name : str
        The character's name (built-in characters are loaded by it).
    rest_rotations : array_like, shape (m, 3, 3), optional
        Each joint's local rotation at rest (default identity).
    humanoid : dict, optional
        The humanoid bone map (Unity ``HumanBodyBones`` name → ``{"joint", "rest"}``,
        see :mod:`puppet.engine.humanoid`), for streaming to programs that expect humanoid
        bones; None when the character has none.
    source : CharacterSource, optional
        The file an imported character came from (``None`` for built-in and JSON
        characters); ``model`` its mesh and skin (:mod:`puppet.engine.characters.model`).
    """

    def __init__(self, joints: Sequence[str], parents: ArrayLike, offsets: ArrayLike,
                 parts: Sequence[Part | None] | None = None, name: str = "", humanoid: dict[str, Any] | None = None,
                 rest_rotations: ArrayLike | None = None, source: CharacterSource | None = None,
                 model: Model | None = None):
        joints = tuple(str(j) for j in joints)
        parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        offsets = np.asarray(offsets, dtype=np.float64)
        m = len(joints)
        if m == 0:
            raise ValueError("skeleton: needs at least one joint")
        if parents.shape != (m,):
            raise ValueError(f"skeleton: parents has {parents.shape[0]} entries for {m} joints")
        if offsets.shape != (m, 3):
            raise ValueError(f"skeleton: offsets must have shape ({m}, 3), got {offsets.shape}")
        if len(set(joints)) != m:
            dup = sorted({j for j in joints if joints.count(j) > 1})
            raise ValueError(f"skeleton: duplicate joint names {dup}")
        if parents[0] != -1 or np.any(parents[1:] < 0):
            raise ValueError("skeleton: joint 0 must be the only root (parent -1)")
        if np.any(parents[1:] >= np.arange(1, m)):
            raise ValueError("skeleton: every parent must come before its child")
        if not np.all(np.isfinite(offsets)):
            raise ValueError("skeleton: offsets must be finite")
        if rest_rotations is None:
            rest = np.repeat(np.eye(3)[None], m, axis=0)
        else:
            rest = np.array(rest_rotations, dtype=np.float64)
            if rest.shape != (m, 3, 3):
                raise ValueError(f"skeleton: rest_rotations must have shape ({m}, 3, 3), got {rest.shape}")
            gram = np.swapaxes(rest, -1, -2) @ rest
            if not (np.all(np.isfinite(rest)) and np.allclose(gram, np.eye(3), atol=1e-6)
                    and np.allclose(np.linalg.det(rest), 1.0, atol=1e-6)):
                raise ValueError("skeleton: rest_rotations must be rotation matrices")
        parts = list(parts) if parts is not None else [None] * m
        if len(parts) != m:
            raise ValueError(f"skeleton: {len(parts)} parts for {m} joints")
        self.name = name
        if humanoid is not None:
            from .humanoid import check

            humanoid = check(humanoid, joints, f"<character {name}>")
        self.humanoid = humanoid
        self.joints = joints
        self.parents = parents
        self.offsets = offsets
        self.parts = tuple(parts)
        self.rest_rotations = rest
        self.rest_rotations.setflags(write=False)
        self.source = source
        self.model = model
        self._index = {j: i for i, j in enumerate(joints)}
        self.parents.setflags(write=False)
        self.offsets.setflags(write=False)

    # -- structure ---------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.joints)

    def __repr__(self) -> str:
        return f"Skeleton({self.name!r}, {len(self)} joints)"

    def index(self, name: str) -> int:
        """Index of joint ``name``; ``KeyError`` naming it if unknown."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no joint named {name!r} (joints: {', '.join(self.joints)})") from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.nonzero(self.parents == j)[0]]

    def chain(self, joint: int) -> list[int]:
        """Indices from the root down to ``joint`` inclusive."""
        out = [joint]
        while self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return out[::-1]

    # -- poses -------------------------------------------------------------------
    def rest_pose(self) -> Pose:
        """The rest rotations (identity for built-ins), root at its rest position."""
        return Pose(self.offsets[0].copy(), self.rest_rotations.copy())

    def world(self, pose: Pose) -> np.ndarray:
        """World transforms, shape (..., m, 4, 4), of a pose or a batch of poses."""
        from ._kernels import forward_kinematics

        root = np.ascontiguousarray(pose.root, dtype=np.float64)
        rot = np.ascontiguousarray(pose.rotations, dtype=np.float64)
        if rot.shape[-3:] != (len(self), 3, 3):
            raise ValueError(
                f"pose: rotations must have shape (..., {len(self)}, 3, 3), got {rot.shape}"
            )
        batch = rot.shape[:-3]
        out = forward_kinematics(
            root.reshape(-1, 3), rot.reshape(-1, len(self), 3, 3), self.parents, self.offsets
        )
        shaped: np.ndarray = out.reshape(batch + (len(self), 4, 4))
        return shaped

    def world_batch(self, poses: Pose) -> np.ndarray:
        """Batched form of :meth:`world`: (N, m, 4, 4) for N poses."""
        return self.world(poses)

    def positions(self, pose: Pose) -> np.ndarray:
        """World positions of the joint origins, shape (..., m, 3)."""
        return self.world(pose)[..., :3, 3]

    # -- files -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The character file contents (``"format": "puppet-character"``)."""
        return {
            "format": "puppet-character",
            "version": 1,
            "name": self.name,
            "joints": [
                {
                    "name": j,
                    "parent": None if p < 0 else self.joints[p],
                    "offset": [float(v) for v in o],
                    **({"rest_rotation": [[float(v) for v in row] for row in r]}
                       if not np.array_equal(r, np.eye(3)) else {}),
                    **({"part": part.to_dict()} if part is not None else {}),
                }
                for j, p, o, r, part in zip(self.joints, self.parents, self.offsets,
                                            self.rest_rotations, self.parts)
            ],
            **({"humanoid": _compact_humanoid(self.humanoid)} if self.humanoid else {}),
        }

    @classmethod
    def from_dict(cls, data: Any, source: object = "<character>", field: str = "") -> Skeleton:
        """Build from character-file contents; errors name ``source`` and the field."""
        pre = f"{field}." if field else ""
        data = check(CHARACTER_SCHEMA, data, source, field)
        items = data["joints"]
        names: list[str] = []
        parents: list[int] = []
        offsets: list[list[float]] = []
        parts: list[Part | None] = []
        rests: list[np.ndarray] = []
        for i, item in enumerate(items):
            where = f"{pre}joints[{i}]"
            name = item["name"]
            if name in names:
                raise FileFormatError(source, f"duplicate joint name {name!r}", f"{where}.name")
            parent = item.get("parent")
            if parent is None:
                if i != 0:
                    raise FileFormatError(source, "only the first joint may have no parent", f"{where}.parent")
                parents.append(-1)
            elif parent in names:
                parents.append(names.index(parent))
            else:
                raise FileFormatError(
                    source, f"parent {parent!r} is not a joint listed before it", f"{where}.parent"
                )
            offsets.append([float(v) for v in item.get("offset", (0.0, 0.0, 0.0))])
            parts.append(_part(item.get("part")))
            rests.append(_rotation(item.get("rest_rotation"), source, f"{where}.rest_rotation"))
            names.append(name)
        if parents[0] != -1:
            raise FileFormatError(source, "the first joint is the root and has no parent", f"{pre}joints[0].parent")
        humanoid = None
        if data.get("humanoid") is not None:
            from .humanoid import check as check_humanoid

            humanoid = check_humanoid(data["humanoid"], names, source, f"{pre}humanoid")
        return cls(names, parents, np.array(offsets), parts, name=str(data.get("name", "")), humanoid=humanoid,
                   rest_rotations=np.array(rests))


def _compact_humanoid(humanoid: dict[str, Any]) -> dict[str, Any]:
    """The file form of a humanoid map: a bare joint name where the rest is the T-pose's."""
    return {bone: v["joint"] if v["rest"] == [1.0, 0.0, 0.0, 0.0] else {"joint": v["joint"], "rest": v["rest"]}
            for bone, v in humanoid.items()}


def _rotation(value: Any, source: object, field: str) -> np.ndarray:
    """A joint's rest rotation (shape already checked by the schema): orthonormal, determinant 1."""
    if value is None:
        return np.eye(3)
    arr = np.asarray(value, dtype=np.float64)
    if not (np.allclose(arr.T @ arr, np.eye(3), atol=1e-6) and abs(np.linalg.det(arr) - 1) < 1e-6):
        raise FileFormatError(source, "not a rotation matrix (must be orthonormal, determinant 1)", field)
    return arr


def _part(value: Any) -> Part | None:
    """The Part of a checked ``part`` entry (absent fields take the defaults below)."""
    if value is None:
        return None
    return Part(
        kind=value["kind"],
        center=_triple(value.get("center", [0.0, 0.0, 0.0])),
        size=_triple(value["size"]),
        axis=_triple(value.get("axis", [0.0, 1.0, 0.0])),
        color=_triple(value.get("color", [0.72, 0.74, 0.8])),
    )


def _triple(v: list[float]) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


#: A drawn part: sizes in metres (> 0, at most 100 m), colour components in [0, 1].
PART_SCHEMA = Object({
    "kind": Field(String(choices=PART_KINDS), required=True),
    "center": Vector(3, 1e3),
    "size": Field(Where(List(Number(ge=0, le=100), 3, 3, expected="a list of 3 sizes in [0, 100] (metres)"),
                        lambda size: bool(size[0] > 0), "the first size must be > 0"), required=True),  # type: ignore[index]
    "axis": Vector(3, 1e3),
    "color": List(Number(ge=0, le=1), 3, 3, expected="a list of 3 colour components in [0, 1]"),
})

#: One joint: offset from its parent in metres (within ±1000 m).
JOINT_SCHEMA = Object({
    "name": Field(String(nonempty=True, max_len=200), required=True),
    "parent": Nullable(String()),
    "offset": Vector(3, 1e3),
    "rest_rotation": Nullable(Matrix(3, 3, bound=2.0)),
    "part": Nullable(PART_SCHEMA),
})

#: A ``puppet-character`` file (or a rig's embedded ``character``).
CHARACTER_SCHEMA = Object({
    "format": Const("puppet-character"),
    "version": Const(1),
    "name": String(max_len=200),
    "joints": Field(List(JOINT_SCHEMA, 1, 10_000), required=True),
    # Bone → joint map for humanoid retargeting; checked against the joints by puppet.humanoid.
    "humanoid": Nullable(Free(depth=4, kind=dict)),
}, expected="a character object")


class Pose:
    """A pose (or a batch of poses) of a skeleton.

    Attributes
    ----------
    root : ndarray, shape (3,) or (N, 3)
        World position of the root joint, metres.
    rotations : ndarray, shape (m, 3, 3) or (N, m, 3, 3)
        Local rotation matrix of every joint (column vectors, relative to the parent).
    """

    __slots__ = ("root", "rotations")

    def __init__(self, root: ArrayLike, rotations: ArrayLike, *, copy: bool = True):
        # copy=False: arrays just made for this pose are kept as they are (a take's
        # rotations are tens of megabytes).
        root = np.array(root, dtype=np.float64, copy=True if copy else None)
        rotations = np.array(rotations, dtype=np.float64, copy=True if copy else None)
        if root.shape[-1:] != (3,):
            raise ValueError(f"pose: root must have shape (3,) or (N, 3), got {root.shape}")
        if rotations.ndim < 3 or rotations.shape[-2:] != (3, 3):
            raise ValueError(f"pose: rotations must have shape (m, 3, 3), got {rotations.shape}")
        if rotations.shape[:-3] != root.shape[:-1]:
            raise ValueError(
                f"pose: batch shapes differ: root {root.shape}, rotations {rotations.shape}"
            )
        self.root: np.ndarray = root
        self.rotations: np.ndarray = rotations

    @property
    def batched(self) -> bool:
        return bool(self.root.ndim > 1)

    def __len__(self) -> int:
        if not self.batched:
            raise TypeError("a single pose has no len(); poses_at() returns batches")
        return int(self.root.shape[0])

    def __getitem__(self, i: Any) -> Pose:
        if not self.batched:
            raise TypeError("a single pose cannot be indexed")
        return Pose(self.root[i], self.rotations[i])

    def copy(self) -> Pose:
        return Pose(self.root.copy(), self.rotations.copy())

    def exact_rotations(self) -> Pose:
        """This pose with each joint's matrix replaced by its nearest true rotation.

        The paper's orthonormalization stops when the columns are orthogonal to about
        1e-3, so FK of :meth:`puppet.Rig.pose_at`'s matrices is off by up to a few
        tenths of a millimetre from FK of rotations. Every display and export (viewer,
        video, plot, CSV, BVH, glTF — the last two can only hold rotations) shows this
        pose, so they agree with each other to float precision.
        """
        from . import _kernels

        rot = np.array(self.rotations, dtype=np.float64, order="C")  # a copy, polished in place
        _kernels.polish_many(rot.reshape(-1, 3, 3), _lane_joints(rot))
        return Pose(self.root.copy(), rot, copy=False)

    def exact_angles(self) -> np.ndarray:
        """Each joint's rotation angle (radians, [0, π]) of :meth:`exact_rotations`, shape (m,) or (N, m).

        Equal to ``rotation.angle_of(self.exact_rotations().rotations)`` bit for bit, in one
        pass that keeps no matrices (what angle curves of a whole take need: the take view,
        ``puppet plot``).
        """
        from . import _kernels

        rot = np.ascontiguousarray(self.rotations, dtype=np.float64)
        if not rot.flags.writeable:  # one compiled signature: the kernel's matrices are writable (not written)
            rot = rot.copy()
        flat = rot.reshape(-1, 3, 3)
        cos = np.empty(flat.shape[0])
        _kernels.polish_many(flat, _lane_joints(rot), cos, keep=False)
        angles: np.ndarray = np.arccos(cos, out=cos)  # angle_of's last step (numpy's arccos, as there)
        return angles.reshape(rot.shape[:-2])

    def __repr__(self) -> str:
        shape = f"batch of {len(self)}" if self.batched else f"{self.rotations.shape[0]} joints"
        return f"Pose({shape}, root={np.array2string(self.root, precision=3)})"

    def allclose(self, other: Pose, atol: float = 1e-9) -> bool:
        return bool(
            np.allclose(self.root, other.root, atol=atol, rtol=0)
            and np.allclose(self.rotations, other.rotations, atol=atol, rtol=0)
        )


def _lane_joints(rotations: np.ndarray) -> int:
    """How :func:`puppet.engine._kernels.polish_many` should share its lanes for ``rotations``.

    A batch (N, m, 3, 3): the same joint of consecutive poses (close matrices, nearly the
    same number of steps). One pose (m, 3, 3): its m joints side by side, not each joint
    alone in lanes that repeat it. Every matrix is polished alone either way, so the
    result is the same bit for bit; one pose is then about 8 times less work.
    """
    return rotations.shape[-3] if rotations.ndim == 4 else 1
