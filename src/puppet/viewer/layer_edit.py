"""The editor's layer commands: the layer list, each layer's handle, its mask edited by clicking parts.

A layered rig (:class:`puppet.layers.LayeredRig`) has one handle per layer; the
viewer draws each with its shadow in the layer's colour
(:meth:`puppet.layers.LayeredRig.color_of`) and composes the pose from every
layer at its own handle. One layer is **selected** (:attr:`Editor.layer
<puppet.viewer.editor.Editor.layer>`): Set, Delete and key drags act on its keys,
the interpolation settings and IK shown are its own, and grabbing another layer's
handle (or its shadow) selects that layer and drives it.

**Mask editing** (:attr:`LayerEditing.mask_editing`): clicking a part puts its
joint in the selected layer's mask or takes it out; the masked parts are tinted in
the layer's colour. Every command here is one undo step, as the other edits are
(:class:`LayersSnapshot` holds the layer list, names, modes, sources, colours,
mute, solo, masks and every layer's keys and settings).

A plain rig is one layer named ``main`` that masks every joint; while it stays
that way the editor shows and evaluates it exactly as a plain rig, and saves it as
one (version 1, byte for byte as before).

This is the base class of :class:`~puppet.viewer.editor.Editor`: it uses the editor's
``layered``, ``layer``, ``_handles``, ``pose``, ``posed``, ``status`` and
``selected_key``, and declares what it needs the editor to define (``fail``,
``_push``, ``evaluate``, ``handle_source``, ``_default_handle``) as abstract methods.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PuppetError
from ..layers import MODES, Layer, LayeredRig, LayerError

if TYPE_CHECKING:
    from ..engine.skeleton import Pose, Skeleton
    from .handle_source import HandleSource
    from .passes import Passes

#: The handle sources offered in the layer list (what :data:`puppet.layers.SOURCE_HELP` allows);
#: a live session offers its own (:meth:`puppet.viewer.handle_source.HandleSource.source_choices`).
SOURCE_CHOICES = ("", "mouse", "device=1", "device=2", "device=3", "station=1", "station=2", "station=3",
                  "station=4", "hand=1", "hand=2")


def source_label(source: str) -> str:
    """What the layer list shows for a source spec."""
    return source or "first device"


@dataclass
class _LayerState:
    name: str
    mode: str
    source: str
    muted: bool
    color: tuple[float, float, float] | None
    mask: tuple[str, ...] | None  # None: every joint
    keys: list = field(default_factory=list)  # [(position (3,), Pose)]
    settings: dict = field(default_factory=dict)


@dataclass
class LayersSnapshot:
    """Everything an undo step restores of the layers (the Layer objects themselves are kept)."""

    order: list[Layer]
    states: dict[Layer, _LayerState]
    solo: str | None
    selected: Layer
    handles: dict[Layer, np.ndarray]


class LayerEditing(ABC):
    """Layer commands of the :class:`~puppet.viewer.editor.Editor` (see the module docstring).

    An abstract base: what it needs of its host and does not define itself is declared
    abstract below (:class:`~puppet.viewer.editor.Editor` defines every one).
    """

    layered: LayeredRig
    layer: Layer
    _handles: dict[Layer, np.ndarray]
    pose: Pose
    posed: bool
    selected_key: int | None
    selected_joint: int | None
    _undo: list
    passes: Passes | None
    _colour_step: tuple | None = None  # (layer, undo depth) of the last colour change
    #: Clicking a part puts its joint in the selected layer's mask or takes it out.
    mask_editing: bool = False

    @property
    def skeleton(self) -> Skeleton:
        return self.layered.skeleton

    # Provided by the Editor.
    status: str

    @property
    @abstractmethod
    def handle_source(self) -> HandleSource | None:
        """What drives the handles live (its :meth:`~puppet.viewer.handle_source.HandleSource.source_choices`)."""

    @abstractmethod
    def _push(self) -> None:
        """Keep the state as an undo step."""

    @abstractmethod
    def evaluate(self) -> None:
        """Compose the pose from every layer at its handle."""

    @abstractmethod
    def fail(self, text: str) -> None:
        """Report a command that could not be done."""

    @abstractmethod
    def _default_handle(self, rig=None, offset: int = 0) -> np.ndarray:
        """Where a layer's handle starts (3,) metres: its first key, else beside the others (``offset``)."""

    # -- state ------------------------------------------------------------------------
    @property
    def single_layer(self) -> bool:
        """One layer that drives every joint, heard as a plain rig is (shown and evaluated as one)."""
        lr = self.layered
        if len(lr) != 1:
            return False
        x = lr.layers[0]
        return x.mode == "override" and x.rig.masks_all and not x.muted and lr.solo is None

    def _load_layers(self) -> None:
        """Give every layer a handle: at its first key, else side by side in front of the character."""
        self._handles = {x: self._default_handle(x.rig, i) for i, x in enumerate(self.layered.layers)}

    def _file_state(self) -> tuple:
        """What the rig file holds (compared with the saved state for :attr:`dirty`)."""
        return tuple((id(x), x.name, x.mode, x.source, x.muted, x.color, x.rig.revision)
                     for x in self.layered.layers)

    def handles(self) -> np.ndarray:
        """Every layer's handle (L, 3), metres, lowest layer first."""
        return np.array([self._handles[x] for x in self.layered.layers], dtype=np.float64).reshape(-1, 3)

    def handle_of(self, layer: Layer | str) -> np.ndarray:
        """One layer's handle (3,) (a copy)."""
        return self._handles[self._layer(layer)].copy()

    def layer_scene(self) -> dict:
        """The layered part of :func:`~puppet.viewer.scene.build_scene`'s arguments."""
        lr = self.layered
        out: dict = {}
        if not (self.single_layer and self.layer.color is None):
            out["layer_handles"] = self.handles()
            out["layer_colors"] = np.array([lr.color_of(x) for x in lr.layers])
        if self.mask_editing:
            out["mask_joints"] = tuple(int(j) for j in self.layer.rig.mask_indices)
            out["mask_color"] = lr.color_of(self.layer)
        return out

    def _layer(self, layer: Layer | str | int) -> Layer:
        if isinstance(layer, Layer):
            if layer not in self.layered.layers:
                raise PuppetError(f"layer {layer.name!r} is not in this rig")
            return layer
        if isinstance(layer, int):
            return self.layered.layers[layer]
        try:
            return self.layered.layer(layer)
        except LayerError as err:
            raise PuppetError(str(err)) from None

    # -- selection --------------------------------------------------------------------
    def select_layer(self, layer: Layer | str | int) -> None:
        """Make ``layer`` the one whose keys are set, moved and deleted."""
        x = self._layer(layer)
        if x is not self.layer:
            self.layer = x
            self.selected_key = None
            self.status = f"layer {x.name}: {len(x.rig)} keys"

    def follow_layers(self, moved: Mapping[str, np.ndarray], dragged: Layer | None = None) -> None:
        """Handles of layers driven from outside (a live session's devices), by layer name; the pose follows.

        ``dragged``: the layer whose handle the mouse holds now (left where the mouse puts it).
        """
        changed = False
        for name, h in moved.items():
            try:
                x = self.layered.layer(name)
            except LayerError:
                continue
            if x is dragged:
                continue
            self._handles[x] = np.asarray(h, dtype=np.float64).reshape(3).copy()
            changed = True
        if changed:
            self.evaluate()

    # -- the layer list ---------------------------------------------------------------
    def _locked(self) -> bool:
        """While a pass is recorded the layer list and sources stay as they are (says so)."""
        if self.passes is not None and self.passes.take_time is not None:
            self.fail("a pass is being recorded: stop it (R) before adding, deleting, renaming, moving or "
                      "rebinding layers")
            return True
        return False

    def _checked(self, change, what: str) -> bool:
        """Run ``change`` as one undo step; a setting that cannot compose is undone and reported."""
        self._push()
        try:
            change()
            self.layered.check()
        except (LayerError, ValueError) as err:
            self.restore_layers(self._undo.pop().layers)
            self.fail(str(err))
            return False
        self.evaluate()
        self.status = what
        return True

    def add_layer(self, name: str | None = None, mask=None) -> Layer | None:
        """A new empty layer on top, selected, with the next free colour; mask editing starts.

        ``mask`` (joint names) defaults to the selected part's joint and the joints
        below it, or none (click parts to add them).
        """
        lr = self.layered
        if self._locked():
            return None
        if name is None:
            k = len(lr) + 1
            while f"layer {k}" in lr.names:
                k += 1
            name = f"layer {k}"
        if mask is None:
            j = self.selected_joint
            mask = [] if j is None else [self.skeleton.joints[i] for i in _subtree(self.skeleton.parents, j)]
        made: list[Layer] = []
        color = lr.free_color()

        def change():
            x = lr.add_layer(name, list(mask))
            x.color = color
            self._handles[x] = self._default_handle(x.rig, len(lr) - 1)
            made.append(x)

        if not self._checked(change, f"layer {name} added: click parts to put them in its mask"):
            return None
        self.layer = made[0]
        self.selected_key = None
        self.mask_editing = True
        return made[0]

    def rename_layer(self, layer: Layer | str, new: str) -> bool:
        x = self._layer(layer)
        new = str(new).strip()
        if not new:
            self.fail(f"layer {x.name!r}: a layer needs a name")
            return False
        if new == x.name:
            return True
        if self._locked():
            return False
        old = x.name
        return self._checked(lambda: self.layered.rename_layer(old, new), f"layer {old} renamed {new}")

    def delete_layer(self, layer: Layer | str | None = None) -> bool:
        """Delete ``layer`` (default the selected one) and its keys; the last layer stays."""
        x = self._layer(self.layer if layer is None else layer)
        lr = self.layered
        if len(lr) == 1:
            self.fail(f"layer {x.name!r} is the only layer: a rig keeps at least one")
            return False
        if self._locked():
            return False
        i = lr.layers.index(x)

        def change():
            lr.remove_layer(x.name)
            if self.layer is x:
                self.layer = lr.layers[max(i - 1, 0)]
                self.selected_key = None

        ok = self._checked(change, f"layer {x.name} deleted")
        if ok:
            self._handles.pop(x, None)
        return ok

    def move_layer(self, layer: Layer | str | None = None, step: int = 1) -> bool:
        """Move ``layer`` (default the selected one) ``step`` places along the list (+1: over the next layer).

        The list is lowest first and composed in that order, so a layer later in the
        list overrides the ones before it where their masks overlap: +1 moves a layer
        one row down the list (over its neighbour), -1 one row up (under it). Layers
        shown in their place's colour keep the colour they had (it is then written into
        the rig file). One undo step.
        """
        x = self._layer(self.layer if layer is None else layer)
        lr = self.layered
        i = lr.layers.index(x)
        to = i + int(step)
        if not 0 <= to < len(lr):
            self.fail(f"layer {x.name} is already the {'last' if step > 0 else 'first'} layer of the list")
            return False
        if self._locked():
            return False

        def change():
            for y in lr.layers:
                if y.color is None:
                    y.color = lr.color_of(y)
            lr.move_layer(x.name, to)

        return self._checked(change, f"layer {x.name} moved {'down' if step > 0 else 'up'} the list: "
                                     f"{to + 1} of {len(lr)}, composed over {to} layer{'s' if to != 1 else ''}")

    def set_solo(self, layer: Layer | str | None) -> bool:
        """Hear only ``layer`` (None: every unmuted layer)."""
        name = None if layer is None else self._layer(layer).name
        if self.layered.solo == name:
            return True

        def change():
            self.layered.solo = name

        return self._checked(change, f"solo {name}" if name else "solo off")

    def set_muted(self, layer: Layer | str, muted: bool) -> bool:
        x = self._layer(layer)
        if x.muted == bool(muted):
            return True

        def change():
            x.muted = bool(muted)

        return self._checked(change, f"layer {x.name} {'muted' if muted else 'heard'}")

    def set_mode(self, layer: Layer | str, mode: str) -> bool:
        x = self._layer(layer)
        if mode not in MODES:
            self.fail(f"layer {x.name!r}: mode {mode!r} is not one of {', '.join(MODES)}")
            return False
        if x.mode == mode:
            return True

        def change():
            x.mode = mode

        return self._checked(change, f"layer {x.name}: {mode}")

    def set_source(self, layer: Layer | str, source: str) -> bool:
        """Which handle drives ``layer`` live (see :data:`puppet.layers.SOURCE_HELP`)."""
        x = self._layer(layer)
        if x.source == source:
            return True
        if self._locked():
            return False

        def change():
            x.source = str(source)

        return self._checked(change, f"layer {x.name} driven by {source_label(source)}")

    def set_color(self, layer: Layer | str, color) -> bool:
        """The layer's colour (r, g, b) 0–1; a run of changes to one layer's colour (a picker drag) is one undo step."""
        x = self._layer(layer)
        from ..layers import _color

        try:
            rgb = _color(x.name, [float(v) for v in color])
        except (LayerError, TypeError, ValueError) as err:
            self.fail(str(err))
            return False
        if x.color == rgb:
            return True
        if self._colour_step != (x, len(self._undo)):
            self._push()
        x.color = rgb
        self._colour_step = (x, len(self._undo))
        self.status = f"layer {x.name}: colour ({rgb[0]:.2f}, {rgb[1]:.2f}, {rgb[2]:.2f})"
        return True

    def source_choices(self) -> tuple[str, ...]:
        """The sources the layer list offers: the handle source's own, else :data:`SOURCE_CHOICES`."""
        src = self.handle_source
        own = src.source_choices() if src is not None else None
        return tuple(own) if own else SOURCE_CHOICES

    # -- masks ------------------------------------------------------------------------
    def toggle_mask_edit(self) -> None:
        self.mask_editing = not self.mask_editing
        self.status = (f"editing the mask of layer {self.layer.name}: click parts to put them in or take them out"
                       if self.mask_editing else f"mask of layer {self.layer.name}: {len(self.layer.mask)} joints")

    def toggle_mask_joint(self, j: int) -> bool:
        """Put joint ``j`` in the selected layer's mask, or take it out (one undo step)."""
        x = self.layer
        sk = self.skeleton
        mask = set(x.mask)
        name = sk.joints[j]
        inside = name not in mask
        if inside:
            mask.add(name)
        else:
            mask.discard(name)
        names = [n for n in sk.joints if n in mask]
        return self._checked(lambda: x.set_mask(names),
                             f"{name} {'in' if inside else 'out of'} layer {x.name}'s mask ({len(names)} joints)")

    def set_mask_joints(self, names) -> bool:
        """Set the selected layer's mask to ``names`` (joint names; None = every joint)."""
        x = self.layer
        return self._checked(lambda: x.set_mask(None if names is None else list(names)),
                             f"layer {x.name}'s mask set")

    # -- undo -------------------------------------------------------------------------
    def snapshot_layers(self) -> LayersSnapshot:
        states = {}
        for x in self.layered.layers:
            r = x.rig
            states[x] = _LayerState(x.name, x.mode, x.source, x.muted, x.color,
                                    None if r.masks_all else x.mask,
                                    [(k.position.copy(), k.pose.copy()) for k in r.keys], dict(r.settings))
        return LayersSnapshot(list(self.layered.layers), states, self.layered.solo, self.layer,
                              {x: h.copy() for x, h in self._handles.items()})

    def restore_layers(self, snap: LayersSnapshot | None) -> None:
        """Put the layers back as in ``snap``, changing the Layer and Rig objects in place."""
        if snap is None:
            return
        lr = self.layered
        lr.solo = None
        for x in lr.layers:
            if x not in snap.states:
                lr.remove_layer(x.name)
        for x in lr.layers:
            x.name = snap.states[x].name
        for i, x in enumerate(snap.order):
            if x not in lr.layers:
                lr.insert_layer(i, x)
        for i, x in enumerate(snap.order):  # a layer moved up or down goes back to its place
            if lr.layers[i] is not x:
                lr.move_layer(x.name, i)
        for x in snap.order:
            st = snap.states[x]
            if x.mode != st.mode:
                x.mode = st.mode
            if x.muted != st.muted:
                x.muted = st.muted
            x.source, x.color = st.source, st.color
            if (None if x.rig.masks_all else x.mask) != st.mask:
                x.set_mask(st.mask)
            r = x.rig
            same = len(r) == len(st.keys) and all(
                np.array_equal(k.position, p) and k.pose.allclose(q, atol=0) for k, (p, q) in zip(r.keys, st.keys))
            if not same:
                r.clear()
                for p, q in st.keys:
                    r.set_key(p, q)
            for name, value in st.settings.items():
                if r.settings[name] != value:
                    assign_setting(r, name, value)
        lr.solo = snap.solo
        self._handles = {x: h.copy() for x, h in snap.handles.items() if x in lr.layers}
        for i, x in enumerate(lr.layers):
            if x not in self._handles:
                self._handles[x] = self._default_handle(x.rig, i)
        if self.layer is not snap.selected:
            self.layer = snap.selected
            self.selected_key = None


def assign_setting(rig, name: str, value) -> None:
    """Set one of the rig's interpolation settings (:attr:`puppet.Rig.settings`) by name."""
    if name == "kernel":
        rig.kernel = value
    elif name == "orthonormalize":
        rig.orthonormalize = value
    elif name == "smoothing":
        rig.smoothing = value
    else:
        raise KeyError(name)


def _subtree(parents, j: int) -> list[int]:
    """Joint ``j`` and every joint below it."""
    out = [j]
    for k in range(j + 1, len(parents)):
        if parents[k] in out:
            out.append(k)
    return out


def open_any(spec: str):
    """A rig for the viewer: a :class:`~puppet.layers.LayeredRig` for a rig file with layers, else a plain rig.

    ``spec`` is what :func:`puppet.rigs.open_rig` takes (a built-in rig, a rig file, a
    character file); errors name the file and field.
    """
    from ..rigs import names, open_rig

    p = Path(spec)
    if spec not in names() and p.suffix.lower() == ".json" and p.is_file():
        lr = LayeredRig.load(p)
        return lr.layers[0].rig if lr.plain else lr
    return open_rig(spec)
