"""A rig: a skeleton, its spatial keys, and the settings that turn a handle into a pose.

A key binds a pose to a handle position (paper §3: pressing *set* puts a yellow ball
at the pink handle). :meth:`Rig.pose_at` interpolates the keys' root translations and
the 9 entries of every joint's rotation matrix with the RBF of :mod:`puppet.engine.rbf`,
then orthonormalizes each joint (:mod:`puppet.engine.rotation`), and, when an IK effector is
set (paper §3.1), pulls it onto the handle starting from that pose.

A rig may drive only some joints (its **mask**, :meth:`Rig.set_mask`): it then
interpolates only those joints' channels and leaves the others at rest — how a layer
of :mod:`puppet.layers` evaluates only what it owns.

Rig files are versioned JSON (``"format": "puppet-rig", "version": 1``), data only;
a rig with layers is version 2 (:mod:`puppet.layers`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, cast

import numpy as np
from numpy.typing import ArrayLike

from ..errors import FileFormatError
from ..jsonfile import read_json
from ..schema import (
    MAX_METRES,
    AnyOf,
    Const,
    Field,
    Free,
    List,
    Map,
    Matrix,
    Nullable,
    Number,
    Object,
    String,
    Vector,
    check,
    show,
)
from . import _kernels, rbf
from .rotation import METHODS, _method_code
from .scratch import fits
from .skeleton import Pose, Skeleton

#: Keys closer than this (metres) are the same key: setting one replaces the other.
SAME_KEY_DISTANCE = 1e-6
#: How far from a rotation a key's matrix may be (|det − 1| and max |RᵀR − I|).
ROTATION_TOLERANCE = 1e-2

FORMAT = "puppet-rig"
VERSION = 1
#: Key positions and roots are within ±this many metres: far beyond any capture volume,
#: near enough that squared distances, the RBF solve and IK stay finite and fast.
MAX_POSITION = MAX_METRES
#: Largest smoothing λ (the RBF system stays well scaled).
MAX_SMOOTHING = 1e6

#: A rig's reference to a character file: ``{"file": PATH, "options": "skin=1", "sha256": HEX}``.
CHARACTER_REF_SCHEMA = Object({
    "file": Field(String(nonempty=True), required=True),
    "options": String(max_len=1000),
    "sha256": Nullable(String(max_len=128)),
}, expected="a character file reference")

#: A ``puppet-rig`` file: the one check of its every field (see :mod:`puppet.schema`).
RIG_SCHEMA = Object({
    "format": Field(Const(FORMAT), required=True),
    "version": Field(Const(VERSION), required=True),
    "name": String(max_len=200),
    # An embedded character is checked by CHARACTER_SCHEMA, a character file reference by
    # CHARACTER_REF_SCHEMA (Rig.from_dict tells them apart by "file").
    "character": Field(AnyOf((str, String(nonempty=True, max_len=200)), (dict, Free(depth=12, kind=dict)),
                             expected="a built-in character name, an embedded character or a character file"),
                       required=True),
    "settings": Nullable(Object({
        "kernel": String(choices=tuple(rbf.KERNELS)),
        "orthonormalize": String(choices=METHODS),
        "smoothing": Number(ge=0, le=MAX_SMOOTHING),
    })),
    "ik": Nullable(Object({
        "effector": Field(String(nonempty=True, max_len=200), required=True),
        "chain": Nullable(List(String(nonempty=True, max_len=200), max_len=10_000)),
    })),
    # The joints the keys drive (the others stay at rest); checked against the skeleton by set_mask.
    "mask": Nullable(List(String(nonempty=True, max_len=200), max_len=10_000)),
    "keys": List(Object({
        "position": Field(Vector(3, MAX_POSITION), required=True),
        "root": Vector(3, MAX_POSITION),
        "rotations": Map(Matrix(3, 3, bound=2.0)),
    }), max_len=100_000),
}, expected="a rig object")


def key_label(i: int) -> str:
    """How key ``i`` is named to people: ``"key 3"`` is ``rig.keys[3]``.

    Keys are numbered from 0 everywhere — ``puppet rig info``, the plot, the viewer's
    key list, messages, and the ``index`` of a take's key events — as in rig files
    (``keys[3]`` in an error) and in Python.
    """
    return f"key {int(i)}"


@dataclass(frozen=True)
class Key:
    """A key pose bound to a handle position (metres)."""

    position: np.ndarray  # (3,)
    pose: Pose


@dataclass(frozen=True)
class IKSetting:
    """IK is on: the origin of ``effector`` is pulled onto the handle by bending ``chain``."""

    effector: str
    chain: tuple[str, ...]


class RigChange:
    """One change made to a rig, as its listeners hear it (:meth:`Rig.add_listener`).

    One subclass per kind, each with the fields that kind carries; ``kind`` is one of
    the take's rig events (:data:`puppet.takes.format.RIG_EVENTS`), so a recorder
    writes it as it is and a take replays it exactly:

    - :class:`KeySet` ``"key_set"``: key ``index`` now binds ``pose`` to ``position``
      (a new key, or a key's pose replaced; :meth:`Rig.set_key` with ``position``
      finds it again);
    - :class:`KeyRemoved` ``"key_removed"``: key ``index`` is gone (later keys move down one);
    - :class:`KeyMoved` ``"key_moved"``: key ``index`` is now at ``position``;
    - :class:`SettingsChanged` ``"settings"``: ``settings`` holds the settings that
      changed (``kernel``, ``orthonormalize``, ``smoothing``) and their new values.

    What a kind does not carry reads as None here (``index`` of a settings change,
    ``position`` of a removal...). A plain base class: each subclass is a frozen
    dataclass of its own fields.
    """

    kind: ClassVar[str]
    index: int | None
    position: np.ndarray | None = None
    pose: Pose | None = None
    settings: dict[str, Any] | None = None


@dataclass(frozen=True)
class KeySet(RigChange):
    kind: ClassVar[str] = "key_set"
    index: int
    position: np.ndarray  # (3,) metres
    pose: Pose


@dataclass(frozen=True)
class KeyRemoved(RigChange):
    kind: ClassVar[str] = "key_removed"
    index: int


@dataclass(frozen=True)
class KeyMoved(RigChange):
    kind: ClassVar[str] = "key_moved"
    index: int
    position: np.ndarray  # (3,) metres


@dataclass(frozen=True)
class SettingsChanged(RigChange):
    kind: ClassVar[str] = "settings"
    settings: dict[str, Any] = field(default_factory=dict)
    index: None = None


#: What :meth:`Rig.add_listener` takes: called with each :class:`RigChange`.
RigListener = Callable[[RigChange], object]


def _pose_raw(root: np.ndarray, rotations: np.ndarray) -> Pose:
    # Kernel outputs are fresh, correctly shaped float64 arrays: skip the copying checks.
    pose = Pose.__new__(Pose)
    pose.root = root
    pose.rotations = rotations
    return pose


class Rig:
    """Spatial keyframes of one skeleton.

    Parameters
    ----------
    skeleton : Skeleton
    kernel : {"linear", "cubic"}
        φ(r) = r (the paper's default) or r³ (smoother, moves more away from keys).
    orthonormalize : {"paper", "polar", "none"}
        See :func:`puppet.engine.rotation.orthonormalize`.
    smoothing : float
        Regularization λ ≥ 0; 0 interpolates the keys exactly.
    """

    def __init__(self, skeleton: Skeleton, kernel: str = "linear", orthonormalize: str = "paper",
                 smoothing: float = 0.0, name: str = ""):
        if not isinstance(skeleton, Skeleton):
            raise TypeError("Rig: skeleton must be a puppet.Skeleton")
        self.skeleton = skeleton
        self.name = name
        self._listeners: list[RigListener] = []
        self.revision = 0  # +1 at every change (the kernels' packed arrays follow it)
        self._kernel = "linear"
        self._method = "paper"
        self._smoothing = 0.0
        self.kernel = kernel
        self.orthonormalize = orthonormalize
        self.smoothing = smoothing
        self._positions = np.zeros((0, 3))
        self._poses: list[Pose] = []
        self._ik: IKSetting | None = None
        self._ik_index: tuple[int, np.ndarray] | None = None
        self._model: rbf.RBFModel | None = None
        self._unit_model: rbf.RBFModel | None = None
        self._unconverged: tuple[str, ...] = ()
        self._pack: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0, dtype=np.int64))
        self._pack_revision = -1  # the pack is current when this equals self.revision
        #: What a single query needs, set with the pack (one tuple, so a query reads a
        #: consistent set while another thread repacks): see :meth:`_query_now`.
        self._query: _Query = (-1, np.empty(0), _kernels.pose_one, _kernels.world_one, 0, (0, 4, 4), True)
        self._rest = skeleton.rest_pose()
        self._mask: np.ndarray | None = None  # joint indices driven, None = every joint

    # -- settings ----------------------------------------------------------------
    @property
    def kernel(self) -> str:
        return self._kernel

    @kernel.setter
    def kernel(self, value: str) -> None:
        rbf.kernel_code(value)
        old, self._kernel = self._kernel, value
        self._changed()
        self._setting_changed("kernel", old, value)

    @property
    def orthonormalize(self) -> str:
        return self._method

    @orthonormalize.setter
    def orthonormalize(self, value: str) -> None:
        _method_code(value)
        old, self._method = self._method, value
        self._changed(refit=False)
        self._setting_changed("orthonormalize", old, value)

    @property
    def smoothing(self) -> float:
        return self._smoothing

    @smoothing.setter
    def smoothing(self, value: float) -> None:
        value = float(value)
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"smoothing: must be a finite number ≥ 0, got {value!r}")
        old, self._smoothing = self._smoothing, value
        self._changed()
        self._setting_changed("smoothing", old, value)

    @property
    def settings(self) -> dict[str, Any]:
        return {"kernel": self._kernel, "orthonormalize": self._method, "smoothing": self._smoothing}

    @property
    def character(self) -> str | None:
        """The built-in character's name if the skeleton is one, else None."""
        from . import characters

        name = self.skeleton.name
        if name in characters.names() and characters.load(name).to_dict() == self.skeleton.to_dict():
            return name
        return None

    # -- mask ------------------------------------------------------------------------
    @property
    def mask(self) -> tuple[str, ...]:
        """The joints this rig's keys drive, in skeleton order (every joint unless set)."""
        sk = self.skeleton
        if self._mask is None:
            return tuple(sk.joints)
        return tuple(sk.joints[j] for j in self._mask)

    @property
    def mask_indices(self) -> np.ndarray:
        """:attr:`mask` as joint indices (k,), ascending."""
        return np.arange(len(self.skeleton)) if self._mask is None else self._mask.copy()

    @property
    def mask_index(self) -> np.ndarray | None:
        """:attr:`mask_indices` without a copy (read-only), or None when every joint is masked."""
        return self._mask

    @property
    def masks_all(self) -> bool:
        return self._mask is None

    def set_mask(self, joints: Sequence[str] | None) -> None:
        """Drive only ``joints`` (names; None = every joint); the others stay at rest.

        Keys keep every joint's rotation; only the masked joints are interpolated.
        A name that is not a joint raises ValueError naming it.
        """
        if joints is None:
            idx = None
        else:
            sk = self.skeleton
            names = list(joints)
            for name in names:
                if not isinstance(name, str) or name not in sk.joints:
                    raise ValueError(f"mask: {name!r} is not a joint of {sk.name or 'the skeleton'} "
                                     f"(joints: {', '.join(sk.joints)})")
            idx = np.array(sorted({sk.index(n) for n in names}), dtype=np.int64)
            if idx.size == len(sk):
                idx = None
            else:
                idx.flags.writeable = False
        self._mask = idx
        self._changed()

    def _changed(self, refit: bool = True) -> None:
        if refit:
            self._model = None
            self._unit_model = None
        self.revision += 1

    # -- change events ---------------------------------------------------------------
    def add_listener(self, listener: RigListener) -> None:
        """Call ``listener(change)`` with a :class:`RigChange` after every key or setting change.

        Listeners run on the thread that changed the rig, after the change is made.
        Copies (:meth:`copy`) start without listeners. IK changes are not events
        (takes do not record them).
        """
        self._listeners.append(listener)

    def remove_listener(self, listener: RigListener) -> None:
        """Stop calling ``listener`` (no error if it was not added)."""
        if listener in self._listeners:
            self._listeners.remove(listener)

    def _emit(self, change: RigChange) -> None:
        for listener in tuple(self._listeners):
            listener(change)

    def _setting_changed(self, name: str, old: object, new: object) -> None:
        if old != new:
            self._emit(SettingsChanged(settings={name: new}))

    # -- keys ----------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._poses)

    def __repr__(self) -> str:
        return f"Rig({self.skeleton.name or 'skeleton'!r}, {len(self)} keys, kernel={self._kernel!r})"

    @property
    def keys(self) -> list[Key]:
        return [Key(p.copy(), pose.copy()) for p, pose in zip(self._positions, self._poses)]

    def set_key(self, position: ArrayLike, pose: Pose, index: int | None = None) -> int:
        """Bind ``pose`` to ``position``; returns the key's index.

        A key already within 1e-6 m of ``position`` gets the new pose instead (so the
        system never becomes singular) and keeps its place. A new key goes to the end
        of the key list, or before key ``index`` (0 … ``len(rig)``) if given.
        """
        x = self._check_key_position(position)
        pose = self._check_pose(pose, "pose")
        i = self._find(x)
        if i is None:
            n = len(self._poses)
            i = n if index is None else int(index)
            if not 0 <= i <= n:
                raise IndexError(f"set_key: index {index!r} out of range for a new key among {n}")
            self._positions = np.insert(self._positions, i, x, axis=0)
            self._poses.insert(i, pose)
        else:
            self._poses[i] = pose
        self._changed()
        self._emit(KeySet(i, x.copy(), pose.copy()))
        return i

    def remove_key(self, i: int) -> None:
        i = self._check_index(i)
        self._positions = np.delete(self._positions, i, axis=0)
        del self._poses[i]
        self._changed()
        self._emit(KeyRemoved(i))

    def move_key(self, i: int, position: ArrayLike) -> None:
        """Move key ``i``; moving it onto another key is refused (ValueError)."""
        i = self._check_index(i)
        x = self._check_key_position(position)
        j = self._find(x)
        if j is not None and j != i:
            raise ValueError(f"move_key: position is within {SAME_KEY_DISTANCE} m of key {j}; remove one first")
        self._positions = self._positions.copy()
        self._positions[i] = x
        self._changed()
        self._emit(KeyMoved(i, x.copy()))

    def set_key_pose(self, i: int, pose: Pose) -> None:
        """Replace the pose of key ``i``, keeping its position."""
        i = self._check_index(i)
        self._poses[i] = self._check_pose(pose, "pose")
        self._changed()
        self._emit(KeySet(i, self._positions[i].copy(), self._poses[i].copy()))

    def clear(self) -> None:
        """Remove every key (heard as ``key_removed`` from the last key to the first)."""
        n = len(self._poses)
        self._positions = np.zeros((0, 3))
        self._poses = []
        self._changed()
        for i in range(n - 1, -1, -1):
            self._emit(KeyRemoved(i))

    def nearest_key(self, position: ArrayLike) -> int | None:
        if not self._poses:
            return None
        x = self._check_position(position)
        return int(np.argmin(np.linalg.norm(self._positions - x, axis=1)))

    def _find(self, x: np.ndarray) -> int | None:
        if not self._poses:
            return None
        d = np.linalg.norm(self._positions - x, axis=1)
        j = int(np.argmin(d))
        return j if d[j] <= SAME_KEY_DISTANCE else None

    def _check_index(self, i: object) -> int:
        n = len(self._poses)
        if not isinstance(i, (int, np.integer)) or not -n <= i < n:
            raise IndexError(f"key index {i!r} out of range for {n} keys")
        return int(i) % n

    # -- IK (paper §3.1) -----------------------------------------------------------
    @property
    def ik(self) -> IKSetting | None:
        return self._ik

    def set_ik(self, effector: str | None, chain: Sequence[str] | None = None) -> None:
        """Pull joint ``effector``'s origin onto the handle, bending only ``chain``.

        ``chain`` lists the joint names IK may rotate (default: up from the effector to
        the nearest branch point). ``set_ik(None)`` turns IK off.
        """
        if effector is None:
            self._ik = None
            self._ik_index = None
            self._changed(refit=False)
            return
        from . import ik

        sk = self.skeleton
        if effector not in sk.joints:
            raise ValueError(f"set_ik: effector {effector!r} is not a joint of {sk.name or 'the skeleton'}")
        e = sk.index(effector)
        if chain is None:
            idx = np.asarray(ik.default_chain(sk, e), dtype=np.int64)
        else:
            names = list(chain)
            for name in names:
                if name not in sk.joints:
                    raise ValueError(f"set_ik: chain joint {name!r} is not a joint of {sk.name or 'the skeleton'}")
            idx = ik.validate_chain(sk, e, [sk.index(n) for n in names])
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        self._ik = IKSetting(effector, tuple(sk.joints[j] for j in idx))
        self._ik_index = (e, idx)
        self._changed(refit=False)

    # -- evaluation ----------------------------------------------------------------------
    def _fitted(self) -> rbf.RBFModel:
        if self._model is None:
            idx = self._mask
            n = len(self._poses)
            m = len(self.skeleton) if idx is None else idx.size
            values = np.empty((n, 3 + 9 * m))
            for i, pose in enumerate(self._poses):
                values[i, :3] = pose.root
                values[i, 3:] = (pose.rotations if idx is None else pose.rotations[idx]).reshape(-1)
            rest_rot = self._rest.rotations if idx is None else self._rest.rotations[idx]
            rest = np.concatenate([self._rest.root, rest_rot.reshape(-1)])
            self._model = rbf.fit(self._positions, values, self._kernel, self._smoothing, constant=rest)
        return self._model

    def refit(self) -> None:
        """Solve the RBF system now (it is otherwise solved on the next evaluation)."""
        self._model = None
        self._fitted()

    @property
    def unconverged(self) -> tuple[str, ...]:
        """Joints whose orthonormalization did not converge at the last evaluation.

        The paper's advice: the key set cannot give a natural result there; show the
        distorted pose and fix the keys.
        """
        return self._unconverged

    def _packed(self) -> tuple[np.ndarray, np.ndarray]:
        """(floats, ints) for the kernels, rebuilt when the rig changes."""
        if self._pack_revision != self.revision:
            model = self._fitted()
            sk = self.skeleton
            # A masked rig packs only its joints (their parents/offsets are then unused:
            # world transforms of a masked rig go through the full pose).
            idx = np.arange(len(sk)) if self._mask is None else self._mask
            m = idx.size
            ints = np.concatenate([
                [model.centers.shape[0], model.dirs.shape[0], model.coef.shape[1], m, model.kernel,
                 _method_code(self._method)],
                sk.parents[idx],
                np.ones(m),  # convergence flags of the last single-pose call
            ]).astype(np.int64)
            floats = np.concatenate([model.mu, model.centers.ravel(), model.dirs.ravel(), model.coef.ravel(),
                                     sk.offsets[idx].ravel()])
            buffer = _kernels.pack_model(ints, floats)
            self._pack = _kernels.model_parts(buffer)
            self._query = (self.revision, buffer, self._compiled(2, "pose_one"), self._compiled(3, "world_one"),
                           3 + 9 * m, (len(sk), 4, 4), self._ik_index is not None or self._mask is not None)
            self._pack_revision = self.revision
        return self._pack

    def _compiled(self, slot: int, name: str) -> Callable[..., int]:
        """``_kernels.direct(name)`` for slot ``slot`` of the query tuple, or, until some rig
        has called it, a stand-in that loads it at its first call and puts it in the slot.

        Loading one compiled single query from the JIT cache takes ~10 ms of a fresh
        process; a process that only asks ``world_at`` (a live loop, the start-up
        benchmark) then never loads ``pose_one``, nor one that only asks ``pose_at``
        ``world_one``.
        """
        fn = _kernels.loaded(name)
        if fn is not None:
            return fn

        def load_and_call(x: np.ndarray, buf: np.ndarray, out: np.ndarray) -> int:
            compiled = _kernels.direct(name)
            q = self._query
            if q[slot] is load_and_call:  # not repacked meanwhile: later calls skip this step
                self._query = cast(_Query, (*q[:slot], compiled, *q[slot + 1:]))
            return compiled(x, buf, out)

        return load_and_call

    def _query_now(self) -> _Query:
        """(revision, model buffer, compiled pose_one, compiled world_one, pose channels,
        world shape, whether world_at goes through pose_at), current."""
        self._packed()
        return self._query

    def _report(self, bad: int, ok: np.ndarray) -> None:
        """Remember which joints did not converge: ``ok`` is (m,) or (N, m) flags."""
        if bad == 0:
            self._unconverged = ()
        else:
            good = ok if ok.ndim == 1 else ok.all(axis=0)
            idx = self.mask_indices
            self._unconverged = tuple(self.skeleton.joints[idx[j]] for j in np.flatnonzero(~good))

    def _single_status(self, bad: int, ints: np.ndarray, position: ArrayLike) -> None:
        """Act on a single-pose kernel's result: −2 = not 3 long, −1 = non-finite, > 0 = unconverged joints."""
        if not bad:
            self._unconverged = ()
        elif bad == -2:
            _vec3(position)  # raises the error naming the shape
            raise AssertionError("unreachable: the kernel saw a wrong shape that _vec3 accepts")
        elif bad < 0:
            raise ValueError(f"position: must be finite, got {np.asarray(position).tolist()}")
        else:
            self._report(bad, _kernels.flags(ints))

    def _single(self, q: _Query, fn: Callable[..., int], position: ArrayLike, out: np.ndarray) -> None:
        """``out`` at handle ``position`` by ``fn``, ``q``'s compiled ``pose_one`` or ``world_one``.

        A float64 vector goes to the compiled kernel as it is (the kernel checks its
        length and finiteness), anything else through :func:`_vec3` first.
        """
        x = position if type(position) is np.ndarray and position.dtype is _F64 and position.ndim == 1 \
            else _vec3(position)
        bad = fn(x, q[1], out)
        if bad:
            self._single_status(bad, _kernels.model_parts(q[1])[1], position)
        else:
            self._unconverged = ()

    def masked_at(self, position: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The masked joints only: (root (3,), rotations (k, 3, 3)) at handle ``position``.

        Row ``i`` of the rotations belongs to joint ``mask_indices[i]``. This is what a
        layer composes (no full pose is built). With IK, the IK-solved pose's rows.
        """
        if self._ik_index is not None:
            pose = self.pose_at(_vec3(position))
            idx = self._mask
            return pose.root, (pose.rotations if idx is None else pose.rotations[idx])
        q = self._query
        if q[0] != self.revision:
            q = self._query_now()
        buf = np.empty(q[4])
        self._single(q, q[2], position, buf)
        return buf[:3], buf[3:].reshape(-1, 3, 3)

    def pose_at(self, position: ArrayLike) -> Pose:
        """The pose at handle ``position`` (3,), metres (joints outside the mask at rest)."""
        q = self._query
        if q[0] != self.revision:
            q = self._query_now()
        buf = np.empty(q[4])
        self._single(q, q[2], position, buf)
        if self._mask is None:
            pose = _pose_raw(buf[:3], buf[3:].reshape(-1, 3, 3))
        else:
            rot = self._rest.rotations.copy()
            rot[self._mask] = buf[3:].reshape(-1, 3, 3)
            pose = _pose_raw(buf[:3], rot)
        if self._ik_index is not None:
            # IK from true rotations: the effector then sits on the target in the pose every
            # display and export shows (Pose.exact_rotations), not only in the paper's matrices.
            pose = self._solve_ik(pose.exact_rotations(), _vec3(position))
        return pose

    def poses_at(self, positions: ArrayLike, out: Pose | None = None) -> Pose:
        """Batched :meth:`pose_at`: positions (N, 3) → a Pose with root (N, 3), rotations (N, m, 3, 3).

        ``out``, a batch Pose of N poses of this skeleton whose arrays are writeable
        C-contiguous float64, if given, is filled and returned: re-evaluating a whole take
        after every key edit then allocates (and page-faults) no take-sized array.
        """
        xs = self._check_positions(positions)
        n = xs.shape[0]
        if out is not None:
            self._check_out(out.root, out.rotations, n, len(self.skeleton))
        direct = out is not None and self._mask is None and self._ik_index is None
        _, root, rot = self._kernel_poses(xs, (out.root, out.rotations) if direct and out is not None else None)
        if self._mask is not None:
            if out is None:
                full = np.broadcast_to(self._rest.rotations, (n, *self._rest.rotations.shape)).copy()
            else:
                full = out.rotations
                full[...] = self._rest.rotations
            full[:, self._mask] = rot
            rot = full
        pose = _pose_raw(root, rot)
        if self._ik_index is not None:
            from . import ik

            e, chain = self._ik_index
            pose = ik.solve_batch(self.skeleton, pose.exact_rotations(), e, chain, xs)
        if out is None:
            return pose
        if pose.root is not out.root:
            out.root[...] = pose.root
        if pose.rotations is not out.rotations:
            out.rotations[...] = pose.rotations
        return out

    def masked_poses_at(self, positions: ArrayLike,
                        out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Batched :meth:`masked_at`: positions (N, 3) → (root (N, 3), rotations (N, k, 3, 3)).

        Row ``i`` of the rotations belongs to joint ``mask_indices[i]``; no full pose is
        built (what a layer of a long take composes). With IK, the IK-solved poses' rows.
        ``out``: (root, rotations) of those shapes, writeable C-contiguous float64, filled
        and returned (a layer of a take re-evaluated after every edit allocates nothing).
        """
        if self._ik_index is not None:
            if out is not None:
                self._check_out(*out, len(self._check_positions(positions)), len(self.mask_indices))
            pose = self.poses_at(positions)
            root, rot = pose.root, (pose.rotations if self._mask is None else pose.rotations[:, self._mask])
            if out is None:
                return root, rot
            out[0][...], out[1][...] = root, rot
            return out
        _, root, rot = self._kernel_poses(positions, out)
        return root, rot

    def _kernel_poses(self, positions: ArrayLike, out: tuple[np.ndarray, np.ndarray] | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xs (N, 3), root (N, 3), rotations (N, k, 3, 3)) as the kernel gives them: the masked joints only, no IK.

        ``out``: (root, rotations) to write them into (checked here).
        """
        xs = self._check_positions(positions)
        floats, ints = self._packed()
        n, k = xs.shape[0], int(ints[3])
        if out is None:
            root = np.empty((n, 3))
            rot = np.empty((n, k, 3, 3))
        else:
            root, rot = out
            self._check_out(root, rot, n, k)
        ok = np.empty((n, k), dtype=np.bool_)
        self._report(_kernels.poses_many(xs, floats, ints, root, rot, ok), ok)
        return xs, root, rot

    @staticmethod
    def _check_out(root: object, rot: object, n: int, k: int) -> None:
        """One line naming ``out`` unless root is (n, 3) and rot (n, k, 3, 3), writeable C-contiguous float64."""
        for a, shape in ((root, (n, 3)), (rot, (n, k, 3, 3))):
            if not fits(a, shape):
                raise ValueError(f"out: must be writeable C-contiguous float64 arrays of shapes {(n, 3)} "
                                 f"and {(n, k, 3, 3)}")

    def world_at(self, position: ArrayLike, out: np.ndarray | None = None) -> np.ndarray:
        """World transforms (m, 4, 4) of every joint at handle ``position``.

        ``out``, a writeable C-contiguous float64 array (m, 4, 4), if given, is filled and
        returned (a live loop then allocates nothing per frame); otherwise a new array is.
        """
        # The path of every live frame: as few Python steps as it can (_single's body
        # written out; the kernel checks the handle's length and finiteness and out's
        # shape and layout).
        q = self._query
        if q[0] != self.revision:
            q = self._query_now()
        if out is None:
            out = np.empty(q[5])
        elif not (type(out) is np.ndarray and out.dtype is _F64 and out.ndim == 3 and out.flags.writeable):
            self._bad_out(out, q[5])
        if q[6]:  # IK or a mask: through the full pose
            world = self.skeleton.world(self.pose_at(position))
            if out.shape != world.shape or not out.flags.c_contiguous:
                self._bad_out(out, q[5])
            out[...] = world
            return out
        x = position if type(position) is np.ndarray and position.dtype is _F64 and position.ndim == 1 \
            else _vec3(position)
        bad = q[3](x, q[1], out)
        if bad:
            if bad == -3:
                self._bad_out(out, q[5])
            self._single_status(bad, _kernels.model_parts(q[1])[1], position)
        else:
            self._unconverged = ()
        return out

    @staticmethod
    def _bad_out(out: object, shape: tuple[int, ...]) -> None:
        raise ValueError(f"out: must be a writeable C-contiguous float64 array of shape {shape}")

    def worlds_at(self, positions: ArrayLike, out: np.ndarray | None = None) -> np.ndarray:
        """Batched :meth:`world_at`: (N, 3) → (N, m, 4, 4).

        ``out`` (N, m, 4, 4) float64 C-contiguous, if given, is filled and returned, so
        re-evaluating a whole take after a key edit allocates nothing.
        """
        xs = self._check_positions(positions)
        n, m = xs.shape[0], len(self.skeleton)
        if self._ik_index is not None or self._mask is not None:
            world = self.skeleton.world(self.poses_at(xs))
            if out is None:
                return world
            out[...] = world
            return out
        if out is None:
            out = np.empty((n, m, 4, 4))
        elif out.shape != (n, m, 4, 4) or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"out: must be a C-contiguous float64 array of shape {(n, m, 4, 4)}")
        floats, ints = self._packed()
        ok = np.empty((n, m), dtype=np.bool_)
        self._report(_kernels.worlds_many(xs, floats, ints, out, ok), ok)
        return out

    def channels_at(self, positions: ArrayLike) -> np.ndarray:
        """Raw interpolated channels before orthonormalization, (N, 3 + 9m) (or (3 + 9m,)).

        Layout: root translation, then each masked joint's rotation matrix row-major
        (every joint unless :meth:`set_mask` was called).
        """
        arr = np.asarray(positions, dtype=np.float64)
        if arr.shape == (3,):
            return self._fitted()(self._check_position(arr))
        return self._fitted()(self._check_positions(arr))

    def weights_at(self, position: ArrayLike) -> np.ndarray:
        """Each key's influence at ``position``, shape (n,), summing to 1 (may be < 0)."""
        x = self._check_position(position)
        if self._unit_model is None:
            model = self._fitted()
            n = len(self._poses)
            if n == 0:
                return np.zeros(0)
            if self._smoothing == 0 and n == 1:
                return np.ones(1)
            eye = np.eye(n)
            self._unit_model = rbf.fit(model.centers, eye, self._kernel, self._smoothing)
        return self._unit_model(x)

    def _solve_ik(self, pose: Pose, target: np.ndarray) -> Pose:
        from . import ik

        assert self._ik_index is not None, "IK is off"  # only called while IK is on
        e, chain = self._ik_index
        return ik.solve(self.skeleton, pose, e, chain, target)

    # -- validation ----------------------------------------------------------------------
    @staticmethod
    def _check_position(position: ArrayLike) -> np.ndarray:
        """:func:`_vec3` plus the finiteness check the kernels otherwise do themselves."""
        x = _vec3(position)
        a, b, c = x.tolist()  # three floats: math.isfinite is cheaper than a ufunc on a live loop's path
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            raise ValueError(f"position: must be finite, got {x.tolist()}")
        return x

    @staticmethod
    def _check_key_position(position: ArrayLike) -> np.ndarray:
        """A key's position: finite and within ±:data:`MAX_POSITION` metres."""
        x = Rig._check_position(position)
        if np.abs(x).max() > MAX_POSITION:
            raise ValueError(f"position: must be within ±{MAX_POSITION:g} m on every axis, got {x.tolist()}")
        return x

    @staticmethod
    def _check_positions(positions: ArrayLike) -> np.ndarray:
        try:
            xs = np.asarray(positions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("positions: must be an (N, 3) array of numbers") from None
        if xs.ndim != 2 or xs.shape[1] != 3:
            raise ValueError(f"positions: must have shape (N, 3), got {xs.shape}")
        if not np.isfinite(xs).all():
            bad = int(np.flatnonzero(~np.isfinite(xs).all(axis=1))[0])
            raise ValueError(f"positions: row {bad} is not finite")
        return np.ascontiguousarray(xs)

    def _check_pose(self, pose: object, name: str) -> Pose:
        if not isinstance(pose, Pose):
            raise ValueError(f"{name}: must be a puppet.Pose")
        m = len(self.skeleton)
        if pose.batched:
            raise ValueError(f"{name}: must be a single pose, not a batch")
        if pose.rotations.shape != (m, 3, 3):
            raise ValueError(f"{name}: rotations must have shape ({m}, 3, 3), got {pose.rotations.shape}")
        if not (np.isfinite(pose.root).all() and np.isfinite(pose.rotations).all()):
            raise ValueError(f"{name}: must be finite")
        if np.abs(pose.root).max() > MAX_POSITION:
            raise ValueError(f"{name}: root must be within ±{MAX_POSITION:g} m on every axis, got {pose.root.tolist()}")
        problem = _rotation_problems(pose.rotations)
        if problem is not None:
            j, text = problem
            raise ValueError(f"{name}.rotations[{j}] ({self.skeleton.joints[j]}): {text}")
        return pose.copy()

    # -- files -----------------------------------------------------------------------------
    def to_dict(self, base: str | os.PathLike[str] | None = None) -> dict[str, Any]:
        """The rig file contents.

        An imported character is named by its file: relative to folder ``base`` (the
        rig file's, when saving) or absolute, with its content hash and import options.
        """
        character = self.character
        data: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if self.name:
            data["name"] = self.name
        src = self.skeleton.source
        if src is not None:
            path = Path(src.path)
            if base is not None:
                try:
                    path = Path(os.path.relpath(path, Path(base).resolve()))
                except ValueError:  # another drive (Windows)
                    pass
            data["character"] = {"file": path.as_posix(), "sha256": src.sha256,
                                 **({"options": src.options} if src.options else {})}
        else:
            data["character"] = character if character is not None else self.skeleton.to_dict()
        data["settings"] = self.settings
        data["ik"] = None if self._ik is None else {"effector": self._ik.effector, "chain": list(self._ik.chain)}
        if self._mask is not None:
            data["mask"] = list(self.mask)
        data["keys"] = [
            {
                "position": [float(v) for v in p],
                "root": [float(v) for v in pose.root],
                "rotations": {
                    j: [[float(v) for v in row] for row in r]
                    for j, r in zip(self.skeleton.joints, pose.rotations)
                },
            }
            for p, pose in zip(self._positions, self._poses)
        ]
        return data

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the rig file atomically (a crash mid-save leaves the old file intact)."""
        from .. import atomic

        atomic.write_text(path, json.dumps(self.to_dict(base=Path(path).parent), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Rig:
        """Read a rig file; a malformed one raises FileFormatError naming file and field."""
        data = read_json(path)
        return cls.from_dict(data, source=path)

    @classmethod
    def from_dict(cls, data: Any, source: object = "<rig>", skeleton: Skeleton | None = None) -> Rig:
        """A rig from file contents; ``skeleton`` (already loaded) skips reading the character."""
        from . import characters

        if not isinstance(data, dict) or data.get("format") != FORMAT:
            found = data.get("format") if isinstance(data, dict) else None
            raise FileFormatError(source, f"not a puppet rig (format is {show(found)}, expected {show(FORMAT)})",
                                  "format")
        if data.get("version") == 2 and "layers" in data:
            raise FileFormatError(source, "this rig has layers: open it with puppet.layers.LayeredRig.load "
                                  "(or a command that takes RIG)", "version")
        data = check(RIG_SCHEMA, data, source)
        ch = data["character"]
        if skeleton is not None:
            pass
        elif isinstance(ch, dict) and "file" in ch:
            check(CHARACTER_REF_SCHEMA, ch, source, "character")
            skeleton = _character_file(ch, source, data.get("keys"))
        elif isinstance(ch, str):
            if ch not in characters.names():
                raise FileFormatError(source, f"unknown built-in character {ch!r} (built-in: "
                                      f"{', '.join(characters.names())})", "character")
            skeleton = characters.load(ch)
        else:
            skeleton = Skeleton.from_dict(ch, source=source, field="character")
        settings = data.get("settings") or {}
        rig = cls(skeleton, kernel=settings.get("kernel", "linear"),
                  orthonormalize=settings.get("orthonormalize", "paper"),
                  smoothing=settings.get("smoothing", 0.0), name=data.get("name", ""))
        positions: list[np.ndarray] = []
        for i, key in enumerate(data.get("keys", [])):
            where = f"keys[{i}]"
            pos = np.array(key["position"], dtype=np.float64)
            root = np.array(key.get("root", skeleton.offsets[0]), dtype=np.float64)
            mats = skeleton.rest_rotations.copy()
            named = key.get("rotations", {})
            for jname, mat in named.items():
                if jname not in skeleton.joints:
                    raise FileFormatError(source, f"unknown joint {jname!r}", f"{where}.rotations.{jname}")
                mats[skeleton.index(jname)] = mat
            if named:
                # One batched check per key (not one per joint: a rig file has ~100 matrices).
                given = list(named)
                problem = _rotation_problems(mats[[skeleton.index(n) for n in given]])
                if problem is not None:
                    raise FileFormatError(source, problem[1], f"{where}.rotations.{given[problem[0]]}")
            for k, other in enumerate(positions):
                if np.linalg.norm(other - pos) <= SAME_KEY_DISTANCE:
                    raise FileFormatError(source, f"same position as keys[{k}]; remove one", f"{where}.position")
            positions.append(pos)
            rig._positions = np.vstack([rig._positions, pos[None]])
            rig._poses.append(Pose(root, mats))
        mask = data.get("mask")
        if mask is not None:
            if not isinstance(mask, list):
                raise FileFormatError(source, "must be a list of joint names", "mask")
            try:
                rig.set_mask(mask)
            except ValueError as err:
                raise FileFormatError(source, str(err), "mask") from None
        ik_data = data.get("ik")
        if ik_data is not None:
            try:
                rig.set_ik(ik_data["effector"], ik_data.get("chain"))
            except ValueError as err:
                raise FileFormatError(source, str(err), "ik") from None
        rig._changed()
        return rig

    def copy(self) -> Rig:
        """The same keys, settings, mask and IK on the same skeleton, without listeners.

        The keys are shared, not written out and read back: a rig replaces its key arrays
        and poses at every change, never changes them in place. So a copy costs a few
        microseconds, and a thread that must not see the rig change under it (the live
        loop's reader, the viewer's take view) gets its own at every edit.
        """
        rig = Rig(self.skeleton, self._kernel, self._method, self._smoothing, self.name)
        rig._positions = self._positions
        rig._poses = list(self._poses)
        rig._ik, rig._ik_index = self._ik, self._ik_index
        rig._mask = self._mask
        rig._changed()
        return rig


def _character_file(ch: dict[str, Any], source: object, keys: Any) -> Skeleton:
    """Load the character file a rig names (relative to the rig file's folder)."""
    import sys

    from . import characters

    if not isinstance(ch.get("file"), str) or not ch["file"]:
        raise FileFormatError(source, "must be the character file's path", "character.file")
    options = ch.get("options", "")
    if not isinstance(options, str):
        raise FileFormatError(source, "must be a string like 'skin=1&scale=0.01'", "character.options")
    base = Path(source).parent if isinstance(source, (str, Path)) and not str(source).startswith("<") else Path()
    path = base / ch["file"]
    if not path.is_file():
        raise FileFormatError(source, f"character file {path} is missing (move it back or edit the path)",
                              "character.file")
    spec = f"{path}?{options}" if options else str(path)
    skeleton = characters.load(spec)
    want = ch.get("sha256")
    if want is not None and skeleton.source is not None and skeleton.source.sha256 != want:
        lost = sorted({j for key in (keys if isinstance(keys, list) else [])
                       if isinstance(key, dict) and isinstance(key.get("rotations"), dict)
                       for j in key["rotations"] if j not in skeleton.joints})
        if lost:
            raise FileFormatError(source, f"character file {path} has changed since the rig was made: "
                                  f"the keys' joints {', '.join(lost)} no longer exist", "character.file")
        print(f"{source}: character file {path} has changed since the rig was made "
              "(all the keys' joints still exist)", file=sys.stderr)
    return skeleton


_F64 = np.dtype(np.float64)
#: See :meth:`Rig._query_now`.
_Query = tuple[int, np.ndarray, Callable[..., int], Callable[..., int], int, tuple[int, int, int], bool]


def _vec3(position: ArrayLike) -> np.ndarray:
    """``position`` as a (3,) float64 array; finiteness is checked by the kernel."""
    if type(position) is np.ndarray and position.dtype == np.float64 and position.shape == (3,):
        return position if position.flags.c_contiguous else position.copy()
    try:
        x = np.asarray(position, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("position: must be 3 numbers (x, y, z in metres)") from None
    if x.shape != (3,):
        raise ValueError(f"position: must have shape (3,), got {x.shape}")
    return np.ascontiguousarray(x)


def _rotation_problems(mats: np.ndarray) -> tuple[int, str] | None:
    """(index, text) of the first matrix that is not a rotation, or None."""
    det = np.linalg.det(mats)
    gram = np.swapaxes(mats, -1, -2) @ mats
    err = np.max(np.abs(gram - np.eye(3)), axis=(-2, -1))
    bad = np.flatnonzero((np.abs(det - 1) > ROTATION_TOLERANCE) | (err > ROTATION_TOLERANCE))
    if bad.size == 0:
        return None
    j = int(bad[0])
    return j, f"not a rotation matrix (determinant {det[j]:.3g}, orthonormality error {err[j]:.3g})"


