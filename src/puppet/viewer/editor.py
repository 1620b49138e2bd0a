"""The editing model of the viewer, independent of OpenGL and of any window.

An :class:`Editor` holds a rig, the handle, the displayed pose, the selection, the
undo history and the recorder/player; the window turns mouse and keys into its
method calls, and tests call the same methods directly.

The pose rule (paper §3): with keys, moving the handle sets the pose to the rig's
interpolation at the handle; dragging a part edits the displayed pose by hand (the
rig is unchanged) until **Set** binds it to the handle's position as a key.

Extension points for live capture
---------------------------------
``Editor.handle_source``
    Any :class:`~puppet.viewer.handle_source.HandleSource` (``poll() -> (3,) array |
    None``; ``status`` and ``world()`` have defaults), or a plain callable returning
    the same. It is polled once per frame by :meth:`Editor.update`; a returned
    position moves the handle; its ``status`` is shown in the panel's device line.
``Editor.playback``
    Any :class:`~puppet.viewer.playback.Playback`. The built-in
    :class:`~puppet.viewer.playback.PathRecorder` records the handle's path in
    memory and replays it; a live session's take recorder can replace it.
"""

from __future__ import annotations

import queue
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..engine.rig import key_label
from ..engine.rotation import from_axis_angle
from ..engine.skeleton import Pose
from ..errors import PuppetError
from ..layers import LayeredRig
from . import picking
from .handle_source import CallableSource, HandleSource
from .layer_edit import LayerEditing, LayersSnapshot
from .layer_edit import assign_setting as _assign_setting
from .passes import Passes
from .playback import PathRecorder, Playback
from .scene import SHADOW_HEIGHT, Scene, build_scene
from .take_view import TakeView

if TYPE_CHECKING:
    from .camera import Camera

UNDO_LIMIT = 200
KERNELS = ("linear", "cubic")
ORTHONORMALIZATIONS = ("paper", "polar")
# A drag is a click until the cursor has moved this many pixels.
CLICK_SLOP = 3.0
# Ctrl-drag on a part spins it about its own axis by this many radians per pixel.
SPIN_PER_PIXEL = 0.01
# Grabs closer than this to the pivot (metres) turn by cursor motion instead.
TRACKBALL_RADIUS = 0.04
# Far-away plane hits (grazing views) would throw the handle kilometres away.
MAX_DRAG_DISTANCE = 50.0


# -- drags --------------------------------------------------------------------------
@dataclass
class _Drag:
    kind: str                  # handle | shadow | key | rotate | spin | root | orbit
    hit: picking.Hit
    camera: Camera
    size: tuple[int, int]
    start_xy: tuple[float, float]
    plane: tuple[np.ndarray, np.ndarray] | None = None
    start: np.ndarray | None = None      # the dragged thing's start position
    pose0: Pose | None = None
    parent_rot: np.ndarray | None = None
    pivot: np.ndarray | None = None
    axis: np.ndarray | None = None
    moved: bool = False

    @property
    def index(self) -> int:
        """The dragged key's or part's index (key, rotate, spin and root drags)."""
        assert self.hit.index is not None, self.kind
        return self.hit.index


@dataclass
class _Snapshot:
    keys: list
    handle: np.ndarray
    pose: Pose
    settings: dict
    posed: bool
    layers: LayersSnapshot | None = None  # the layer list, masks and every layer's keys (layered rigs)


