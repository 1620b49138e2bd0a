"""What the viewer draws, as plain arrays: built from the engine's public API only.

A :class:`Scene` is one frame's content — the character's joint transforms, the
handle, the keys with their influence, the recorded path and the highlights —
independent of OpenGL, so the window, the off-screen renderer and picking all see
exactly the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..engine.skeleton import Pose, Skeleton

# Colours (RGB 0..1) and sizes (metres) shared by drawing and picking.
HANDLE_COLOR = (1.0, 0.36, 0.68)           # the paper's pink handle
KEY_COLOR = (0.98, 0.84, 0.12)             # yellow key balls
KEY_DIM_COLOR = (0.62, 0.55, 0.22)         # keys with no influence
KEY_SELECTED_COLOR = (1.0, 0.52, 0.05)
PATH_COLOR = (0.85, 0.25, 0.62)
DROP_LINE_COLOR = (0.45, 0.45, 0.5)
BACKGROUND = (0.83, 0.86, 0.9)
GROUND = (0.92, 0.92, 0.9)
GRID_LINE = (0.62, 0.64, 0.68)
SELECTED_TINT = (0.3, 0.85, 1.0, 0.55)        # cyan: unlike any part, key or handle colour
HOVER_TINT = (1.0, 1.0, 1.0, 0.22)
DISTORTED_TINT = (0.95, 0.1, 0.1, 0.55)
MASK_TINT = 0.6                            # how much a masked part takes its layer's colour (mask editing)

HANDLE_RADIUS = 0.045
KEY_RADIUS = 0.03
#: Keys of the layers not selected (a layered still): a little smaller than the selected layer's.
LAYER_KEY_RADIUS = 0.024
SHADOW_HEIGHT = 0.002          # shadows sit just above the ground so they win the depth test


@dataclass
class Scene:
    """One frame's content.

    Attributes
    ----------
    skeleton : Skeleton
    worlds : ndarray, shape (m, 4, 4)
        World transform of every joint.
    handle : ndarray (3,) or None
        The handle position (None: no handle drawn).
    keys : ndarray, shape (n, 3)
        Key positions.
    key_weights : ndarray (n,) or None
        Each key's influence on the current pose (sums to 1), for shading.
    nearest_key, selected_key : int or None
    selected_joint, hover_joint : int or None
    distorted : tuple of int
        Joints whose orthonormalization did not converge (drawn red).
    path : ndarray (k, 3) or None
        The recorded handle path.
    path_color : (r, g, b) or None
        Its colour (a layered rig: the selected layer's); None: :data:`PATH_COLOR`.
    ghosts : ndarray (g, m, 4, 4) or None
        World transforms of the character at a few frames of the take, under the rig
        as it is now (:mod:`puppet.viewer.take_view`), drawn as bone lines.
    layer_handles : ndarray (L, 3) or None
        A layered rig (:mod:`puppet.viewer.layers_panel`): every layer's handle, lowest
        layer first, each drawn with its shadow in its colour; ``handle`` is then the
        selected layer's. None: the one ``handle`` in :data:`HANDLE_COLOR`.
    layer_colors : ndarray (L, 3) or None
        The layers' colours (RGB 0–1), with ``layer_handles``.
    mask_joints : tuple of int
        Joints tinted in ``mask_color`` (the selected layer's mask, while it is edited).
    mask_color : (r, g, b) or None
    layer_keys : ndarray (k, 3) or None
        The keys of the layers not selected (``keys`` are the selected layer's), drawn a
        little smaller in ``layer_key_colors`` (k, 3), each its layer's colour; not
        picked. ``puppet render`` of a layered rig shows them; the window does not.
    layer_key_colors : ndarray (k, 3) or None
    """

    skeleton: Skeleton
    worlds: np.ndarray
    handle: np.ndarray | None = None
    keys: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    key_weights: np.ndarray | None = None
    nearest_key: int | None = None
    selected_key: int | None = None
    selected_joint: int | None = None
    hover_joint: int | None = None
    distorted: tuple = ()
    path: np.ndarray | None = None
    path_color: tuple | None = None
    show_keys: bool = True
    ghosts: np.ndarray | None = None
    layer_handles: np.ndarray | None = None
    layer_colors: np.ndarray | None = None
    mask_joints: tuple = ()
    mask_color: tuple | None = None
    layer_keys: np.ndarray | None = None
    layer_key_colors: np.ndarray | None = None

    def handle_balls(self) -> tuple[np.ndarray, np.ndarray, list[int | None]]:
        """The handles drawn: centres (h, 3), colours (h, 3) and each one's layer index (None: no layers)."""
        if self.layer_handles is not None and self.layer_colors is not None:
            centers = np.asarray(self.layer_handles, dtype=np.float64).reshape(-1, 3)
            return centers, np.asarray(self.layer_colors, dtype=np.float64).reshape(-1, 3), list(range(len(centers)))
        if self.handle is None:
            return np.zeros((0, 3)), np.zeros((0, 3)), []
        return np.asarray(self.handle).reshape(1, 3), np.asarray([HANDLE_COLOR]), [None]

    def joint_tints(self) -> np.ndarray:
        """Per-joint highlight (r, g, b, amount), shape (m, 4), float32."""
        tint = np.zeros((len(self.skeleton), 4), np.float32)
        if self.mask_color is not None:
            for j in self.mask_joints:
                tint[j] = (*self.mask_color, MASK_TINT)
        for j in self.distorted:
            tint[j] = DISTORTED_TINT
        if self.hover_joint is not None:
            tint[self.hover_joint] = HOVER_TINT
        if self.selected_joint is not None:
            tint[self.selected_joint] = SELECTED_TINT
        return tint

    def balls(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (k, 3), radii (k,) and colours (k, 3) of the key balls then the handles (:meth:`handle_balls`)."""
        keys = self.keys if self.show_keys else np.zeros((0, 3))
        n = len(keys)
        colors = np.tile(np.asarray(KEY_COLOR), (n, 1))
        radii = np.full(n, KEY_RADIUS)
        if n and self.key_weights is not None and len(self.key_weights) == n:
            # Influence shades from dim to full yellow and swells the ball a little.
            w = np.clip(np.abs(np.asarray(self.key_weights, dtype=np.float64)), 0, 1)
            s = np.sqrt(w / max(w.max(), 1e-12))[:, None]
            colors = np.asarray(KEY_DIM_COLOR) * (1 - s) + np.asarray(KEY_COLOR) * s
            radii = KEY_RADIUS * (0.85 + 0.3 * s[:, 0])
        if self.nearest_key is not None and self.nearest_key < n:
            colors[self.nearest_key] = np.minimum(np.asarray(KEY_COLOR) * 1.08, 1.0)
            radii[self.nearest_key] = KEY_RADIUS * 1.2
        if self.selected_key is not None and self.selected_key < n:
            colors[self.selected_key] = KEY_SELECTED_COLOR
        centers = keys.reshape(-1, 3)
        others = self.layer_keys if self.show_keys and self.layer_key_colors is not None else None
        if others is not None and len(others):
            centers = np.vstack([centers, np.asarray(others, dtype=np.float64).reshape(-1, 3)])
            radii = np.append(radii, np.full(len(others), LAYER_KEY_RADIUS))
            colors = np.vstack([colors, np.asarray(self.layer_key_colors, dtype=np.float64).reshape(-1, 3)])
        handles, handle_colors, _ = self.handle_balls()
        if len(handles):
            centers = np.vstack([centers, handles])
            radii = np.append(radii, np.full(len(handles), HANDLE_RADIUS))
            colors = np.vstack([colors, handle_colors])
        return centers, radii, colors

    def bounds_points(self) -> np.ndarray:
        """Points that frame-all should fit: joints, keys, handle, path; shape (k, 3).

        An imported mesh adds the corners of its posed vertices' bounding box, so a
        character is framed whatever its size (a hat above the head joint included).
        """
        parts = [self.worlds[:, :3, 3], self.keys.reshape(-1, 3)]
        model = self.skeleton.model
        if model is not None and model.primitives:
            pts = np.vstack(model.skin(self.worlds))
            lo, hi = pts.min(0), pts.max(0)
            parts.append(np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                   for z in (lo[2], hi[2])]))
        if self.handle is not None:
            parts.append(np.asarray(self.handle).reshape(1, 3))
        if self.layer_handles is not None:
            parts.append(np.asarray(self.layer_handles).reshape(-1, 3))
        if self.layer_keys is not None and len(self.layer_keys):
            parts.append(np.asarray(self.layer_keys).reshape(-1, 3))
        if self.path is not None and len(self.path):
            parts.append(np.asarray(self.path).reshape(-1, 3))
        return np.vstack(parts)


def current_pose(rig, handle) -> Pose:
    """The pose the rig gives at ``handle``, or the rest pose when it has no keys."""
    if len(rig) == 0 or handle is None:
        return rig.skeleton.rest_pose()
    return rig.pose_at(np.asarray(handle, dtype=np.float64))


def build_scene(
    rig,
    handle=None,
    pose: Pose | None = None,
    *,
    path=None,
    path_color=None,
    selected_key: int | None = None,
    selected_joint: int | None = None,
    hover_joint: int | None = None,
    show_keys: bool = True,
    placement=None,
    key_rig=None,
    ghosts=None,
    layer_handles=None,
    layer_colors=None,
    mask_joints=(),
    mask_color=None,
) -> Scene:
    """The scene for ``rig`` with the handle at ``handle`` (3,).

    ``pose`` defaults to the rig's pose at the handle (the rest pose without keys).
    Key influence and the nearest key come from the rig at the handle.

    Walking (paper §3.2): ``placement`` ``[x, z, heading]`` places the character on
    the ground; ``pose`` is then its world pose, ``handle`` the planted handle in the
    world, and the keys (of ``key_rig``, the stance foot's key set, default ``rig``)
    are drawn in the character's frame, where they are evaluated.

    ``ghosts`` (g, m, 4, 4): the character at a few frames of the take;
    ``layer_handles``, ``layer_colors``, ``mask_joints``, ``mask_color``: a layered
    rig's handles and the mask being edited (see :class:`Scene`).
    """
    h = None if handle is None else np.asarray(handle, dtype=np.float64).reshape(3)
    evaluated = pose is None
    if pose is None:
        pose = current_pose(rig, h)
    source = key_rig if key_rig is not None else rig
    keys = np.array([k.position for k in source.keys], dtype=np.float64).reshape(-1, 3)
    weights = nearest = None
    at = h
    if placement is not None and h is not None:
        from ..engine.placement import local_points, world_points

        at = local_points(placement, h)
        keys = world_points(placement, keys)
    if len(keys) and at is not None:
        weights = np.asarray(source.weights_at(at), dtype=np.float64)
        nearest = source.nearest_key(at)
    distorted: tuple[int, ...] = ()
    if evaluated and len(keys):
        names = set(rig.unconverged)
        distorted = tuple(i for i, j in enumerate(rig.skeleton.joints) if j in names)
    return Scene(
        skeleton=rig.skeleton,
        worlds=rig.skeleton.world(pose.exact_rotations()),  # the pose every export shows
        handle=h,
        keys=keys,
        key_weights=weights,
        nearest_key=nearest,
        selected_key=selected_key,
        selected_joint=selected_joint,
        hover_joint=hover_joint,
        distorted=distorted,
        path=None if path is None or len(path) == 0 else np.asarray(path, dtype=np.float64).reshape(-1, 3),
        path_color=None if path_color is None else tuple(float(v) for v in path_color),
        show_keys=show_keys,
        ghosts=None if ghosts is None or len(ghosts) == 0 else np.asarray(ghosts, dtype=np.float64),
        layer_handles=None if layer_handles is None else np.asarray(layer_handles, dtype=np.float64).reshape(-1, 3),
        layer_colors=None if layer_colors is None else np.asarray(layer_colors, dtype=np.float64).reshape(-1, 3),
        mask_joints=tuple(int(j) for j in mask_joints),
        mask_color=None if mask_color is None else tuple(float(v) for v in mask_color),
    )
