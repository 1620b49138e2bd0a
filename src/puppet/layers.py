"""Layered rigs: several key sets on one skeleton, each driven by its own handle.

A :class:`LayeredRig` holds one or more :class:`Layer` s. Each layer is a
:class:`puppet.Rig` of its own (its keys, interpolation settings and optional IK
effector) restricted to a **joint mask** (:meth:`puppet.Rig.set_mask`: only those
joints are interpolated), plus a name, a composition mode and the handle source
that drives it (``source``, e.g. ``"station=2"`` or ``"hand=1"``; see
:data:`SOURCE_HELP`).

Composition (:meth:`LayeredRig.compose`), layers in list order, lowest first:

- **override** (the default): each joint takes its local rotation from the highest
  layer whose mask holds it; joints in no mask are at rest. The root translation
  belongs to the one override layer that masks the root (two claiming it is an
  error, :meth:`LayeredRig.check`); with none, the root is at rest.
- **additive**: the layer's keys are poses like any other, but what it contributes is
  each masked joint's rotation *relative to the rest pose*, ``D_j = rest_jᵀ · R_j``,
  composed onto what the layers below give: ``R_j ← R_j · D_j`` (and the root moves
  by ``root − rest root`` if the mask holds it). Far from its keys an additive layer
  gives rest, i.e. adds nothing.

When each is right: *override* when the layer owns its joints outright — the body
from a walking SpaceMouse layer, the right arm from a tracker (each joint has one
author). *Additive* when a second performance should ride on the first without
replacing it — e.g. a "breath" layer whose keys bend the spine 5° forward, on top of
a body layer that already bends it for a bow: override would throw the bow away,
additive gives bow + breath.

Files: a rig with one override layer that masks every joint and names no source is
written exactly as a plain rig (version 1, :meth:`puppet.Rig.to_dict`); anything else
is version 2::

    {"format": "puppet-rig", "version": 2, "name": ..., "character": ...,
     "layers": [{"name": "body", "mode": "override", "source": "station=1",
                 "mask": [joint names], "settings": {...}, "ik": null, "keys": [...]},
                ...]}

A layer may also say ``"muted": true`` and ``"color": [r, g, b]`` (0–1, its handle in the
viewer); both are written only when set, and files without them read as before.

Version-1 files load as one layer named ``main`` that masks every joint.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import atomic
from .engine import _kernels
from .engine.rig import FORMAT, Rig
from .engine.scratch import fits
from .engine.skeleton import Pose, Skeleton
from .errors import FileFormatError, PuppetError
from .jsonfile import read_json

if TYPE_CHECKING:
    from .engine.scratch import Scratch

#: The version of a rig file with layers.
LAYERS_VERSION = 2
MODES = ("override", "additive")
#: The name of the one layer a plain rig becomes.
MAIN = "main"
#: What a layer's ``source`` may say (the live session resolves it, :mod:`puppet.session.layered`).
SOURCE_HELP = ("a layer's source is empty (the first device), 'device=N' (the N-th --device, from 1), "
               "'station=S' (station S of the first device), 'device=N station=S', "
               "'hand=H' (the depth camera's hand H, 1 or 2) or 'mouse' (the viewer's mouse)")
_F64 = np.dtype(np.float64)
#: Layer colours in the viewer (RGB 0–1): a layer without a colour of its own takes the one at its
#: position; the first is the paper's pink handle, so a plain rig looks as it always did.
COLORS = ((1.0, 0.36, 0.68), (0.3, 0.7, 0.95), (0.55, 0.85, 0.35), (0.95, 0.7, 0.25), (0.7, 0.5, 0.95))


class LayerError(PuppetError, ValueError):
    """A layer setting that cannot work; the message names the layer and what to do."""


class Layer:
    """One key set of a :class:`LayeredRig`.

    Attributes
    ----------
    name : str
    rig : puppet.Rig
        Its keys, settings, IK and mask (:attr:`puppet.Rig.mask`).
    mode : {"override", "additive"}
    source : str
        Which handle drives it (see :data:`SOURCE_HELP`); ``""`` = the first device.
    muted : bool
        A muted layer contributes nothing (its joints fall to the layers below).
    color : (r, g, b) in 0–1, or None
        Its handle's colour in the viewer; None: :data:`COLORS` at its position
        (:meth:`LayeredRig.color_of`). Saved in the rig file when set.
    walk : bool
        A walking layer (paper §3.2): its handle steers a :class:`puppet.walk.Walker`
        over the ground instead of being the rig's input; its rig is a walking rig (a
        foot as IK effector, e.g. the built-in ``walk``), it owns the root (the
        character's placement) and the other layers' handles are in the character's own
        frame, so they walk along.
    """

    def __init__(self, name: str, rig: Rig, mode: str = "override", source: str = "", muted: bool = False,
                 color=None, walk: bool = False):
        self.name = str(name)
        self.source = str(source)
        self.color: tuple[float, float, float] | None = None if color is None else _color(name, color)
        self.epoch = 0  # +1 at every change of rig, mode, muted or walk (the layered pack follows it)
        self._rig = rig
        self._mode = mode
        self._muted = bool(muted)
        self._walk = bool(walk)

    def __repr__(self) -> str:
        walk = ", walking" if self._walk else ""
        return f"Layer({self.name!r}, {len(self._rig)} keys, {self._mode}{walk}, source={self.source!r})"

    @property
    def rig(self) -> Rig:
        return self._rig

    @rig.setter
    def rig(self, rig: Rig) -> None:
        self._rig = rig
        self.epoch += 1

    @property
    def mode(self) -> str:
        return self._mode

    @mode.setter
    def mode(self, mode: str) -> None:
        if mode not in MODES:
            raise LayerError(f"layer {self.name!r}: mode {mode!r} is not one of {', '.join(MODES)}")
        self._mode = mode
        self.epoch += 1

    @property
    def muted(self) -> bool:
        return self._muted

    @muted.setter
    def muted(self, value: bool) -> None:
        self._muted = bool(value)
        self.epoch += 1

    @property
    def walk(self) -> bool:
        return self._walk

    @walk.setter
    def walk(self, value: bool) -> None:
        self._walk = bool(value)
        self.epoch += 1

    @property
    def mask(self) -> tuple[str, ...]:
        return self._rig.mask

    def set_mask(self, joints) -> None:
        try:
            self._rig.set_mask(joints)
        except ValueError as err:
            raise LayerError(f"layer {self.name!r}: {err}; fix its mask") from None


def _runs(idx: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of consecutive values in ascending ``idx``: (first, last + 1, position in idx) each."""
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) != 1) + 1
    starts = np.concatenate([[0], cut])
    stops = np.concatenate([cut, [len(idx)]])
    return [(int(idx[a]), int(idx[b - 1]) + 1, int(a)) for a, b in zip(starts, stops)]


