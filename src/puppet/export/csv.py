"""CSV export for analysis: one row per frame, the handle trajectory and per-joint values.

Columns (a header row names them; comma-separated, ``.`` decimal point, no index):

- ``frame``, ``time`` (seconds from the first frame),
- ``handle_x``, ``handle_y``, ``handle_z``: the rig input, metres, character frame,
- ``world_handle_x/y/z``: the handle in the world (differs only with root motion),
- ``root_x``, ``root_y``, ``root_z``: the root joint's world position, metres,
- for every joint ``J``: ``J_rz``, ``J_rx``, ``J_ry`` (local rotation as Euler angles,
  degrees, ``R = Rz · Rx · Ry``, continuous in time: the same numbers as the BVH
  export), then ``J_x``, ``J_y``, ``J_z`` (the joint's world position, metres).

It loads with ``numpy.genfromtxt(path, delimiter=",", names=True)``, pandas or a
spreadsheet.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from . import atomic_output
from .frames import EULER_ORDER, Frames


def columns(skeleton) -> list[str]:
    cols = ["frame", "time", "handle_x", "handle_y", "handle_z",
            "world_handle_x", "world_handle_y", "world_handle_z", "root_x", "root_y", "root_z"]
    for j in skeleton.joints:
        cols += [f"{j}_r{a.lower()}" for a in EULER_ORDER] + [f"{j}_x", f"{j}_y", f"{j}_z"]
    return cols


def table(frames: Frames) -> np.ndarray:
    """The values (F, len(columns)) in :func:`columns` order."""
    n = len(frames)
    angles = frames.euler_degrees(EULER_ORDER)  # (F, m, 3)
    positions = frames.worlds[..., :3, 3]  # (F, m, 3)
    per_joint = np.concatenate([angles, positions], axis=-1).reshape(n, -1)
    return np.concatenate([
        np.arange(n, dtype=np.float64)[:, None], frames.times[:, None],
        frames.handles, frames.world_handles, frames.poses.root, per_joint,
    ], axis=1)


def write(take, path, fps: float = 30, rig=None, progress=None, poses=None, **options) -> Path:
    """Export ``take`` at ``fps`` as CSV to ``path`` (atomically)."""
    if options:
        raise TypeError(f"CSV export takes no options {sorted(options)}")
    frames = Frames(take, fps, rig, progress=progress, poses=poses)
    values = table(frames)
    out = io.StringIO()
    out.write(",".join(columns(frames.skeleton)) + "\n")
    fmt = ["%d", "%.6f"] + ["%.6f"] * (values.shape[1] - 2)
    values = np.where(np.abs(values) < 5e-7, 0.0, values)
    np.savetxt(out, values, fmt=fmt, delimiter=",")
    with atomic_output(path) as tmp:
        Path(tmp).write_text(out.getvalue(), encoding="utf-8", newline="\n")
    return Path(path)