class Editor(LayerEditing):
    """The state and commands of the viewer.

    Parameters
    ----------
    rig : puppet.Rig or puppet.layers.LayeredRig
        A plain rig is shown as one layer (:attr:`layered`); keys, settings and IK
        commands act on the selected layer's rig (:attr:`rig`), see
        :class:`~puppet.viewer.layer_edit.LayerEditing`.
    path : str or Path, optional
        The rig file being edited (Save writes there); None for a built-in rig.
    handle : array_like (3,), optional
        The start handle position, metres; default the nearest key's position, or
        in front of the character's chest without keys.

    Attributes
    ----------
    layered : puppet.layers.LayeredRig
        Every layer; a plain rig is one layer that masks every joint.
    layer : puppet.layers.Layer
        The selected layer: its keys are the ones set, moved and deleted.
    rig : puppet.Rig
        The selected layer's rig.
    handle : ndarray (3,)
        The selected layer's handle (:meth:`handle_of` gives any layer's).
    pose : Pose
        The displayed pose.
    posed : bool
        The pose was edited by hand since the handle last set it (Set keeps it).
    selected_key, selected_joint, hover_joint : int or None
    status : str
        The last message for the user (errors included).
    """

    def __init__(self, rig, path=None, handle=None):
        self.playback: Playback = PathRecorder()
        #: The whole take under the rig as it is now (ghosts, joint-angle curves).
        self.take_view = TakeView()
        self._source: HandleSource | None = None
        #: (world pose, placement [x, z, heading], key rig) while a walking body is shown, else None
        self.walking = None
        self._drag: _Drag | None = None
        #: The panel's Send toggle (a :class:`puppet.stream.control.SendControl`), or None.
        self.send = None
        #: Recording in passes (a layered live session's playback, :class:`~puppet.viewer.passes.Passes`), or None.
        self.passes: Passes | None = None
        self._notices: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._load_state(rig, path, handle)
        self.status = "F1 shows the mouse and keyboard shortcuts"

    def _load_state(self, rig, path, handle) -> None:
        self.layered = rig if isinstance(rig, LayeredRig) else LayeredRig.from_rig(rig)
        self.layer = self.layered.layers[0]
        self.path = Path(path) if path is not None else None
        self.selected_key: int | None = None
        self.selected_joint: int | None = None
        self.hover_joint: int | None = None
        self.posed = False
        self.mask_editing = False
        self._undo: list[_Snapshot] = []
        self._redo: list[_Snapshot] = []
        self._handles: dict = {}
        self._load_layers()
        if handle is not None:
            self.handle = np.asarray(handle, dtype=np.float64).reshape(3).copy()
        self._saved = self._file_state()
        self.pose = self.skeleton.rest_pose()
        self.evaluate()

    def _default_handle(self, rig=None, offset: int = 0) -> np.ndarray:
        rig = self.rig if rig is None else rig
        if len(rig):
            return rig.keys[0].position.copy()
        sk = rig.skeleton
        pos = sk.positions(sk.rest_pose())
        top = pos[:, 1].max()
        # Further layers' handles start side by side, so each can be grabbed.
        return np.array([pos[0, 0] + 0.35 - 0.2 * offset, 0.75 * top + 0.25 * pos[0, 1], pos[0, 2] + 0.35])

    @property
    def rig(self):
        """The selected layer's rig (a plain rig's one rig)."""
        return self.layer.rig

    @property
    def handle(self) -> np.ndarray:
        """The selected layer's handle (3,), metres."""
        return self._handles[self.layer]

    @handle.setter
    def handle(self, value) -> None:
        self._handles[self.layer] = np.asarray(value, dtype=np.float64).reshape(3)

    def _title(self) -> str:
        return self.path.name if self.path else (self.rig.name or self.rig.skeleton.name or "rig")

    # -- state ----------------------------------------------------------------------
    @property
    def status(self) -> str:
        return self._status

    @status.setter
    def status(self, text: str) -> None:
        self._status = str(text)
        self.status_error = False

    def notify(self, text: str) -> None:
        """A notice from another thread (a session's reader): the status line at the next frame.

        Shown by :meth:`update` on the window's thread, so it comes after whatever the
        change that caused it said (a layer bound to a station the device lacks: first
        "driven by", then why it holds).
        """
        self._notices.put(str(text))

    def fail(self, text: str) -> None:
        """Report something the user asked for that could not be done."""
        self._status = str(text)
        self.status_error = True

    @property
    def skeleton(self):
        return self.rig.skeleton

    @property
    def dirty(self) -> bool:
        """The rig has changes not yet saved."""
        return self._file_state() != self._saved

    @property
    def handle_source(self) -> HandleSource | None:
        return self._source

    @handle_source.setter
    def handle_source(self, source) -> None:
        if source is not None and not isinstance(source, HandleSource):
            if not callable(source):
                raise TypeError("handle_source must be a HandleSource or a callable")
            source = CallableSource(source)
        self._source = source

    @property
    def device_status(self) -> str:
        if self._source is None:
            return "no device (mouse only)"
        return str(self._source.status)

    def evaluate(self) -> None:
        """Set the pose from the rig at the handle (keeps a hand-edited pose without keys).

        Layered: the layers composed at their handles; a hand-edited pose is kept while
        the selected layer has no keys yet (so its first key can be posed).
        """
        if self.single_layer:
            if len(self.rig):
                self.pose = self.rig.pose_at(self.handle)
                self.posed = False
            return
        if self.walking is not None:
            return  # a walking layer: the source composes the pose (root motion, footfalls), see update()
        if any(len(x.rig) for x in self.layered.active()) and not (self.posed and not len(self.rig)):
            self.pose = self.layered.pose_at(self.handles())
            self.posed = False

    def move_handle(self, position, layer=None) -> None:
        """Put the handle of ``layer`` (a Layer, its name or index; default the selected one) at ``position`` (3,).

        The pose follows.
        """
        p = np.asarray(position, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(p)):
            return
        if self.posed and len(self.rig):
            self._push()  # the hand-made pose is about to be replaced: keep it undoable
        self._handles[self.layer if layer is None else self._layer(layer)] = p.copy()
        self.evaluate()

    def shown_path(self) -> tuple[np.ndarray, tuple[float, float, float] | None]:
        """The handle path drawn (k, 3) and its colour (None: the plain rig's path colour).

        A layered take: the selected layer's own track, in the layer's colour; a path
        recorded in the window drives the selected layer, so it takes that layer's colour.
        """
        take = self.playback.shown_take()
        color = None if self.single_layer and self.layer.color is None else self.layered.color_of(self.layer)
        if take is not None and take.tracks is not None:
            track = next((tr for tr in take.tracks if tr.layer == self.layer.name), None)
            return (np.zeros((0, 3)) if track is None else track.handles), color
        return self.playback.path, color

    def scene(self) -> Scene:
        """What to draw now."""
        path, path_color = self.shown_path()
        walking = self.walking
        # Walking: the keys drawn are the stance foot's key set for the walking layer, a layer's own
        # keys (in the character's frame, placed with it) for the others.
        key_rig = None if walking is None or not (self.single_layer or self.layer.walk) else walking[2]
        return build_scene(
            self.rig,
            self.handle,
            self.pose,
            path=path if len(path) > 1 and walking is None else None,
            path_color=path_color,
            selected_key=self.selected_key,
            selected_joint=self.selected_joint,
            hover_joint=self.hover_joint,
            placement=None if walking is None else walking[1],
            key_rig=key_rig,
            ghosts=self.take_view.ghosts,
            **self.layer_scene(),
        )

    def update(self, dt: float) -> None:
        """Per frame: poll the handle source, feed the recorder, follow playback."""
        while not self._notices.empty():
            self.status = self._notices.get_nowait()
        if self._source is not None and self.playback.state not in ("playing", "paused"):
            try:
                p = self._source.poll()
            except PuppetError as err:
                self.fail(str(err))
                p = None
            if p is not None and self._drag is None:
                self.move_handle(p)
            moved = self._source.layer_handles()
            if moved:
                held = self.layer if self.dragging in ("handle", "shadow") else None
                self.follow_layers(moved, dragged=held)
            # A walking body (paper §3.2): its world pose comes from the source, not the rig.
            self.walking = self._source.world()
            if self.walking is not None:
                self.pose = self.walking[0]
        shown = self.playback.update(dt, self.handle)
        played = self.playback.layer_handles()
        if shown is not None or played:
            if played:
                self.follow_layers(played)  # a layered take: every layer's handle at its track
            elif shown is not None:
                self.handle = np.asarray(shown, dtype=np.float64).copy()
            # A recorded take knows its own poses (key edits during it, walking); use them.
            frame = self.playback.frame()
            if frame is None:
                self.evaluate()
            else:
                self.pose = frame[0]
                self.walking = None if frame[1] is None else frame
        if self.send is not None and self.send.per_frame:  # no session sends for this window
            import time

            self.send.frame(time.monotonic(), self.handle, self.pose)
        self.update_take_view()

    def update_take_view(self) -> None:
        """Re-evaluate the whole take if the rig changed (a key of any layer moved): ghosts and curves.

        A layered take (:meth:`~puppet.viewer.playback.Playback.shown_take`): every layer
        along its own track, composited as the exporters composite; a recorded path: the
        selected layer along it, the other layers at their handles now. Not while
        recording (the path is still growing) nor for a walking body (its path is in the
        world, its rig evaluates in the body's frame). The view evaluates a copy of the
        rigs taken now, so the rigs here keep the handle's convergence report, and a window
        can run the evaluation on a thread of its own (:meth:`TakeView.start
        <puppet.viewer.take_view.TakeView.start>`) while the rigs go on being edited here.
        """
        view = self.take_view
        if self.playback.state == "recording" or self.walking is not None:
            view.clear()
            return
        holding = self.dragging == "key"
        take = self.playback.shown_take()
        if take is not None and take.tracks is not None:
            view.update_take(self.layered, take, holding=holding)
            return
        path = self.playback.path  # once: a take's playback builds the whole path at each read
        if len(path) < 2:
            view.clear()
        elif self.single_layer:
            view.update(self.rig, path, holding=holding)
        else:
            held = {x.name: self._handles[x] for x in self.layered.layers if x is not self.layer}
            view.update(self.layered, path, holding=holding, layer=self.layer.name, held=held)

    # -- undo -----------------------------------------------------------------------
    def _snapshot(self) -> _Snapshot:
        return _Snapshot(
            keys=[(k.position.copy(), k.pose.copy()) for k in self.rig.keys],
            handle=self.handle.copy(),
            pose=self.pose.copy(),
            settings=dict(self.rig.settings),
            posed=self.posed,
            layers=self.snapshot_layers(),
        )

    def _push(self) -> None:
        self._undo.append(self._snapshot())
        del self._undo[:-UNDO_LIMIT]
        self._redo.clear()

    def _restore(self, snap: _Snapshot) -> None:
        if snap.layers is not None:
            self.restore_layers(snap.layers)  # selects the layer the snapshot was taken on
        rig = self.rig
        current = rig.keys
        same = len(current) == len(snap.keys) and all(
            np.array_equal(k.position, p) and k.pose.allclose(q, atol=0) for k, (p, q) in zip(current, snap.keys)
        )
        if not same:
            rig.clear()
            for p, q in snap.keys:
                rig.set_key(p, q)
        current_settings = rig.settings
        for name, value in snap.settings.items():
            if current_settings[name] != value:
                _assign_setting(rig, name, value)
        self.handle = snap.handle.copy()
        self.pose = snap.pose.copy()
        self.posed = snap.posed
        if self.selected_key is not None and self.selected_key >= len(rig):
            self.selected_key = None

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo(self) -> bool:
        if not self._undo:
            self.fail("nothing to undo")
            return False
        self._redo.append(self._snapshot())
        self._restore(self._undo.pop())
        self.status = "undone"
        return True

    def redo(self) -> bool:
        if not self._redo:
            self.fail("nothing to redo")
            return False
        self._undo.append(self._snapshot())
        self._restore(self._redo.pop())
        self.status = "redone"
        return True

    # -- keys -----------------------------------------------------------------------
    def set_key(self) -> int:
        """Bind the displayed pose to the handle's position (replacing a key there).

        While a layered rig walks, a key of another layer goes where its handle is in the
        character's frame (where the layer is evaluated); the walking layer's own keys
        are not set (its handle is planted: :class:`~puppet.errors.PuppetError`).
        """
        at = self.handle
        if self.walking is not None and not self.single_layer:
            if self.layer.walk:
                raise PuppetError("keys are not set on the walking layer while it walks (its handle is planted); "
                                  "edit the walking rig with `puppet edit walk`")
            from ..engine.placement import local_points

            at = local_points(self.walking[1], at)
        self._push()
        i = self.rig.set_key(at, self.pose)
        self.selected_key = i
        self.posed = False
        self.evaluate()
        self.status = f"{key_label(i)} set at {_fmt(at)}"
        return i

    def delete_key(self, i: int | None = None) -> bool:
        """Delete key ``i`` (default the selected key)."""
        i = self.selected_key if i is None else i
        if i is None or not 0 <= i < len(self.rig):
            self.fail("select a key to delete (click its yellow ball)")
            return False
        self._push()
        self.rig.remove_key(i)
        self.selected_key = None
        if len(self.rig):
            self.evaluate()
        self.status = f"{key_label(i)} deleted"
        return True

    def move_key(self, i: int, position) -> bool:
        try:
            self.rig.move_key(i, position)
        except ValueError as err:
            self.fail(str(err))
            return False
        self.evaluate()
        return True

    def jump_to_key(self, i: int | None = None) -> bool:
        """Move the handle onto key ``i`` (default the selected one) and show its pose."""
        i = self.selected_key if i is None else i
        if i is None or not 0 <= i < len(self.rig):
            self.fail("select a key to jump to")
            return False
        key = self.rig.keys[i]
        self.handle = key.position.copy()
        self.pose = key.pose.copy()
        self.posed = False
        self.selected_key = i
        self.status = f"at {key_label(i)}"
        return True

    def select_key(self, i: int | None) -> None:
        self.selected_key = i if i is not None and 0 <= i < len(self.rig) else None

    def select_next_key(self, step: int = 1) -> None:
        n = len(self.rig)
        if n == 0:
            self.selected_key = None
            return
        cur = self.selected_key if self.selected_key is not None else (-1 if step > 0 else 0)
        self.selected_key = (cur + step) % n

    # -- posing ---------------------------------------------------------------------
    def set_joint_rotation(self, j: int, rotation) -> None:
        """Set joint ``j``'s local rotation (3, 3) in the displayed pose (undoable)."""
        self._push()
        self._apply_rotation(j, np.asarray(rotation, dtype=np.float64))

    def _apply_rotation(self, j: int, rotation: np.ndarray) -> None:
        rots = self.pose.rotations.copy()
        rots[j] = rotation
        self.pose = Pose(self.pose.root, rots)
        self.posed = True

    def reset_joint(self, j: int | None = None) -> bool:
        """Give joint ``j`` (default the selected one) its rest rotation."""
        j = self.selected_joint if j is None else j
        if j is None:
            self.fail("select a joint (click a part) to reset it")
            return False
        self.set_joint_rotation(j, self.skeleton.rest_rotations[j])
        self.status = f"{self.skeleton.joints[j]} reset"
        return True

    def reset_pose(self) -> None:
        """The rest pose (the rest rotations, root at its rest position)."""
        self._push()
        self.pose = self.skeleton.rest_pose()
        self.posed = True
        self.status = "pose reset to rest"

    def move_root(self, position) -> None:
        self._push()
        self.pose = Pose(np.asarray(position, dtype=np.float64).reshape(3), self.pose.rotations)
        self.posed = True

    # -- interpolation settings -------------------------------------------------------
    def set_setting(self, name: str, value) -> None:
        """Change ``kernel``, ``orthonormalize`` or ``smoothing`` (undoable, refits)."""
        if self.rig.settings[name] == value:
            return
        self._push()
        try:
            _assign_setting(self.rig, name, value)
        except (ValueError, TypeError) as err:
            self._undo.pop()
            raise PuppetError(f"{name}: {err}") from None
        self.evaluate()
        self.status = f"{name} = {value}"

    def set_ik(self, effector: str | None, chain=None) -> None:
        """Pull joint ``effector`` onto the handle after interpolation (paper §3.1); None: off.

        ``chain`` (joint names) is what IK may bend; None: up to the nearest branch point.
        """
        current = (self.rig.ik.effector, self.rig.ik.chain) if self.rig.ik is not None else None
        if effector is None and current is None:
            return
        if current is not None and effector == current[0] and (chain is None or tuple(chain) == current[1]):
            return
        try:
            self.rig.set_ik(effector, chain)
        except ValueError as err:
            raise PuppetError(f"IK: {err}") from None
        self.evaluate()
        self.status = f"IK on {effector} ({len(self.rig.ik.chain)} joints)" if effector else "IK off"

    # -- mouse drags ------------------------------------------------------------------
    def hover(self, x: float, y: float, camera, size, scene: Scene | None = None) -> picking.Hit | None:
        """Highlight the part under the cursor; returns what is there.

        ``scene`` is what is on screen (default: the current state's scene).
        """
        o, d = camera.ray(x, y, size)
        hit = picking.pick(scene or self.scene(), o, d)
        self.hover_joint = hit.index if hit is not None and hit.kind == "part" else None
        return hit

    def begin_drag(self, x, y, camera, size, shift: bool = False, ctrl: bool = False,
                   scene: Scene | None = None) -> picking.Hit | None:
        """Start a left-button drag at pixel (x, y); None when nothing was hit.

        Handle: moves in the screen-parallel plane. Shadow: in the ground-parallel
        plane (height kept). Key: screen plane (``shift``: ground plane). Part:
        trackball rotation of its joint about the joint's pivot (``ctrl``: spin about
        the part's axis; ``shift``: move the root in the screen plane).
        """
        o, d = camera.ray(x, y, size)
        scene = scene or self.scene()
        hit = picking.pick(scene, o, d)
        cam = camera.copy()
        if hit is None:
            self.selected_joint = None
            self._drag = None
            return None
        drag = _Drag(kind="none", hit=hit, camera=cam, size=(int(size[0]), int(size[1])), start_xy=(x, y))
        if hit.kind in ("handle", "shadow") and hit.index is not None:
            self.select_layer(hit.index)  # grabbing a layer's handle drives that layer
        if hit.kind == "part" and self.mask_editing:
            # Mask editing: a click puts the part's joint in the selected layer's mask or takes it out.
            assert hit.index is not None
            self.toggle_mask_joint(hit.index)
            self._drag = None
            return hit
        if hit.kind == "handle":
            drag.kind, drag.plane, drag.start = "handle", picking.screen_plane(cam, hit.point), self.handle.copy()
        elif hit.kind == "shadow":
            drag.kind, drag.plane, drag.start = "shadow", picking.ground_plane(SHADOW_HEIGHT), self.handle.copy()
        elif hit.kind == "key":
            self.selected_key = hit.index
            start = self.rig.keys[hit.index].position
            plane = picking.ground_plane(hit.point[1]) if shift else picking.screen_plane(cam, hit.point)
            drag.kind, drag.plane, drag.start = "key", plane, start
        else:
            j = hit.index
            self.selected_joint = j
            worlds = scene.worlds
            drag.pose0 = self.pose.copy()
            drag.plane = picking.screen_plane(cam, hit.point)
            if shift:
                drag.kind, drag.start = "root", self.pose.root.copy()
            else:
                parent = self.skeleton.parents[j]
                drag.parent_rot = worlds[parent, :3, :3].copy() if parent >= 0 else np.eye(3)
                drag.pivot = worlds[j, :3, 3].copy()
                drag.kind = "spin" if ctrl else "rotate"
                part = self.skeleton.parts[j]
                axis = np.asarray(part.axis if part is not None and part.kind == "capsule" else (0, 1, 0), float)
                if part is not None and np.linalg.norm(part.center) > 1e-6:
                    axis = np.asarray(part.center, float)
                drag.axis = worlds[j, :3, :3] @ (axis / np.linalg.norm(axis))
        self._drag = drag
        return hit

    @property
    def dragging(self) -> str | None:
        return self._drag.kind if self._drag is not None else None

    def drag_to(self, x: float, y: float) -> None:
        """Continue the drag with the cursor at pixel (x, y)."""
        g = self._drag
        if g is None:
            return
        if not g.moved:
            if np.hypot(x - g.start_xy[0], y - g.start_xy[1]) < CLICK_SLOP:
                return
            g.moved = True
            if g.kind in ("key", "rotate", "spin", "root") or (self.posed and len(self.rig)):
                self._push()  # one undo step per drag
        o, d = g.camera.ray(x, y, g.size)
        q = picking.on_plane(o, d, g.plane) if g.plane is not None else None
        if g.kind != "spin" and (q is None or np.linalg.norm(q - o) > MAX_DRAG_DISTANCE):
            return
        if g.kind in ("handle", "shadow", "key", "root"):
            assert q is not None and g.start is not None  # these drags move in a plane
            delta = q - g.hit.point
            if g.kind == "shadow":
                delta[1] = 0.0
            target = g.start + delta
            if g.kind == "key":
                self.move_key(g.index, target)
            elif g.kind == "root":
                self.pose = Pose(target, self.pose.rotations)
                self.posed = True
            else:
                self.handle = target
                self.evaluate()
                if self._source is not None:
                    self._source.handle_moved(self.layer.name, self.handle.copy())
        elif g.kind == "rotate":
            assert q is not None and g.pivot is not None
            a = g.hit.point - g.pivot
            if np.linalg.norm(a) > TRACKBALL_RADIUS:
                # The grabbed point follows the cursor around the pivot.
                turn = _between(a, q - g.pivot)
            else:
                # Grabbed at the pivot itself: a classic trackball, the cursor's
                # motion rolls the part about the screen axis across it.
                delta = q - g.hit.point
                axis = np.cross(-g.camera.forward, delta)
                norm = np.linalg.norm(axis)
                turn = np.eye(3) if norm < 1e-9 else from_axis_angle(axis, np.linalg.norm(delta) / TRACKBALL_RADIUS)
            self._apply_rotation(g.index, self._rotated(g, turn))
        elif g.kind == "spin":
            assert g.axis is not None
            angle = (x - g.start_xy[0]) * SPIN_PER_PIXEL
            self._apply_rotation(g.index, self._rotated(g, from_axis_angle(g.axis, angle)))

    @staticmethod
    def _rotated(g: _Drag, world_delta: np.ndarray) -> np.ndarray:
        """The joint's new local rotation after turning it by ``world_delta`` in world space."""
        p, pose0 = g.parent_rot, g.pose0
        assert p is not None and pose0 is not None  # set for every part drag
        turned: np.ndarray = p.T @ world_delta @ p @ pose0.rotations[g.index]
        return turned

    def end_drag(self) -> str | None:
        """Finish the drag; returns its kind (``"click"`` if the cursor never moved)."""
        g, self._drag = self._drag, None
        if g is None:
            return None
        if not g.moved:
            return "click"
        if g.kind == "key":
            self.status = f"{key_label(g.index)} moved to {_fmt(self.rig.keys[g.index].position)}"
        elif g.kind in ("rotate", "spin"):
            self.status = f"{self.skeleton.joints[g.index]} posed — press Set to keep this pose at the handle"
        return g.kind

    # -- files ----------------------------------------------------------------------
    def save(self, path=None) -> Path:
        """Write the rig (atomically) to ``path`` or the file it came from."""
        target = Path(path) if path else self.path
        if target is None:
            raise PuppetError("this rig has no file yet: give a path to save it to (e.g. my_rig.json)")
        if target.suffix == "":
            target = target.with_suffix(".json")
        try:
            # One plain layer is written as a plain rig file (version 1), byte for byte as before.
            (self.rig if self.layered.plain else self.layered).save(target)
        except OSError as err:
            raise PuppetError(f"{target}: cannot save ({err.strerror or err})") from None
        self.path = target
        self._saved = self._file_state()
        self.status = f"saved {target}"
        return target

    def open(self, spec) -> None:
        """Load a rig file or built-in rig name; on error the current rig is kept."""
        from ..rigs import names
        from .layer_edit import open_any

        rig = open_any(str(spec))  # raises PuppetError naming the file and field
        path = None if str(spec) in names() else Path(spec)
        self._drag = None
        self._load_state(rig, path, None)
        n = len(self.layered)
        self.status = f"opened {spec}: {len(self.rig)} keys" + (f", {n} layers" if n > 1 else "")


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) turning direction ``a`` onto direction ``b``."""
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na < 1e-9 or nb < 1e-9:
        return np.eye(3)
    a, b = a / na, b / nb
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return from_axis_angle(perp, np.pi)
    return from_axis_angle(axis, np.arctan2(s, c))


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ")"