class LayeredRig:
    """Layers of key sets on one skeleton, composed into one pose.

    Parameters
    ----------
    skeleton : Skeleton
    layers : sequence of Layer, optional
        Lowest first. Their rigs must be on ``skeleton``.
    name : str
    """

    def __init__(self, skeleton: Skeleton, layers: Sequence[Layer] = (), name: str = ""):
        if not isinstance(skeleton, Skeleton):
            raise TypeError("LayeredRig: skeleton must be a puppet.Skeleton")
        self.skeleton = skeleton
        self.name = name
        self._layers: list[Layer] = []
        self._structure = 0  # +1 at every layer added, removed or soloed
        self._solo: str | None = None
        self._m = len(skeleton)
        self._rest = skeleton.rest_pose()
        self._rest_t = np.ascontiguousarray(np.swapaxes(self._rest.rotations, -1, -2))
        #: (floats, ints, one_call) of the one-call kernel for every active layer (the common case)
        self._pack: tuple[np.ndarray, np.ndarray, bool, np.ndarray] | None = None
        self._pack_sig: int | None = None  # the structure it was packed for
        self._packs: dict[frozenset[str], tuple[np.ndarray, np.ndarray, bool, np.ndarray]] = {}  # by the layers given
        for layer in layers:
            self._append(layer)

    @classmethod
    def from_rig(cls, rig: Rig, name: str = MAIN) -> LayeredRig:
        """One override layer holding ``rig`` (what a plain rig file is)."""
        return cls(rig.skeleton, [Layer(name, rig)], name=rig.name)

    # -- layers ------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._layers)

    def __repr__(self) -> str:
        names = ", ".join(f"{x.name}({len(x.rig)} keys, {x.mode})" for x in self._layers)
        return f"LayeredRig({self.skeleton.name or 'skeleton'!r}: {names})"

    @property
    def layers(self) -> tuple[Layer, ...]:
        """The layers, lowest first (change them with add_layer / remove_layer)."""
        return tuple(self._layers)

    @property
    def solo(self) -> str | None:
        """The one layer heard (by name), or None for every unmuted layer."""
        return self._solo

    @solo.setter
    def solo(self, name: str | None) -> None:
        if name is not None:
            self.layer(name)
        self._solo = name
        self._structure += 1

    @property
    def names(self) -> list[str]:
        return [x.name for x in self._layers]

    def _append(self, layer: Layer) -> None:
        if layer.rig.skeleton is not self.skeleton and layer.rig.skeleton.to_dict() != self.skeleton.to_dict():
            raise LayerError(f"layer {layer.name!r}: its rig is on another skeleton; give it this rig's skeleton")
        if layer.mode not in MODES:
            raise LayerError(f"layer {layer.name!r}: mode {layer.mode!r} is not one of {', '.join(MODES)}")
        if not layer.name or layer.name in self.names:
            raise LayerError(f"layer {layer.name!r}: every layer needs a name of its own; rename it")
        self._layers.append(layer)
        self._structure += 1

    def add_layer(self, name: str, mask=None, mode: str = "override", source: str = "", **settings) -> Layer:
        """A new empty layer on top, driving ``mask`` (joint names; None = every joint)."""
        rig = Rig(self.skeleton, **settings)
        layer = Layer(str(name), rig, mode, str(source))
        layer.set_mask(mask)
        self._append(layer)
        return layer

    def layer(self, name: str) -> Layer:
        for x in self._layers:
            if x.name == name:
                return x
        raise LayerError(f"no layer named {name!r}; layers: {', '.join(self.names)}")

    def remove_layer(self, name: str) -> None:
        self._layers.remove(self.layer(name))
        self._structure += 1
        if self._solo == name:
            self.solo = None

    def rename_layer(self, old: str, new: str) -> None:
        if new in self.names:
            raise LayerError(f"layer {new!r}: that name is taken; pick another")
        self.layer(old).name = new
        if self._solo == old:
            self._solo = new

    def color_of(self, layer: Layer) -> tuple[float, float, float]:
        """``layer``'s colour: its own, else :data:`COLORS` at its position."""
        if layer.color is not None:
            return layer.color
        return COLORS[self._layers.index(layer) % len(COLORS)]

    def free_color(self) -> tuple[float, float, float]:
        """The first colour of :data:`COLORS` no layer shows (the next one round when all are taken)."""
        taken = [self.color_of(x) for x in self._layers]
        for c in COLORS:
            if c not in taken:
                return c
        return COLORS[len(self._layers) % len(COLORS)]

    def insert_layer(self, index: int, layer: Layer) -> None:
        """Put ``layer`` (a :class:`Layer` on this skeleton with a name of its own) at ``index``, lowest 0."""
        self._append(layer)
        self._layers.insert(int(index), self._layers.pop())

    def move_layer(self, name: str, index: int) -> None:
        """Put layer ``name`` at ``index`` (0 = lowest; the layers above override it), the others in order."""
        layer = self.layer(name)
        if not 0 <= int(index) < len(self._layers):
            raise LayerError(f"layer {name!r}: place {index} is outside the list (0 to {len(self._layers) - 1})")
        self._layers.remove(layer)
        self._layers.insert(int(index), layer)
        self._structure += 1

    def active(self) -> list[Layer]:
        """The layers that contribute now (solo, else every unmuted one), lowest first."""
        if self._solo is not None:
            return [x for x in self._layers if x.name == self._solo]
        return [x for x in self._layers if not x.muted]

    def check(self) -> None:
        """Raise :class:`LayerError` for settings that cannot compose.

        Two override layers claiming the root; a walking layer that is additive, does
        not hold the root (the placement) or has no foot as IK effector; two walking
        layers.
        """
        root = self.skeleton.joints[0]
        claim = [x.name for x in self._layers if x.mode == "override" and root in x.mask]
        if len(claim) > 1:
            raise LayerError(f"layer {claim[1]!r}: its mask holds the root {root!r}, which layer {claim[0]!r} "
                             f"already drives; take {root!r} out of one mask or make one layer additive")
        walking = [x for x in self._layers if x.walk]
        if len(walking) > 1:
            raise LayerError(f"layer {walking[1].name!r}: layer {walking[0].name!r} already walks; "
                             "one walking layer places the character")
        for x in walking:
            if x.mode != "override" or root not in x.mask:
                raise LayerError(f"layer {x.name!r}: a walking layer places the character, so it must be an "
                                 f"override layer whose mask holds the root {root!r}")
            if x.rig.ik is None:
                raise LayerError(f"layer {x.name!r}: a walking layer needs a walking rig with a foot as its IK "
                                 "effector (e.g. the keys of the built-in walk rig)")

    def walking(self) -> Layer | None:
        """The walking layer, if there is one (see :attr:`Layer.walk`)."""
        for x in self._layers:
            if x.walk:
                return x
        return None

    # -- evaluation ---------------------------------------------------------------------
    def _handles(self, handles, layers: list[Layer]) -> list:
        if isinstance(handles, Mapping):
            try:
                return [handles[x.name] for x in layers]
            except KeyError as err:
                raise LayerError(f"layer {err.args[0]!r}: no handle given for it") from None
        arr = np.asarray(handles, dtype=np.float64)
        if arr.ndim >= 1 and arr.shape[-1] == 3 and (arr.ndim == 1 or arr.shape[0] != len(self._layers)):
            return [arr] * len(layers)  # one handle for every layer
        index = {x.name: i for i, x in enumerate(self._layers)}
        return [arr[index[x.name]] for x in layers]

    @property
    def revision(self) -> tuple[int, tuple[int, ...]]:
        """Changes whenever what :meth:`poses_at` gives can: any layer's keys, settings, mask, mode,
        mute or walk, solo, and the layer list and its order (for caches of evaluated takes)."""
        return self._signature(), tuple(id(x) for x in self._layers)

    def _signature(self) -> int:
        # Revisions and epochs only grow, so their sum changes whenever any of them does.
        sig = self._structure
        for x in self._layers:
            sig += x.epoch + x._rig.revision
        return sig

    def _packed(self, given: frozenset[str] = frozenset()):
        """(floats, ints, one_call, buffer) of :func:`puppet.engine._kernels.layered_one`, rebuilt when a layer changes.

        ``given``: layers whose poses the caller supplies (a walking layer), left out of
        the kernel's layers. ``one_call``: whether the kernel can evaluate the others
        (layers with IK go layer by layer).
        """
        sig = self._signature()
        if self._pack_sig != sig:
            self._packs = {}
            self._pack = None
            self._pack_sig = sig
        pack = self._packs.get(given)
        if pack is None:
            evaluated = [x for x in self.active() if x.name not in given]
            one_call = not any(x.rig.ik is not None for x in evaluated)
            floats, ints = self._build_pack(set(id(x) for x in evaluated))
            buf = _kernels.pack_model(ints, floats)  # one buffer; floats and ints become views of it
            pack = (*_kernels.model_parts(buf), one_call, buf)
            self._packs[given] = pack
        if not given:
            self._pack = pack
        return pack

    def _build_pack(self, active: set[int]) -> tuple[np.ndarray, np.ndarray]:
        m = len(self.skeleton)
        packs = [x.rig._packed() if len(x.rig) and x.rig.ik is None and id(x) in active
                 else (np.zeros(0), np.zeros(_kernels.INT_HEADER, np.int64)) for x in self._layers]
        n = len(self._layers)
        head = _kernels.LAYER_HEADER + _kernels.LAYER_FIELDS * n
        header = np.zeros(head, dtype=np.int64)
        header[0], header[1] = n, m
        f_at = 3 + 9 * m
        i_at = head
        for i, (x, (f, ii)) in enumerate(zip(self._layers, packs)):
            h = _kernels.LAYER_HEADER + _kernels.LAYER_FIELDS * i
            header[h:h + 6] = (f_at, f.size, i_at, ii.size, MODES.index(x.mode),
                               int(id(x) in active and len(x.rig) > 0))
            f_at += f.size
            i_at += ii.size
        for i, x in enumerate(self._layers):
            h = _kernels.LAYER_HEADER + _kernels.LAYER_FIELDS * i
            header[h + 6] = len(x.rig.mask_indices)
            header[h + 7] = i_at
            i_at += header[h + 6]
        floats = np.concatenate([self._rest.root, self._rest.rotations.ravel(), *(f for f, _ in packs)])
        ints = np.concatenate([header, *(ii for _, ii in packs), *(x.rig.mask_indices for x in self._layers)])
        ints = np.ascontiguousarray(ints, dtype=np.int64)
        ints[2] = _kernels.layered_scratch(ints)
        return np.ascontiguousarray(floats, dtype=np.float64), ints

    def pose_at(self, handles, given: Mapping[str, Pose] | None = None) -> Pose:
        """The composed pose.

        ``handles``: a mapping layer name → handle (3,) metres, an array (L, 3) in layer
        order, or one handle (3,) for every layer. One kernel call evaluates and composes
        every layer (:func:`puppet.engine._kernels.layered_one`); layers with IK go through
        their rigs one by one. ``given``: layer name → the pose that layer contributes
        instead of its rig's (a walking layer's pose, :class:`puppet.walk.Walker`); its
        masked joints (and the root if masked) compose like any layer's.
        """
        pack = self._pack if (not given and self._pack is not None and self._pack_sig == self._signature()) \
            else self._packed(frozenset(given) if given else frozenset())
        floats, ints, one_call, buf = pack
        if one_call and (not given or self._given_first(given)):
            m = self._m
            out = np.empty(3 + 9 * m)
            if given:
                out[:3] = self._rest.root
                out[3:] = self._rest.rotations.ravel()
                for x in self.active():
                    if x.name in given:
                        self._compose_given(x, given[x.name], out)
                bad = _kernels.layered_over(self._handle_rows(handles), floats, ints, out)
            elif (type(handles) is np.ndarray and handles.shape == (3,) and handles.dtype is _F64
                  and handles.flags.c_contiguous):
                # The compiled functions called directly (their argument types are fixed
                # here: a C float64 handle or rows, the pack's buffers, ``out``), which
                # skips numba's per-call type dispatch (see _kernels.direct).
                bad = _kernels.direct("layered_shared")(handles, buf, out)
            else:
                bad = _kernels.direct("layered_one")(self._handle_rows(handles), buf, out)
            if bad < 0:
                raise ValueError(f"handles: must be finite, got {np.asarray(handles).tolist()}")
            pose = Pose.__new__(Pose)
            pose.root = out[:3]
            pose.rotations = out[3:].reshape(m, 3, 3)
            return pose
        layers = self.active()
        given = given or {}
        xs = self._handles(handles, [x for x in layers if x.name not in given]) if isinstance(handles, Mapping) \
            else None
        root = self._rest.root.copy()
        rot = self._rest.rotations.copy()
        at = 0
        for layer in layers:
            if layer.name in given:
                pose = given[layer.name]
                idx = layer.rig.mask_indices
                self._compose_into(layer, pose.root, pose.rotations[idx], root, rot)
                continue
            handle = xs[at] if xs is not None else self._one_handle(handles, layer)
            at += 1
            rig = layer.rig
            if len(rig) == 0:
                continue
            r, sub = rig.masked_at(handle)
            self._compose_into(layer, r, sub, root, rot)
        return Pose(root, rot)

    def _given_first(self, given) -> bool:
        """Whether every given layer is below every evaluated one (then one kernel call composes onto them)."""
        seen_evaluated = False
        for x in self.active():
            if x.name in given:
                if seen_evaluated:
                    return False
            elif len(x.rig):
                seen_evaluated = True
        return True

    def _compose_given(self, layer: Layer, pose: Pose, out: np.ndarray) -> None:
        m = len(self.skeleton)
        root, rot = out[:3], out[3:].reshape(m, 3, 3)
        idx = layer.rig.mask_indices
        self._compose_into(layer, pose.root, pose.rotations[idx], root, rot)

    def _handle_rows(self, handles) -> np.ndarray:
        """Handles as the kernel's rows: (L, 3) in layer order, or (1, 3) for one handle shared."""
        n = len(self._layers)
        if isinstance(handles, Mapping):
            xs = np.zeros((n, 3))
            active = self.active()
            for i, x in enumerate(self._layers):
                if x.name in handles:
                    xs[i] = handles[x.name]
                elif x in active:
                    raise LayerError(f"layer {x.name!r}: no handle given for it")
            return xs
        arr = np.asarray(handles, dtype=np.float64)
        if arr.shape == (3,):
            return np.ascontiguousarray(arr.reshape(1, 3))
        if arr.shape != (n, 3):
            raise ValueError(f"handles: must have shape ({n}, 3) or (3,), got {arr.shape}")
        return np.ascontiguousarray(arr)

    def _one_handle(self, handles, layer: Layer) -> np.ndarray:
        arr = np.asarray(handles, dtype=np.float64)
        if arr.ndim == 1 or (arr.ndim >= 1 and arr.shape[0] != len(self._layers)):
            return arr
        return arr[self.names.index(layer.name)]

    def poses_at(self, handles, given: Mapping[str, Pose] | None = None, out: Pose | None = None,
                 work: Scratch | None = None) -> Pose:
        """Batched :meth:`pose_at`: handles (L, N, 3) in layer order, or a mapping name → (N, 3).

        ``given``: layer name → a batch Pose (N poses) standing in for that layer's rig.
        ``out``: a batch Pose of N poses (writeable C-contiguous float64 arrays) filled and
        returned; ``work``: a :class:`puppet.engine.scratch.Scratch` the layers' own results
        are written into (each layer's masked joints, before they are composed). With both,
        a take re-evaluated after every key edit allocates no take-sized array.
        """
        given = given or {}
        layers = self.active()
        evaluated = [x for x in layers if x.name not in given]
        xs = self._handles(handles, evaluated) if isinstance(handles, Mapping) else None
        if xs is None:
            arr = np.asarray(handles, dtype=np.float64)
            index = {x.name: i for i, x in enumerate(self._layers)}
            xs = [arr[index[x.name]] for x in evaluated] if arr.ndim == 3 else [arr] * len(evaluated)
        if xs:
            n = np.asarray(xs[0]).shape[0]
        else:
            n = next(iter(given.values())).root.shape[0] if given else 0
        m = self._m
        if out is None:
            root, rot = np.empty((n, 3)), np.empty((n, m, 3, 3))
        else:
            root, rot = out.root, out.rotations
            for arr, shape in ((root, (n, 3)), (rot, (n, m, 3, 3))):
                if not fits(arr, shape):
                    raise ValueError(f"out: must be a Pose of {n} poses of {m} joints in writeable C-contiguous "
                                     "float64 arrays")
        results = []
        at = 0
        for layer in layers:
            rig = layer.rig
            if layer.name in given:
                pose = given[layer.name]
                results.append((layer, pose.root, pose.rotations[:, rig.mask_indices]))
                continue
            x = xs[at]
            at += 1
            if len(rig) == 0:
                continue
            # The masked joints only: no full pose per layer.
            mine = None if work is None else (work.array((layer.name, "root"), (n, 3)),
                                              work.array((layer.name, "rotations"), (n, len(rig.mask_indices), 3, 3)))
            results.append((layer, *rig.masked_poses_at(x, out=mine)))
        self._compose_batch(results, root, rot)
        return Pose(root, rot, copy=False) if out is None else out  # made here, tens of megabytes for a take

    def _compose_batch(self, results: list[tuple[Layer, np.ndarray, np.ndarray]], root: np.ndarray,
                       rot: np.ndarray) -> None:
        """A batch's poses into ``root`` (N, 3) and ``rot`` (N, m, 3, 3) from its layers' own, bottom layer first.

        ``results``: (layer, root (N, 3), its masked joints' rotations (N, k, 3, 3)) of every
        layer that contributes.
        """
        root[...] = self._rest.root
        # Only the joints no override layer writes first start from rest (a take's rotations
        # are tens of megabytes: filling them all with rest and overwriting most cost more
        # than the composition).
        for a, b, _k in _runs(self._starts_at_rest([x for x, _r, _sub in results])):
            rot[:, a:b] = self._rest.rotations[a:b]
        for layer, r, sub in results:
            self._compose_into(layer, r, sub, root, rot)

    def _starts_at_rest(self, writers: list[Layer]) -> np.ndarray:
        """Joints (ascending) that a batch composed of ``writers`` (in order) must fill with rest first.

        All but those whose first writer is an override layer (it replaces them whole).
        """
        m = len(self.skeleton)
        replaced, touched = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
        for x in writers:
            idx = x.rig.mask_indices
            if x.mode == "override":
                replaced[idx] |= ~touched[idx]
            touched[idx] = True
        return np.flatnonzero(~replaced)

    def _compose_into(self, layer: Layer, r, sub, root, rot) -> None:
        """Compose one layer's (root, masked rotations) into ``root``/``rot`` (single or batched)."""
        idx = layer.rig.mask_index  # None: the layer masks every joint
        holds_root = idx is None or (idx.size > 0 and idx[0] == 0)
        if layer.mode == "override":
            if idx is None:
                rot[...] = sub
            elif rot.ndim == 4:
                # A batch: one slice copy per run of consecutive joints (numpy's fancy-index
                # assignment along the joint axis took 3–4× as long on a take).
                for a, b, k in _runs(idx):
                    rot[:, a:b] = sub[:, k:k + b - a]
            else:
                rot[..., idx, :, :] = sub
            if holds_root:
                root[...] = r
        else:
            if idx is None:
                rot[...] = rot @ (self._rest_t @ sub)
            else:
                rot[..., idx, :, :] = rot[..., idx, :, :] @ (self._rest_t[idx] @ sub)
            if holds_root:
                root += r - self._rest.root

    def world_at(self, handles) -> np.ndarray:
        """World transforms (m, 4, 4) of the composed pose."""
        return self.skeleton.world(self.pose_at(handles))

    # -- files ---------------------------------------------------------------------------
    @property
    def plain(self) -> bool:
        """Whether this is a plain rig (one override layer masking every joint, no source, not muted)."""
        if len(self._layers) != 1:
            return False
        x = self._layers[0]
        return (x.mode == "override" and x.rig.masks_all and not x.source and not x.muted and not x.walk
                and x.name == MAIN and x.color is None)

    def to_dict(self, base=None) -> dict:
        """The rig file contents (``base``: the rig file's folder, for an imported character's path)."""
        if self.plain:
            return self._layers[0].rig.to_dict(base)
        first = self._layers[0].rig.to_dict(base) if self._layers else Rig(self.skeleton).to_dict(base)
        data: dict = {"format": FORMAT, "version": LAYERS_VERSION}
        if self.name:
            data["name"] = self.name
        data["character"] = first["character"]
        data["layers"] = []
        for x in self._layers:
            d = x.rig.to_dict(base)
            entry: dict = {"name": x.name, "mode": x.mode, "source": x.source}
            if x.muted:
                entry["muted"] = True
            if x.color is not None:
                entry["color"] = [round(float(v), 4) for v in x.color]
            if x.walk:
                entry["walk"] = True
            entry["mask"] = list(x.mask)
            entry["settings"] = d["settings"]
            entry["ik"] = d["ik"]
            entry["keys"] = d["keys"]
            data["layers"].append(entry)
        return data

    def save(self, path) -> None:
        """Write the rig file atomically."""
        atomic.write_text(path, json.dumps(self.to_dict(base=Path(path).parent), indent=1) + "\n")

    @classmethod
    def load(cls, path) -> LayeredRig:
        return cls.from_dict(read_json(path), source=path)

    @classmethod
    def from_dict(cls, data, source="<rig>") -> LayeredRig:
        """Read a rig file of version 1 (one layer) or 2 (layers); errors name the field."""
        if isinstance(data, dict) and data.get("format") == FORMAT and data.get("version") == LAYERS_VERSION:
            return cls._from_layers(data, source)
        rig = Rig.from_dict(data, source)
        return cls.from_rig(rig)

    @classmethod
    def _from_layers(cls, data: dict, source) -> LayeredRig:
        layers = data.get("layers")
        if not isinstance(layers, list) or not layers:
            raise FileFormatError(source, "must be a non-empty list of layers", "layers")
        skeleton = None
        out: list[Layer] = []
        for i, entry in enumerate(layers):
            where = f"layers[{i}]"
            if not isinstance(entry, dict):
                raise FileFormatError(source, "must be an object", where)
            name = entry.get("name")
            if not isinstance(name, str) or not name:
                raise FileFormatError(source, "must be a non-empty name", f"{where}.name")
            mode = entry.get("mode", "override")
            if mode not in MODES:
                raise FileFormatError(source, f"layer {name!r}: mode {mode!r} is not one of {', '.join(MODES)}",
                                      f"{where}.mode")
            src = entry.get("source", "")
            if not isinstance(src, str):
                raise FileFormatError(source, f"layer {name!r}: must be a text ({SOURCE_HELP})", f"{where}.source")
            mask = entry.get("mask")
            if mask is not None and not isinstance(mask, list):
                raise FileFormatError(source, f"layer {name!r}: must be a list of joint names", f"{where}.mask")
            rig_data = {"format": FORMAT, "version": 1, "character": data.get("character"),
                        "settings": entry.get("settings", {}), "ik": entry.get("ik"), "keys": entry.get("keys", [])}
            if skeleton is None:  # read the character once, relative to the rig file
                skeleton = Rig.from_dict({**rig_data, "keys": []}, source).skeleton
            rig = Rig.from_dict(rig_data, f"{source}: {where}", skeleton=skeleton)
            if mask is not None:
                try:
                    rig.set_mask(mask)
                except ValueError as err:
                    raise FileFormatError(source, f"layer {name!r}: {err}; fix the mask", f"{where}.mask") from None
            color = entry.get("color")
            if color is not None:
                try:
                    color = _color(name, color)
                except LayerError as err:
                    raise FileFormatError(source, str(err), f"{where}.color") from None
            walk = entry.get("walk", False)
            if not isinstance(walk, bool):
                raise FileFormatError(source, f"layer {name!r}: must be true or false", f"{where}.walk")
            out.append(Layer(name, rig, mode, src, bool(entry.get("muted", False)), color, walk))
        assert skeleton is not None  # read with the first of the (non-empty) layers
        try:
            lr = cls(skeleton, out, name=str(data.get("name", "")))
            lr.check()
        except LayerError as err:
            raise FileFormatError(source, str(err), "layers") from None
        return lr

    def copy(self) -> LayeredRig:
        """The same layers (each rig copied, :meth:`puppet.Rig.copy`) on the same skeleton."""
        layers = [Layer(x.name, x.rig.copy(), x.mode, x.source, x.muted, x.color, x.walk) for x in self._layers]
        lr = LayeredRig(self.skeleton, layers, name=self.name)
        lr.solo = self.solo
        return lr


def _color(layer: str, value) -> tuple[float, float, float]:
    """A layer colour as (r, g, b) floats in 0–1; LayerError naming the layer otherwise."""
    ok = isinstance(value, list | tuple) and len(value) == 3 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= float(v) <= 1.0 for v in value)
    if not ok:
        raise LayerError(f"layer {layer!r}: color must be three numbers 0–1 (red, green, blue), got {value!r}")
    r, g, b = (float(v) for v in value)
    return (r, g, b)


def open_layered(spec: str) -> LayeredRig:
    """A built-in rig or a rig file (version 1 or 2) as a :class:`LayeredRig`."""
    from . import rigs

    if spec in rigs.names():
        return LayeredRig.from_rig(rigs.load(spec))
    return LayeredRig.load(spec)
